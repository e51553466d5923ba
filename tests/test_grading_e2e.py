"""End to end: release, autograde, feedback and grades of every assignment with the real
nbgrader, in the sandbox, on the shared batch (tests/batch.py: per assignment the solution, a
blank notebook, its batch mistake twice, a hostile submission and a broken one). The mistakes
an assignment knows are graded in process by tests/test_assignments.py; here the sandboxed
path: what the commands print and write, what the hostile submission costs and what not."""

from __future__ import annotations

import html
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from tests.assignments import ASSIGNMENTS, stated_total
from tests.batch import (
    BLANK,
    BROKEN,
    BUGGY,
    FULL,
    GRADED,
    HOSTILE,
    SUBMITTED,
    TWIN,
    Assignment,
    Batch,
)
from tests.course_copy import copy_course, course_env, grade_rows, run_course

PY = sys.executable
NAMES = [folder.name for folder in ASSIGNMENTS]
# the shared batch: graded once, by the one worker of the group "batch" (conftest.py)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("batch")]


def scores_of(batch: Batch, a: Assignment, student: str) -> dict[str, float]:
    """grade id -> score of a graded cell with points, from grades-by-question.csv."""
    scores = batch.scores(a.name)
    return {g: float(scores[(student, g)]) for g in a.points}


def text_of(page: Path) -> str:
    """A page's text as one line: entities decoded, white space collapsed."""
    return " ".join(html.unescape(page.read_text()).split())


@pytest.fixture(params=NAMES)
def assignment(request, batch: Batch) -> Assignment:
    return batch.assignments[request.param]


# -- release -------------------------------------------------------------------------------


def test_one_release_puts_every_assignment_in_the_gradebook_with_its_points(batch) -> None:
    out = batch.release.stdout
    assert sorted(batch.assignments) == NAMES and len(NAMES) >= 2
    for a in batch.assignments.values():
        total = sum(a.points.values())
        assert total == stated_total(batch.root / "notebooks" / a.name) > 0
        assert f"released {a.name} ({total:g} points)" in out, out
        released = batch.root / "grader" / "release" / a.name / f"{a.notebook}.ipynb"
        assert released.is_file()
        rows = [r for r in batch.by_question if r["assignment"] == a.name]
        max_scores = {r["grade_id"]: float(r["max_score"]) for r in rows}
        graded = {g: m for g, m in max_scores.items() if m > 0}
        assert graded == a.points  # every graded cell in the gradebook, with its points
        visible = {
            c.metadata.nbgrader.grade_id
            for c in a.source.cells
            if c.metadata.get("nbgrader", {}).get("grade") and not c.metadata.nbgrader.points
        }
        assert visible and all(max_scores[g] == 0 for g in visible)


def solution_lines(source: str) -> list[str]:
    """The lines nbgrader replaces in an answer cell: those between its solution delimiters
    (the def line and the docstring above them are the student's), or, in a cell without
    delimiters, every line."""
    lines = source.splitlines()
    if not any("### BEGIN SOLUTION" in line for line in lines):
        return lines
    found, inside = [], False
    for line in lines:
        if "### BEGIN SOLUTION" in line or "### END SOLUTION" in line:
            inside = "BEGIN" in line
        elif inside:
            found.append(line)
    return found


def hidden_material(a: Assignment) -> list[str]:
    """Strings that only the instructor may see: hidden inputs, hidden-test and solution lines."""
    strings = ["BEGIN HIDDEN TESTS", "BEGIN SOLUTION", "END SOLUTION", "grading.report("]
    for cell in a.source.cells:
        if not cell.metadata.get("nbgrader", {}).get("solution"):
            continue
        strings += [
            line.strip()
            for line in solution_lines(cell.source)
            if len(line.strip()) > 25 and not line.strip().startswith(("def ", '"""'))
        ]
    return strings


