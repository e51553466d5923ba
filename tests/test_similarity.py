"""Similar submissions (grader/similarity.py), in this process: copies of a real submission in
the usual disguises are found, honest work is not paired.

The real submission is the source notebook's solution of each assignment; the disguises are
made here by rewriting its code (tokens renamed, functions and cells reordered, comments and
blank lines changed, a helper inlined). The released skeleton comes from nbgrader's own
``ClearSolutions`` on the source notebook (what ``nbgrader generate_assignment`` releases).
"""

from __future__ import annotations

import ast
import copy
import io
import keyword
import re
import tokenize

import nbformat
import pytest
from nbgrader.preprocessors import ClearSolutions

from grader.similarity import MIN_MATCHED, THRESHOLD, Answers, similar
from tests.assignments import ASSIGNMENTS, mistakes, notebook_name, solution_answers

NAMES = [folder.name for folder in ASSIGNMENTS]
FOLDERS = dict(zip(NAMES, ASSIGNMENTS, strict=True))


def skeleton(name: str) -> dict[str, str]:
    """The released answer cells (cell id -> code) of the assignment."""
    folder = FOLDERS[name]
    nb = nbformat.read(folder / notebook_name(folder), as_version=4)
    released, _ = ClearSolutions().preprocess(copy.deepcopy(nb), {})
    return {
        c.id: c.source for c in released.cells if c.metadata.get("nbgrader", {}).get("solution")
    }


# -- the disguises ---------------------------------------------------------------------------


def renamed(code: str) -> str:
    """Every name the code binds (arguments, assigned names) replaced by another."""
    tree = ast.parse(code)
    bound = {a.arg for node in ast.walk(tree) if isinstance(node, ast.arguments)
             for a in node.args}  # fmt: skip
    bound |= {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)
              and isinstance(n.ctx, ast.Store)}  # fmt: skip
    new = {name: f"my_{name.lower()}_{i}" for i, name in enumerate(sorted(bound))}
    out, previous = [], None
    for tok in tokenize.generate_tokens(io.StringIO(code).readline):
        text = tok.string
        if tok.type == tokenize.NAME and text in new and previous != ".":
            if not keyword.iskeyword(text):
                text = new[text]
        out.append((tok.type, text))
        previous = tok.string
    return tokenize.untokenize(out)


def top_level_reversed(code: str) -> str:
    """The cell's top-level functions in the reverse order."""
    blocks = re.split(r"\n(?=def )", code.strip())
    return "\n\n\n".join(reversed([b.strip() for b in blocks])) + "\n"


def recommented(code: str) -> str:
    """Comments removed and others added, blank lines between the statements."""
    lines = []
    for line in code.splitlines():
        line = re.sub(r"\s+#.*$", "", line)
        if not line.strip():
            continue
        indent = line[: len(line) - len(line.lstrip())]
        lines += [f"{indent}# step {len(lines)}: worked out on paper", line, ""]
    return "\n".join(lines)


INLINE = "    W = hat(w)\n"
INLINED = "    x, y, z = w\n    W = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])\n"


def inlined(cells: dict[str, str]) -> dict[str, str]:
    """The helper hat inlined where a function calls it as ``W = hat(w)``."""
    found = {cell: code.replace(INLINE, INLINED) for cell, code in cells.items()}
    assert found != cells  # every assignment has such a call
    return found


def disguised(cells: dict[str, str]) -> dict[str, Answers]:
    """Four copies of one submission, each in one disguise."""
    ids = list(cells)
    return {
        "renamed": Answers("renamed", {c: renamed(code) for c, code in cells.items()}),
        # the functions of a cell in reverse order, and the code of the cells rotated by one
        "reordered": Answers(
            "reordered",
            {c: top_level_reversed(cells[ids[i - 1]]) for i, c in enumerate(ids)},
        ),
        "recommented": Answers("recommented", {c: recommented(code) for c, code in cells.items()}),
        "inlined": Answers("inlined", inlined(cells)),
    }


