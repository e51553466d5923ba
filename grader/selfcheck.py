"""Grade answer code against an assignment's catalogue in this process, without nbgrader.

For instructors and tests: the source notebook's code cells run in order in one namespace
(answer cells replaced by the code given), the graded cells send their results to a list
instead of a display, and the results are judged as the grader judges them
(``Assignment.judge``). No kernel and no sandbox: run only trusted code this way.

    python -m grader.selfcheck notebooks/<assignment>   # the notebook's own solution
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import nbformat

from grader.catalogue import Assignment
from grader.kernel import grading
from grader.verdicts import Status, Verdict


def answer_cells(nb: nbformat.NotebookNode) -> dict[str, str]:
    """The notebook's answer cells by cell id, without the solution delimiters."""
    return {
        cell.id: "\n".join(line for line in cell.source.splitlines() if "### " not in line)
        for cell in nb.cells
        if cell.metadata.get("nbgrader", {}).get("solution")
    }


def grade(assignment: Assignment, answers: Mapping[str, str] | None = None) -> dict[str, Verdict]:
    """The verdict of every graded cell, by grade id, for the source notebook with the answer
    cells of ``answers`` (cell id -> code) replaced; the others keep the notebook's solution."""
    nb = nbformat.read(assignment.folder / f"{assignment.notebook}.ipynb", as_version=4)
    answers = {**answer_cells(nb), **(answers or {})}
    sent: list = []
    verdicts = {}
    namespace: dict = {"__name__": "__main__"}
    previous = sys.modules.get("grading")
    publish, inputs_file = grading._publish, grading.INPUTS_FILE
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / grading.INPUTS_FILE
        assignment.write_inputs(path)
        sys.modules["grading"] = grading
        grading._publish = lambda mime, payload: sent.append((mime, payload))
        grading.INPUTS_FILE = str(path)
        try:
            for cell in nb.cells:
                if cell.cell_type != "code":
                    continue
                source = answers.get(cell.id, cell.source)
                grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
                sent.clear()
                try:
                    with contextlib.redirect_stdout(io.StringIO()):
                        exec(compile(source, f"<cell {cell.id}>", "exec"), namespace)
                    failed = False
                except Exception:  # a failing cell, as nbgrader would score it
                    failed = True
                test = assignment.test(grade_id) if grade_id else None
                if test is not None:
                    results = [p for mime, p in sent if mime == grading.RESULTS_MIME]
                    found = assignment.judge(test, results)
                    if failed and found.status == Status.PASSED:
                        found = replace(found, status=Status.ERROR)
                    verdicts[test.grade_id] = found
        finally:
            grading._publish, grading.INPUTS_FILE = publish, inputs_file
            if previous is None:
                sys.modules.pop("grading", None)
            else:
                sys.modules["grading"] = previous
    return verdicts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the assignment folder, notebooks/<name>")
    args = parser.parse_args(argv)
    assignment = Assignment.load(args.folder)
    nb = nbformat.read(assignment.folder / f"{assignment.notebook}.ipynb", as_version=4)
    problems = assignment.mismatches(nb)
    for grade_id, found in grade(assignment).items():
        if found.status != Status.PASSED:
            problems.append(f"{grade_id}: {found.message}")
    for line in problems:
        print(line)
    print(f"{assignment.name}: {'OK' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