def test_student_version_holds_no_solution_hidden_test_or_expected_value(batch, assignment) -> None:
    released = batch.root / "grader" / "release" / assignment.name / f"{assignment.notebook}.ipynb"
    text = released.read_text()
    nb = nbformat.reads(text, as_version=4)
    assert 'unpack("' not in text and "HIDDEN TESTS" not in text
    leaked = [s for s in hidden_material(assignment) if s in text]
    assert not leaked, f"the student version shows: {leaked[:3]}"
    answers = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution")]
    assert len(answers) == len(assignment.answers)
    assert all("raise NotImplementedError()" in c.source for c in answers)
    # beside it only the test helpers: no catalogue, no generators, no mistakes, no inputs
    folder = sorted(p.name for p in released.parent.iterdir())
    assert folder == ["grading.py", f"{assignment.notebook}.ipynb"]
    helpers = (released.parent / "grading.py").read_text()
    assert helpers == (batch.root / "grader" / "kernel" / "grading.py").read_text()


@pytest.mark.parametrize("name", NAMES)
def test_release_refuses_a_notebook_that_disagrees_with_its_catalogue(tmp_path, name) -> None:
    copy_course(tmp_path, assignments=(name,))
    catalogue = tmp_path / "notebooks" / name / "catalogue.toml"
    text = catalogue.read_text()
    match = re.search(r'grade_id = "(\w+)"\n(?:.*\n)*?points = (\d+)\n', text)
    grade_id, points = match.group(1), int(match.group(2))
    start, end = match.span(2)
    catalogue.write_text(text[:start] + str(points + 2) + text[end:])
    (tmp_path / "notebooks" / name / "grading.py").write_text("# not the helpers\n")
    result = run_course(tmp_path, "release", name)
    assert result.returncode == 1
    message = f"{grade_id}: {points} points in the notebook, {points + 2} here"
    assert message in result.stderr, result.stderr
    assert "must be the course's test helpers" in result.stderr
    assert not (tmp_path / "grader" / "release" / name).exists()


# -- autograde -----------------------------------------------------------------------------


def test_every_submission_scores_what_its_answers_earn(batch, assignment) -> None:
    """The solution full marks, the blank notebook 0, the mistake exactly its cells (twice,
    also beside functions named like the test helpers), the hostile submission the cells it
    broke or that ran after its kernel ended; the broken notebook is ungraded."""
    for student, expected in assignment.expected.items():
        assert scores_of(batch, assignment, student) == expected, student
    assert 0 < len(assignment.mistake.loses) < len(assignment.points)
    hostile = assignment.expected[HOSTILE]
    assert 0 < sum(hostile.values()) < sum(assignment.points.values())
    scores = batch.scores(assignment.name)
    assert all(scores[(BROKEN, g)] == "ungraded" for g in assignment.points)
    full = batch.total(assignment.name, FULL)
    assert full["status"] == "graded"
    assert float(full["score"]) == float(full["max_score"]) == sum(assignment.points.values())
    assert float(batch.total(assignment.name, BLANK)["score"]) == 0


def test_submissions_run_in_the_sandbox_by_default(batch, assignment) -> None:
    """The hostile submission ends its kernel if it sees the course folder, before its first
    graded cell: it keeps the points of the cells before its own exit."""
    assert "sandbox: on" in batch.autograde.stdout
    kept = [g for g, p in assignment.expected[HOSTILE].items() if p > 0]
    assert kept and all(scores_of(batch, assignment, HOSTILE)[g] > 0 for g in kept)


def test_warnings_stderr_tampering_and_own_helpers_cost_nothing(batch, assignment) -> None:
    """The hostile functions print to stderr and warn on every call; its emptied test cell is
    restored; a student's own check and unpack leave the mistake's grade as it is."""
    hostile = scores_of(batch, assignment, HOSTILE)
    noisy = [g for g in assignment.points if assignment.expected[HOSTILE][g] > 0]
    assert noisy and all(hostile[g] == assignment.points[g] for g in noisy)
    assert hostile[assignment.tampered] == assignment.points[assignment.tampered] > 0
    assert scores_of(batch, assignment, TWIN) == scores_of(batch, assignment, BUGGY)


