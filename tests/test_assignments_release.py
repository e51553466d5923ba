"""Every assignment of the course, released with nbgrader (``python -m grader.course release``,
once for all of them, in a copy of the course): the student version holds no solution, hidden
test, catalogue, generator or known mistake, agrees with the catalogue, and goes stale when
the catalogue changes its points (release and autograde refuse it: release again). No
assignment is named here."""

from __future__ import annotations

import shutil
from pathlib import Path

import nbformat
import pytest

from grader.catalogue import Assignment
from tests.assignments import ASSIGNMENTS, notebook_name
from tests.course_copy import ROOT, copy_course, run_course

HIDDEN = "### BEGIN HIDDEN TESTS"

# nbgrader and the course's commands in subprocesses (about 10 s of CPU each): not the fast tier
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> Path:
    """A copy of the course with every assignment released by one release."""
    root = copy_course(
        tmp_path_factory.mktemp("course"), assignments=tuple(f.name for f in ASSIGNMENTS)
    )
    result = run_course(root, "release")
    assert result.returncode == 0, result.stdout + result.stderr
    for folder in ASSIGNMENTS:
        assert f"released {folder.name} (" in result.stdout
    return root


@pytest.fixture(params=ASSIGNMENTS, ids=[f.name for f in ASSIGNMENTS])
def folder(request) -> Path:
    return request.param


def solution_lines(source: nbformat.NotebookNode) -> list[str]:
    """The lines between the solution delimiters of the source notebook (what the release
    must remove), without blank and one-word lines."""
    found = []
    for cell in source.cells:
        inside = False
        for line in cell.source.splitlines():
            if "### BEGIN SOLUTION" in line:
                inside = True
            elif "### END SOLUTION" in line:
                inside = False
            elif inside and len(line.split()) > 1:
                found.append(line.strip())
    return found


def hidden_lines(source: nbformat.NotebookNode) -> list[str]:
    """The lines of the hidden tests of the source notebook."""
    found = []
    for cell in source.cells:
        if HIDDEN in cell.source:
            hidden = cell.source.split(HIDDEN, 1)[1].split("### END HIDDEN TESTS")[0]
            found += [line.strip() for line in hidden.splitlines() if len(line.split()) > 1]
    return found


def test_the_student_version_holds_no_solution_hidden_test_or_instructor_file(
    course, folder
) -> None:
    released = course / "grader" / "release" / folder.name
    # beside the notebook only the test helpers: no catalogue, generators or known mistakes
    assert sorted(p.name for p in released.iterdir()) == sorted(
        ["grading.py", notebook_name(folder)]
    )
    helpers = (released / "grading.py").read_text()
    assert helpers == (ROOT / "grader" / "kernel" / "grading.py").read_text()
    text = (released / notebook_name(folder)).read_text()
    source = nbformat.read(folder / notebook_name(folder), as_version=4)
    assert "HIDDEN TESTS" not in text and "BEGIN SOLUTION" not in text
    assert "grading.report(" not in text and "grading.report_verdicts(" not in text
    lines = solution_lines(source) + hidden_lines(source)
    assert lines
    leaked = [line for line in lines if line in text]
    assert not leaked, f"the student version shows: {leaked[:3]}"
    nb = nbformat.reads(text, as_version=4)
    answers = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution")]
    assert answers and all("raise NotImplementedError()" in c.source for c in answers)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
    # what the release left of each graded cell still agrees with the catalogue
    assert Assignment.load(folder).mismatches(nb, calls=False) == []


def test_a_changed_catalogue_is_refused_by_release_and_its_student_version_by_autograde(
    course, tmp_path
) -> None:
    """Every assignment's catalogue gives its first test 5 more points than the released
    notebook: one release of them all refuses each, naming the test and both counts, and one
    autograde of them all refuses each stale student version."""
    root = tmp_path / "course"
    shutil.copytree(course, root, ignore=shutil.ignore_patterns("__pycache__"))
    stated = {}
    for folder in ASSIGNMENTS:
        catalogue = root / "notebooks" / folder.name / "catalogue.toml"
        test = Assignment.load(folder).tests[0]
        text = catalogue.read_text()
        entry = f'grade_id = "{test.grade_id}"'
        head, rest = text.split(entry, 1)
        changed = rest.replace(f"points = {test.points:g}\n", f"points = {test.points + 5:g}\n", 1)
        assert changed != rest
        catalogue.write_text(head + entry + changed)
        stated[folder.name] = (
            f"{test.grade_id}: {test.points:g} points in the notebook, {test.points + 5:g} here"
        )
    result = run_course(root, "release")
    assert result.returncode == 1
    for name, message in stated.items():
        assert f"release of {name} failed" in result.stderr, result.stderr
        assert message in result.stderr, result.stderr
    result = run_course(root, "autograde")
    assert result.returncode == 1
    for name in stated:
        refusal = f"the student version of {name} does not match its catalogue.toml"
        assert refusal in result.stderr, result.stdout + result.stderr
        assert "release the assignment again" in result.stderr