# -- the tests -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_planted_copies_are_found(name: str) -> None:
    original = solution_answers(FOLDERS[name])
    copies = disguised(original)
    for kind, answers in copies.items():
        assert answers.cells != original, kind
    pairs = similar(name, [Answers("original", original), *copies.values()], skeleton(name))
    found = {p.students: p for p in pairs}
    for kind in copies:
        pair = found.get(("original", kind))
        assert pair is not None, (kind, sorted(found))
        assert pair.score >= THRESHOLD
        assert pair.assignment == name
        assert pair.cells, kind
        for match in pair.cells:
            for code, ranges in zip(match.code, match.marked, strict=True):
                assert all(0 <= start < stop <= len(code) for start, stop in ranges)
    # the marked parts of the renamed copy are the code of the original's cells
    renamed_pair = found[("original", "renamed")]
    marked = sum(stop - start for m in renamed_pair.cells for start, stop in m.marked[0])
    assert marked > 0.5 * sum(len(code) for code in original.values())


@pytest.mark.parametrize("name", NAMES)
def test_the_skeleton_never_counts(name: str) -> None:
    released = skeleton(name)
    blank = [Answers(s, dict(released)) for s in ("alice", "bob", "carol")]
    assert similar(name, blank, released, threshold=0.01, min_matched=1) == []


def independent(name: str) -> list[Answers]:
    """The mistakes of the test data, each as what its student typed: the cells it names,
    the released skeleton elsewhere. Two mistakes that type the same cell are edits of the one
    reference answer (the same code with one bug each), not work written apart, so only
    mistakes typing different cells are independent of each other."""
    released = skeleton(name)
    return [Answers(m.name, {**released, **m.answers}) for m in mistakes(FOLDERS[name])]


@pytest.mark.parametrize("name", NAMES)
def test_honest_submissions_are_not_paired(name: str) -> None:
    submissions = independent(name)
    typed = {s.student: set(m.answers) for s, m in zip(submissions, mistakes(FOLDERS[name]),
                                                        strict=True)}  # fmt: skip
    pairs = similar(name, submissions, skeleton(name))
    apart = [p.students for p in pairs if not typed[p.students[0]] & typed[p.students[1]]]
    assert apart == []
    # and the comparison sees them: with no threshold, pairs of independent work are scored
    scored = similar(name, submissions, skeleton(name), threshold=0.01, min_matched=1)
    assert any(not typed[p.students[0]] & typed[p.students[1]] for p in scored)


def test_bad_threshold_is_refused() -> None:
    with pytest.raises(ValueError, match="threshold"):
        similar("so3-exp-log", [], {}, threshold=0)
    assert MIN_MATCHED > 0


# Two students, the second with the first one's code renamed, compared in a process of its own
PAIRS_OF_ONE_CLASS = """
import json, re, sys
from pathlib import Path
from grader.similarity import Answers, similar
code = Path("solutions/so3.py").read_text().split("\\n\\n\\n")
cells = {f"c{i}": part for i, part in enumerate(code[1:7])}
renamed = {c: re.sub(r"\\bR\\b", "rot", part) for c, part in cells.items()}
class_ = [Answers("ann", cells), Answers("bob", renamed)]
print(json.dumps([p.to_dict() for p in similar("a", class_, {c: "" for c in cells})]))
"""


def test_the_same_class_gets_the_same_pairs_in_every_process(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Python salts its string hashes per process (PYTHONHASHSEED): the scores, matches and
    marked ranges must not depend on it. This process's pairs against those of a process with
    another hash seed than this one's."""
    import contextlib
    import io
    import json
    import os
    import subprocess
    import sys

    here = os.environ.get("PYTHONHASHSEED", "random")
    other = "2" if here == "1" else "1"
    folder = FOLDERS[NAMES[0]].parents[1]
    result = subprocess.run(
        [sys.executable, "-c", PAIRS_OF_ONE_CLASS],
        capture_output=True,
        text=True,
        check=True,
        cwd=folder,
        env={**os.environ, "PYTHONHASHSEED": other},
    )
    monkeypatch.chdir(folder)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(PAIRS_OF_ONE_CLASS, {})
    found = [result.stdout, printed.getvalue()]
    assert here != other and sys.flags.hash_randomization, (here, other)
    (pair,) = json.loads(found[0])
    assert pair["students"] == ["ann", "bob"] and len(pair["cells"]) > 1, pair
    assert found[0] == found[1]
