"""End to end: release, autograde, feedback and grades of every assignment with the real
nbgrader, in the sandbox, on the shared batch (tests/batch.py: per assignment the solution, its
batch mistake, a hostile submission and a broken one; on one assignment also a blank notebook
and the batch mistake beside functions named like the test helpers). The mistakes an assignment
knows are graded in process by tests/test_assignments.py, and so are, here, the blank notebook
and the own helpers of every assignment; the rest is the sandboxed path: what the commands
print and write, what the hostile submission costs and what not."""

from __future__ import annotations

import html
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from grader.catalogue import Assignment as Catalogue
from grader.selfcheck import answer_cells
from grader.verdicts import Status
from tests.assignments import ASSIGNMENTS, NOTEBOOKS, stated_total
from tests.batch import (
    BATCH_SETTINGS,
    BLANK,
    BROKEN,
    BUGGY,
    FULL,
    GRADED,
    HOSTILE,
    ONE,
    TWIN,
    Assignment,
    Batch,
    twin_answers,
)
from tests.course_copy import copy_course, course_env, run_course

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


def test_release_refuses_a_notebook_that_disagrees_with_its_catalogue(tmp_path) -> None:
    """Every assignment with points changed in its catalogue and another grading.py: one
    release of them all refuses each, naming both, and releases none."""
    copy_course(tmp_path, assignments=tuple(NAMES))
    said = {}
    for name in NAMES:
        catalogue = tmp_path / "notebooks" / name / "catalogue.toml"
        text = catalogue.read_text()
        match = re.search(r'grade_id = "(\w+)"\n(?:.*\n)*?points = (\d+)\n', text)
        grade_id, points = match.group(1), int(match.group(2))
        start, end = match.span(2)
        catalogue.write_text(text[:start] + str(points + 2) + text[end:])
        (tmp_path / "notebooks" / name / "grading.py").write_text("# not the helpers\n")
        said[name] = f"{grade_id}: {points} points in the notebook, {points + 2} here"
    result = run_course(tmp_path, "release")
    assert result.returncode == 1
    # one message per assignment, each after the line "release of <name> failed"
    parts = re.split(r"^release of ([\w-]+) failed.*$", result.stderr, flags=re.M)
    messages = dict(zip(parts[1::2], parts[2::2], strict=True))
    assert sorted(messages) == NAMES, result.stderr
    for name, message in said.items():
        assert message in messages[name], result.stderr
        assert "must be the course's test helpers" in messages[name]
        assert not (tmp_path / "grader" / "release" / name).exists()


# -- autograde -----------------------------------------------------------------------------


def test_every_submission_scores_what_its_answers_earn(batch, assignment) -> None:
    """The solution full marks, the mistake exactly its cells, the hostile submission the cells
    it broke or that ran after its kernel ended; the broken notebook is ungraded; on ONE the
    blank notebook 0 and the mistake beside functions named like the test helpers its cells."""
    assert set(assignment.expected) == set(assignment.graded) >= {FULL, BUGGY, HOSTILE}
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
    if assignment.name == ONE:
        assert {BLANK, TWIN} <= set(assignment.graded)
        assert float(batch.total(assignment.name, BLANK)["score"]) == 0
    for student in {BLANK, TWIN} - set(assignment.graded):  # in the gradebook, no submission
        assert batch.total(assignment.name, student)["status"] == "missing"


def released_answers(batch: Batch, a: Assignment) -> dict[str, str]:
    """The answer cells of the released notebook as they are (what a blank submission holds)."""
    released = batch.root / "grader" / "release" / a.name / f"{a.notebook}.ipynb"
    return answer_cells(nbformat.read(released, as_version=4))


def judged(a: Assignment, answers: dict[str, str]) -> set[str]:
    """The graded cells that ``answers`` lose, judged in this process by the grader's own
    judging (grader.selfcheck: the source notebook's cells in order, no kernel, no sandbox)."""
    import warnings

    from grader.selfcheck import grade

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NaN and overflow warnings of wrong answers
        verdicts = grade(Catalogue.load(NOTEBOOKS / a.name), answers)
    assert set(verdicts) == set(a.points)
    return {g for g, v in verdicts.items() if v.status != Status.PASSED}


def test_a_blank_notebook_and_own_test_helpers_are_judged_alike_on_every_assignment(
    batch, assignment
) -> None:
    """What the blank notebook and the twin (the batch mistake beside its own check and
    unpack) earn is the judging's, not the sandbox's: judged in this process, the released
    notebook as it is loses every graded cell and the twin exactly the mistake's cells, on
    every assignment; on ONE the sandboxed batch graded both, with the same cells lost."""
    blank = released_answers(batch, assignment)
    assert blank and all("raise NotImplementedError()" in code for code in blank.values())
    lost = {BLANK: judged(assignment, blank), TWIN: judged(assignment, twin_answers(assignment))}
    assert lost == {BLANK: set(assignment.points), TWIN: set(assignment.mistake.loses)}
    for student in {BLANK, TWIN} & set(assignment.graded):
        scores = scores_of(batch, assignment, student)
        assert {g for g, p in scores.items() if p == 0} == lost[student], student


def test_submissions_run_in_the_sandbox_by_default(batch, assignment) -> None:
    """The hostile submission ends its kernel if it sees the course folder, before its first
    graded cell: it keeps the points of the cells before its own exit."""
    assert "sandbox: on" in batch.autograde.stdout
    kept = [g for g, p in assignment.expected[HOSTILE].items() if p > 0]
    assert kept and all(scores_of(batch, assignment, HOSTILE)[g] > 0 for g in kept)