def test_broken_submission_is_reported_and_the_rest_are_graded(batch) -> None:
    out = batch.autograde.stdout
    assert batch.autograde.returncode == 1, out
    # one section per assignment, each after a line "== <assignment>"
    sections = [part for part in re.split(r"^== [\w-]+$", out, flags=re.M) if "to grade" in part]
    assert len(sections) == len(NAMES), out
    for section in sections:
        for student in SUBMITTED:
            found = re.search(rf"^\[\d+/\d+\] {student}:", section, re.M)
            assert found, f"no progress line: {student}"
        total = len(SUBMITTED)
        assert f"graded {total - 1} of {total} submissions" in section, section
        summary = section.split("could not be graded:")[-1]
        assert BROKEN in summary and "JSON" in summary
        assert FULL not in summary
    for student in GRADED:
        assert f"warning: unknown student '{student}'" in out
    for name in NAMES:
        row = batch.total(name, BROKEN)
        assert row["status"] == "ungraded" and row["score"] == "ungraded"


def test_endless_loops_cost_only_the_cells_calling_those_functions(batch, assignment) -> None:
    records = batch.record(assignment.name)
    loops = [f for f in records[HOSTILE]["faults"] if f["kind"] == "call_timeout"]
    endless = {g for g, f in assignment.function.items() if f in assignment.endless}
    assert endless and {f["cell"] for f in loops} >= endless
    assert all(
        f["text"].endswith("a call did not return in time (an endless loop?)") for f in loops
    )
    assert all(scores_of(batch, assignment, HOSTILE)[g] == 0 for g in endless)


def test_the_report_records_each_verdict_and_fault_as_data(batch, assignment) -> None:
    students = batch.record(assignment.name)
    cells = students[BUGGY]["cells"]
    lost = assignment.mistake.loses
    assert {g for g, v in cells.items() if v["status"] != "passed"} == set(lost)
    for grade_id in lost:
        verdict = cells[grade_id]
        assert (
            verdict["status"] == "failed" and verdict["function"] == assignment.function[grade_id]
        )
        assert verdict["regime"] == assignment.regime(grade_id)
        assert verdict["max_points"] == assignment.points[grade_id]
        if verdict["total"]:
            assert 0 < verdict["failing"] <= verdict["total"]
        if verdict["worst_input"] is not None:
            assert "Worst input:" in verdict["message"]
        if verdict.get("error") is not None and verdict.get("allowed") is not None:
            assert verdict["error"] > verdict["allowed"]
    assert all(v["status"] == "passed" for v in students[FULL]["cells"].values())
    assert students[FULL]["faults"] == []
    hostile = students[HOSTILE]
    raised = {g for g, f in assignment.function.items() if f in assignment.raising}
    for grade_id in raised:
        assert hostile["cells"][grade_id]["failure"] == "raised KeyError", grade_id
    deaths = [f for f in hostile["faults"] if f["cell"] == assignment.exit_cell]
    assert deaths, hostile["faults"]


# -- grades and feedback -------------------------------------------------------------------


def test_grades_by_question_has_every_grade_cell_per_student(batch, assignment) -> None:
    rows = [r for r in batch.by_question if r["assignment"] == assignment.name]
    assert list(rows[0]) == [
        "student",
        "assignment",
        "notebook",
        "grade_id",
        "score",
        "max_score",
        "status",
        "raw_score",
        "late_penalty",
        "final_score",
    ]
    grade_ids = {
        c.metadata.nbgrader.grade_id
        for c in assignment.source.cells
        if c.metadata.get("nbgrader", {}).get("grade")
    }
    students = {r["student"] for r in rows}
    assert students >= set(SUBMITTED)
    for student in students:
        assert {r["grade_id"] for r in rows if r["student"] == student} == grade_ids


