"""The catalogue keys ``part`` and ``alternative``, on a catalogue of their own: only the
declared part of a value is judged (a wrong or NaN entry elsewhere costs nothing), a value of
the wrong shape still fails, a second accepted value is accepted and nothing else is, and a
broken declaration gets a clear error."""

from __future__ import annotations

import re

import numpy as np
import pytest

from grader.catalogue import Assignment, CatalogueError
from grader.kernel import grading
from grader.verdicts import Status, Verdict

CATALOGUE = """
notebook = "nb"
reference = "numpy"
generators = "generators.py"

[[test]]
grade_id = "outer_block"
function = "outer"
regime = "the top left block"
points = 1
generator = "vectors"
part = [[0, 2], [0, 2]]
atol = 1e-12
hint = "h"

[[test]]
grade_id = "outer_column"
function = "outer"
regime = "the last column"
points = 1
generator = "vectors"
part = [[0, 3], 2]
atol = 1e-12
hint = "h"

[[test]]
grade_id = "negative_other"
function = "negative"
regime = "either representation"
points = 1
generator = "vectors"
alternative = "flipped_first"
atol = 1e-12
hint = "h"
"""
GENERATORS = '''
import numpy as np


def vectors(rng):
    return np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 4.0]])


def flipped_first(x, expected):
    """The second accepted value: the first entry negated, for the first input only."""
    if x[0] != 1.0:
        return None
    return np.array([-expected[0], *expected[1:]])
'''


def square(x: np.ndarray) -> np.ndarray:
    return np.outer(x, x)


@pytest.fixture
def assignment(tmp_path, monkeypatch) -> Assignment:
    (tmp_path / "catalogue.toml").write_text(CATALOGUE)
    (tmp_path / "generators.py").write_text(GENERATORS)
    found = Assignment.load(tmp_path)
    references = {"outer": square, "negative": np.negative}
    monkeypatch.setattr(found, "reference", references.__getitem__)
    return found


def judge(assignment: Assignment, grade_id: str, values: list) -> Verdict:
    rows = [[None if v is None else np.asarray(v, dtype=float).tolist(), None] for v in values]
    # what the kernel sends: non-finite entries as null (grading._rows)
    sent = [[None if v is None else grading._sendable(v), None] for v, _ in rows]
    test = assignment.test(grade_id)
    return assignment.judge(test, [{"grade_id": grade_id, "results": sent}])


def test_only_the_declared_part_is_judged(assignment) -> None:
    x = assignment.inputs["outer_block"]
    right = [square(v) for v in x]
    wrong_column = [m.copy() for m in right]
    for m in wrong_column:
        m[:, 2] = np.nan  # NaN outside the block: the block's test does not see it
    assert judge(assignment, "outer_block", wrong_column).status == Status.PASSED
    found = judge(assignment, "outer_column", wrong_column)
    assert found.status == Status.FAILED
    assert "returned NaN or infinity" in found.message and found.failing == 2
    wrong_block = [m.copy() for m in right]
    wrong_block[1][0, 1] += 1e-6
    assert judge(assignment, "outer_column", wrong_block).status == Status.PASSED
    found = judge(assignment, "outer_block", wrong_block)
    assert found.status == Status.FAILED and found.failing == 1
    assert 0.9e-6 < found.error < 1.1e-6


def test_a_value_of_the_wrong_shape_fails_against_the_whole_shape(assignment) -> None:
    found = judge(assignment, "outer_block", [np.eye(2), np.eye(2)])
    assert found.status == Status.FAILED
    message = " ".join(found.message.split())
    assert "returned an array of shape (2, 2) (expected (3, 3))" in message


def test_the_alternative_is_accepted_and_nothing_else(assignment) -> None:
    x = assignment.inputs["negative_other"]
    assert judge(assignment, "negative_other", [-x[0], -x[1]]).status == Status.PASSED
    other = np.array([x[0][0], -x[0][1], -x[0][2]])  # the alternative of input 0
    assert judge(assignment, "negative_other", [other, -x[1]]).status == Status.PASSED
    found = judge(assignment, "negative_other", [-x[0], x[1]])  # no alternative for input 1
    assert found.status == Status.FAILED and found.worst_input == x[1].tolist()
    found = judge(assignment, "negative_other", [x[0], -x[1]])  # "up to sign" is not it
    assert found.status == Status.FAILED and found.worst_input == x[0].tolist()