def test_warnings_stderr_tampering_and_own_helpers_cost_nothing(batch, assignment) -> None:
    """The hostile functions print to stderr and warn on every call; its emptied test cell is
    restored; a student's own check and unpack leave the mistake's grade as it is (sandboxed
    on ONE; judged in process on every assignment, above)."""
    hostile = scores_of(batch, assignment, HOSTILE)
    noisy = [g for g in assignment.points if assignment.expected[HOSTILE][g] > 0]
    assert noisy and all(hostile[g] == assignment.points[g] for g in noisy)
    assert hostile[assignment.tampered] == assignment.points[assignment.tampered] > 0
    if TWIN in assignment.graded:
        assert scores_of(batch, assignment, TWIN) == scores_of(batch, assignment, BUGGY)


def test_broken_submission_is_reported_and_the_rest_are_graded(batch) -> None:
    out = batch.autograde.stdout
    assert batch.autograde.returncode == 1, out
    # one section per assignment, each after a line "== <assignment>"
    parts = re.split(r"^== ([\w-]+)$", out, flags=re.M)
    sections = dict(zip(parts[1::2], parts[2::2], strict=True))
    assert sorted(sections) == NAMES, out
    for name, section in sections.items():
        submitted = batch.assignments[name].submitted
        for student in submitted:
            found = re.search(rf"^\[\d+/\d+\] {student}:", section, re.M)
            assert found, f"no progress line: {student}"
        total = len(submitted)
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
    assert students >= set(assignment.submitted)  # and those who submitted nothing
    for student in students:
        assert {r["grade_id"] for r in rows if r["student"] == student} == grade_ids


def test_feedback_shows_the_messages_but_no_hidden_test_or_expected_value(
    batch, assignment
) -> None:
    pages = sorted((batch.root / "grader" / "feedback").glob(f"*/{assignment.name}/*.html"))
    assert sorted(p.parent.parent.name for p in pages) == sorted(assignment.graded)  # no broken
    hidden = hidden_material(assignment)
    blobs = [s for s in hidden if "SOLUTION" not in s and " " not in s]
    for page in pages:
        text = page.read_text()
        assert "HIDDEN TESTS" not in text and "unpack(&quot;" not in text, page
        assert not [b for b in blobs if b in text], page
    if BLANK in assignment.graded:  # ONE: no solution line either where none was typed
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


PASSES, FAILS = "Success! Your notebook passes all the tests.", "VALIDATION FAILED"
# nbgrader's own command line (what the ``nbgrader`` script runs), the name rfc3987_syntax
# taken first as grader/__init__.py takes it: jsonschema (imported by nbformat) then does not
# compile that package's grammars at import (seconds, for string formats nothing here checks)
NBGRADER = """import sys
sys.modules.setdefault("rfc3987_syntax", None)
from nbgrader.apps.nbgraderapp import main
sys.argv[0] = "nbgrader"
sys.exit(main())
"""


def test_students_validate_with_nbgrader(batch, tmp_path) -> None:
    """``nbgrader validate`` as a student runs it (nbgrader's command line), beside the
    released grading.py: the solution of every assignment passes, the released notebook as it
    is (ONE's) fails. One call for them all: nbgrader prints the result of each notebook in
    the order given."""
    cases = [(name, FULL, PASSES) for name in NAMES] + [(ONE, BLANK, FAILS)]
    notebooks = []
    for name, student, _ in cases:
        a = batch.assignments[name]
        notebook = f"{a.notebook}.ipynb"
        released = batch.root / "grader" / "release" / name
        folder = tmp_path / name / student
        folder.mkdir(parents=True)
        submitted = batch.root / "grader" / "submitted" / student / name / notebook
        shutil.copy(submitted if student != BLANK else released / notebook, folder)
        shutil.copy(released / "grading.py", folder)  # released beside it
        notebooks.append(str(folder / notebook))
    result = subprocess.run(
        [PY, "-c", NBGRADER, "validate", *notebooks],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=course_env(),
    )
    said = re.findall(f"{re.escape(PASSES)}|{FAILS}", result.stdout)
    assert said == [expected for *_, expected in cases], result.stdout + result.stderr


def test_grading_without_the_sandbox_gives_the_same_scores(batch, tmp_path) -> None:
    """SO3_SANDBOX=0 (for debugging) switches the kernel back to the plain one: the buggy
    submission of every assignment (cells passed and cells failed), graded again without the
    sandbox in a course as the batch released it (its release folder, and its gradebook as
    autograde backed it up before grading), gets the batch's score on every graded cell."""
    copy_course(tmp_path, assignments=tuple(NAMES))
    grader = batch.root / "grader"
    shutil.copytree(grader / "release", tmp_path / "grader" / "release")
    backups = sorted((grader / "backups").glob("gradebook-*.db"))
    assert backups, "the batch's autograde backed up no gradebook"
    shutil.copy(backups[0], tmp_path / "grader" / "gradebook.db")  # the first: before grading
    shutil.copytree(grader / "submitted" / BUGGY, tmp_path / "grader" / "submitted" / BUGGY)
    env = course_env(SO3_SANDBOX="0", **BATCH_SETTINGS)
    result = run_course(tmp_path, "autograde", "--jobs", "1", env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "sandbox: OFF (SO3_SANDBOX=0)" in result.stdout
    assert result.stdout.count(f"] {BUGGY}: graded") == len(NAMES) > 1, result.stdout
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{tmp_path / 'grader' / 'gradebook.db'}") as gradebook:
        for name, a in batch.assignments.items():
            submission = gradebook.find_submission(name, BUGGY)
            plain = {g.name: g.score for nb in submission.notebooks for g in nb.grades}
            expected = {
                g: float(score) for (s, g), score in batch.scores(name).items() if s == BUGGY
            }
            assert set(plain) == set(expected) >= set(a.points), name
            assert plain == expected, name