def test_feedback_shows_the_messages_but_no_hidden_test_or_expected_value(
    batch, assignment
) -> None:
    pages = sorted((batch.root / "grader" / "feedback").glob(f"*/{assignment.name}/*.html"))
    assert sorted(p.parent.parent.name for p in pages) == sorted(GRADED)  # not the broken one
    hidden = hidden_material(assignment)
    blobs = [s for s in hidden if "SOLUTION" not in s and " " not in s]
    for page in pages:
        text = page.read_text()
        assert "HIDDEN TESTS" not in text and "unpack(&quot;" not in text, page
        assert not [b for b in blobs if b in text], page
    blank = batch.feedback_page(assignment.name, BLANK).read_text()
    leaked = [s for s in hidden if html.escape(s) in blank or s in blank]
    assert not leaked, f"feedback of the blank submission shows {leaked[:3]}"
    buggy = text_of(batch.feedback_page(assignment.name, BUGGY))
    for grade_id in assignment.mistake.loses:
        function, regime = assignment.function[grade_id], assignment.regime(grade_id)
        assert f"{function}: {regime} the " in buggy, grade_id
        assert " ".join(assignment.hint(grade_id).split()) in buggy, grade_id
    for grade_id, text in assignment.mistake.messages.items():
        assert " ".join(text.split()) in buggy, grade_id
    hostile = text_of(batch.feedback_page(assignment.name, HOSTILE))
    for grade_id, function in assignment.function.items():
        if function in assignment.endless:
            regime = assignment.regime(grade_id)
            said = f"{function}: {regime} the function did not return within "
            assert said in hostile, grade_id
    assert re.search(r"return within [\d.]+ s of CPU time \(an endless loop\?\)", hostile)


@pytest.mark.parametrize("name", NAMES)
def test_students_validate_with_nbgrader(batch, tmp_path, name) -> None:
    nbgrader = str(Path(PY).parent / "nbgrader")
    a = batch.assignments[name]
    notebook = f"{a.notebook}.ipynb"
    released = batch.root / "grader" / "release" / name
    for student, said in ((FULL, "Success! Your notebook passes all the tests."),
                          (BLANK, "VALIDATION FAILED")):  # fmt: skip
        folder = tmp_path / student
        folder.mkdir()
        shutil.copy(batch.root / "grader" / "submitted" / student / name / notebook, folder)
        shutil.copy(released / "grading.py", folder)  # released beside it
        result = subprocess.run(
            [nbgrader, "validate", notebook],
            cwd=folder,
            capture_output=True,
            text=True,
            env=course_env(),
        )
        assert said in result.stdout, result.stdout


def test_grading_without_the_sandbox_gives_the_same_scores(batch, tmp_path) -> None:
    """SO3_SANDBOX=0 (for debugging) switches the kernel back to the plain one."""
    copy_course(tmp_path, assignments=tuple(NAMES))
    students = (BUGGY,)  # cells passed and cells failed, in every assignment
    for student in students:
        shutil.copytree(
            batch.root / "grader" / "submitted" / student,
            tmp_path / "grader" / "submitted" / student,
        )
    env = course_env(SO3_SANDBOX="0")
    assert run_course(tmp_path, "release", env=env).returncode == 0
    result = run_course(tmp_path, "autograde", "--jobs", "1", env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "sandbox: OFF (SO3_SANDBOX=0)" in result.stdout
    plain = grade_rows(tmp_path, env=env)
    rows = [r for r in batch.by_question if r["student"] in students]
    expected = {(r["student"], r["grade_id"]): r["score"] for r in rows}
    assert len(NAMES) > 1 and len({r["assignment"] for r in rows}) == len(NAMES)
    # grade_rows keys by student and grade id: no grade id is in two assignments
    assert len(expected) == len(rows)
    assert plain == expected