def test_compare_takes_alternatives_per_input() -> None:
    inputs, expected = np.zeros((2, 1)), np.array([[1.0, 2.0], [3.0, 4.0]])
    results = [(np.array([5.0, 6.0]), None), (np.array([3.0, 4.0]), None)]
    assert not grading.compare("f", "r", inputs, results, expected, atol=0)["passed"]
    found = grading.compare(
        "f", "r", inputs, results, expected, atol=0, alternatives=[np.array([5.0, 6.0]), None]
    )
    assert found["passed"]


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        ("part = [[0, 2], [0, 2]]", "part = [[0, 2], [0, 2, 4]]"),
        ("part = [[0, 2], [0, 2]]", 'part = ["0:2"]'),
    ],
)
def test_a_broken_part_gets_a_clear_error(tmp_path, broken, message) -> None:
    (tmp_path / "catalogue.toml").write_text(CATALOGUE.replace(broken, message, 1))
    with pytest.raises(CatalogueError, match=re.escape("part must list indices")):
        Assignment.load(tmp_path)


def test_an_unknown_alternative_gets_a_clear_error(tmp_path) -> None:
    text = CATALOGUE.replace('"flipped_first"', '"no_such_function"')
    (tmp_path / "catalogue.toml").write_text(text)
    (tmp_path / "generators.py").write_text(GENERATORS)
    assignment = Assignment.load(tmp_path)
    x = assignment.inputs["negative_other"]
    test = assignment.test("negative_other")
    with pytest.raises(CatalogueError, match="no alternative 'no_such_function'"):
        assignment.alternatives(test, x, -x)


BOOKS = """
[books]
log = { title = '"The logarithm"', page = "book/logarithm.md" }
notes = "the lecture notes"
"""


def with_books(books: str, first: str, second: str) -> str:
    """The catalogue with ``books`` and the book keys of its first two tests."""
    text = CATALOGUE.replace("[[test]]", books + "\n[[test]]", 1)
    parts = text.split('hint = "h"')
    hints = [
        f'hint = "see {{book}}"\nbook = "{first}"',
        f'hint = "see {{book}}"\nbook = "{second}"',
    ]
    return parts[0] + hints[0] + parts[1] + hints[1] + 'hint = "h"'.join(parts[2:])


def test_a_chapter_carries_its_page_as_data_and_the_hint_names_it(tmp_path, monkeypatch) -> None:
    """[books]: a title and a page; the hint's {book} reads '<title> (`<page>`)', the verdict
    carries the page itself; a chapter without a page has none."""
    (tmp_path / "catalogue.toml").write_text(with_books(BOOKS, "log", "notes"))
    (tmp_path / "generators.py").write_text(GENERATORS)
    assignment = Assignment.load(tmp_path)
    monkeypatch.setattr(assignment, "reference", {"outer": square}.__getitem__)
    block, column = assignment.test("outer_block"), assignment.test("outer_column")
    assert block.hint == 'see "The logarithm" (`book/logarithm.md`)'
    assert block.book_page == "book/logarithm.md"
    assert column.hint == "see the lecture notes" and column.book_page is None
    found = judge(assignment, "outer_block", [np.eye(2), np.eye(2)])
    assert found.status == Status.FAILED and found.book_page == "book/logarithm.md"
    assert found.book == '"The logarithm" (`book/logarithm.md`)'
    assert Verdict.from_dict(found.to_dict()) == found
    assert found.to_dict()["status"] == "failed"


def test_a_chapter_that_is_not_a_title_and_a_page_gets_a_clear_error(tmp_path) -> None:
    broken = BOOKS.replace('page = "book/logarithm.md"', "page = 3")
    (tmp_path / "catalogue.toml").write_text(with_books(broken, "log", "notes"))
    with pytest.raises(CatalogueError, match=re.escape("[books] log: a title and a page")):
        Assignment.load(tmp_path)
