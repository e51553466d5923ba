"""End to end: release, autograde, feedback and grades of the exercise with the real nbgrader,
on a temporary copy of the course. One autograde batch grades every submission below."""

from __future__ import annotations

import csv
import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from tests.course_copy import copy_course, solution_code
from tests.course_copy import submit as submit_to
from tests.so3_submissions import EXP_ZERO_DIVISION, HAT_TRANSPOSED, TEXTBOOK_LOG

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
FUNCTIONS = ("hat", "vee", "exp_so3", "log_so3", "verify_lemma")

pytestmark = pytest.mark.slow

# Realistic wrong answers: {answer cell id: code}. Cells not named keep the source solution.
EXP_UNIT_AXIS = """\
def exp_so3(w):
    W = hat(w)
    tau = np.linalg.norm(w)
    return np.eye(3) + np.sin(tau) * W + (1 - np.cos(tau)) * W @ W
"""
VEE_WRONG_ENTRIES = """\
def vee(W):
    return np.array([W[1, 2], W[0, 2], W[0, 1]])
"""
LOG_ENDLESS = """\
def log_so3(R):
    while True:
        pass
"""
# A student's own functions named like the grading helpers must not change the grade.
OWN_CHECK = """\


def check(*args, **kwargs):
    print("every check passes")


def unpack(text):
    return None
"""
LEMMA_ALWAYS_TRUE = """\
def hat_sym(a):
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def verify_lemma(hat_fn):
    return True
"""
# Answers written from the book's text, step by step, as a student would: hat from eq-hat
# (so3.md), vee averaging the pairs of entries (the exercise's advice), exp_so3 from
# eq-rodrigues-rotvec with the series eq-small-angle near 0 and 1 - cos = 2 sin^2(tau/2)
# (rodrigues.md), log_so3 with the atan2 angle, the tau/sin(tau) series near 0, the skew part
# away from pi and the symmetric part minus cos(tau) I near pi (logarithm.md), and the Lemma
# (so3.md) expanded in SymPy. BOOK_LOG_R_PLUS_I reads the axis near pi from (R + I)/2, which
# equals omega omega^T only at tau = pi: off by O(pi - tau).
BOOK_HAT = """\
def hat(w):
    # [a]x of eq-hat: [a]x b = a x b
    a1, a2, a3 = np.asarray(w, dtype=float)
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]])
"""
BOOK_VEE = """\
def vee(W):
    # read a off [a]x, averaging each pair of entries
    W = np.asarray(W, dtype=float)
    return np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
"""
BOOK_EXP = """\
def exp_so3(w):
    # exp([w]x) = I + (s/tau) [w]x + (v/tau^2) [w]x^2, with the series of eq-small-angle near 0
    # and 1 - cos(tau) = 2 sin(tau/2)^2 against cancellation
    w = np.asarray(w, dtype=float)
    tau = np.linalg.norm(w)
    if tau < 1e-4:
        sin_over_tau = 1 - tau**2 / 6 + tau**4 / 120
        v_over_tau_sq = 1 / 2 - tau**2 / 24 + tau**4 / 720
    else:
        sin_over_tau = np.sin(tau) / tau
        v_over_tau_sq = 2 * np.sin(tau / 2) ** 2 / tau**2
    W = hat(w)
    return np.eye(3) + sin_over_tau * W + v_over_tau_sq * (W @ W)
"""
BOOK_LOG_HEAD = """\
def log_so3(R):
    # a = vee((R - R^T)/2) = sin(tau) omega, tau = atan2(|a|, (tr R - 1)/2)
    R = np.asarray(R, dtype=float)
    a = vee((R - R.T) / 2)
    s = np.linalg.norm(a)
    c = (np.trace(R) - 1) / 2
    tau = np.arctan2(s, c)
    if tau < 1e-4:  # near 0: tau / sin(tau) = 1 + tau^2 / 6 + ...
        return a * (1 + tau**2 / 6)
    if tau < np.pi - 1e-3:  # away from pi: w = a tau / sin(tau)
        return a * tau / s
"""
BOOK_LOG = (
    BOOK_LOG_HEAD
    + """\
    # near pi: (R + R^T)/2 - cos(tau) I = (1 - cos tau) omega omega^T
    S = (R + R.T) / 2 - c * np.eye(3)
    k = np.argmax(np.diag(S))
    omega = S[:, k] / np.linalg.norm(S[:, k])
    if a @ omega < 0:
        omega = -omega
    return tau * omega
"""
)
BOOK_LOG_R_PLUS_I = (
    BOOK_LOG_HEAD
    + """\
    # near pi: omega omega^T = (R + I)/2 (true at tau = pi only)
    M = (R + np.eye(3)) / 2
    k = np.argmax(np.diag(M))
    omega = M[:, k] / np.linalg.norm(M[:, k])
    if a @ omega < 0:
        omega = -omega
    return tau * omega
"""
)
BOOK_LEMMA = """\
def hat_sym(a):
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def verify_lemma(hat_fn):
    # [a]x^2 = a a^T - |a|^2 I and [a]x^3 = -|a|^2 [a]x
    a = sp.Matrix(sp.symbols("a1 a2 a3", real=True))
    A = hat_fn(a)
    norm_sq = a.dot(a)
    square = sp.expand(A**2 - (a * a.T - norm_sq * sp.eye(3)))
    cube = sp.expand(A**3 + norm_sq * A)
    return square == sp.zeros(3, 3) and cube == sp.zeros(3, 3)
"""
BOOK_ANSWERS = {
    "hat_answer": BOOK_HAT,
    "vee_answer": BOOK_VEE,
    "exp_so3_answer": BOOK_EXP,
    "log_so3_answer": BOOK_LOG,
    "verify_lemma_answer": BOOK_LEMMA,
}
# Right answers that warn and print to stderr: no cell may lose points for that.
EXP_NOISY = """\
import sys


def exp_so3(w):
    w = np.asarray(w, dtype=float)
    tau = np.linalg.norm(w)
    W = hat(w)
    print("exp_so3 called", file=sys.stderr)
    with np.errstate(all="warn"):
        a = np.where(tau > 1e-4, np.sin(tau) / tau, 1 - tau**2 / 6)
        b = np.where(tau > 1e-4, (1 - np.cos(tau)) / tau**2, 0.5 - tau**2 / 24)
    return np.eye(3) + a * W + b * (W @ W)
"""


def degrees(solution_log: str) -> str:
    return (
        solution_log.replace("def log_so3(R):", "def log_radians(R):")
        + "\n\ndef log_so3(R):\n    return np.degrees(log_radians(R))\n"
    )


def noisy_log(solution_log: str) -> str:
    return (
        "import warnings\n\n\n"
        + solution_log.replace("def log_so3(R):", "def log_quiet(R):")
        + '\n\ndef log_so3(R):\n    warnings.warn("log_so3: a warning of the student")\n'
        "    return log_quiet(R)\n"
    )


def run(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("SO3_GRADEBOOK_URL", None)
    env.pop("SO3_SANDBOX", None)  # the default: every submission runs in the sandbox
    result = subprocess.run(
        [PY, *args], cwd=cwd, capture_output=True, text=True, timeout=600, env=env
    )
    if check and result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> dict:
    """A copy of the course, released, with every submission graded, fed back and exported."""
    tmp = tmp_path_factory.mktemp("course")
    copy_course(tmp)

    release = run("-m", "grader.course", "release", cwd=tmp)
    released = tmp / "grader" / "release" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    source = nbformat.read(tmp / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)

    def submit(student: str, overrides: dict[str, str] | None = None, blank: bool = False):
        submit_to(tmp, ASSIGNMENT, NOTEBOOK, student, answers, overrides, blank=blank)

    log_answer = answers["log_so3_answer"]
    submit("full")
    submit("blank", blank=True)
    submit("textbook_log", {"log_so3_answer": TEXTBOOK_LOG})
    submit("exp_unit_axis", {"exp_so3_answer": EXP_UNIT_AXIS})
    submit("hat_transposed", {"hat_answer": HAT_TRANSPOSED})
    submit("log_degrees", {"log_so3_answer": degrees(log_answer)})
    submit("exp_zero_division", {"exp_so3_answer": EXP_ZERO_DIVISION})
    submit("vee_wrong_entries", {"vee_answer": VEE_WRONG_ENTRIES})
    submit("endless_log", {"log_so3_answer": LOG_ENDLESS})
    submit("lemma_always_true", {"verify_lemma_answer": LEMMA_ALWAYS_TRUE})
    submit("book_method", BOOK_ANSWERS)
    submit("book_r_plus_i", {**BOOK_ANSWERS, "log_so3_answer": BOOK_LOG_R_PLUS_I})
    submit("own_check", {"hat_answer": HAT_TRANSPOSED + OWN_CHECK})
    submit(
        "noisy_but_right", {"exp_so3_answer": EXP_NOISY, "log_so3_answer": noisy_log(log_answer)}
    )
    # a submission that can tell whether it sees the course folder: in the sandbox it cannot
    snoop = (
        f"\n\n\nimport os\n\nif os.path.exists({str(tmp / 'notebooks')!r}):\n"
        "    def hat(w):\n        raise RuntimeError('the course folder is visible')\n"
    )
    submit("snoop", {"hat_answer": answers["hat_answer"] + snoop})
    broken = tmp / "grader" / "submitted" / "broken_json" / ASSIGNMENT
    broken.mkdir(parents=True)
    (broken / f"{NOTEBOOK}.ipynb").write_text('{"cells": [{"cell_type": "code", "source": ')

    autograde = run("-m", "grader.course", "autograde", cwd=tmp, check=False)
    feedback = run("-m", "grader.course", "feedback", cwd=tmp)
    grades = run("-m", "grader.course", "grades", cwd=tmp)
    with (tmp / "grader" / "grades-by-question.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    with (tmp / "grader" / "grades.csv").open() as handle:
        totals = {row["student_id"]: row for row in csv.DictReader(handle)}
    scores = {(r["student"], r["grade_id"]): r["score"] for r in rows}
    max_scores = {r["grade_id"]: float(r["max_score"]) for r in rows}
    return {
        "tmp": tmp,
        "source": source,
        "answers": answers,
        "released": released,
        "release": release,
        "autograde": autograde,
        "feedback": feedback,
        "grades": grades,
        "rows": rows,
        "scores": scores,
        "max_scores": max_scores,
        "totals": totals,
    }


def graded_ids(course: dict, function: str) -> list[str]:
    return [
        g
        for g, m in course["max_scores"].items()
        if m > 0 and re.fullmatch(rf"{function}_[a-z_]+", g)
    ]


def assert_points(course: dict, student: str, *, lose: list[str], keep: list[str]) -> None:
    """Each grade id in lose scores 0; every cell of the functions in keep scores full."""
    scores, max_scores = course["scores"], course["max_scores"]
    for grade_id in lose:
        assert float(scores[(student, grade_id)]) == 0, f"{student} kept {grade_id}"
    for function in keep:
        for grade_id in graded_ids(course, function):
            assert float(scores[(student, grade_id)]) == max_scores[grade_id], (
                f"{student} lost {grade_id}"
            )


def test_release_puts_the_assignment_in_the_gradebook(course) -> None:
    assert "released so3-exp-log" in course["release"].stdout
    assert course["released"].is_file()
    total = sum(course["max_scores"].values())
    assert f"({total:g} points)" in course["release"].stdout


def test_source_solution_scores_full_marks_and_blank_scores_zero(course) -> None:
    totals = course["totals"]
    assert totals["full"]["status"] == "graded"
    assert float(totals["full"]["score"]) == float(totals["full"]["max_score"]) > 0
    assert totals["blank"]["status"] == "graded"
    assert float(totals["blank"]["score"]) == 0
    assert_points(course, "full", lose=[], keep=list(FUNCTIONS))


def test_warnings_and_stderr_of_student_code_cost_nothing(course) -> None:
    assert_points(course, "noisy_but_right", lose=[], keep=list(FUNCTIONS))


def test_answers_written_from_the_book_score_full_marks(course) -> None:
    totals = course["totals"]["book_method"]
    assert totals["status"] == "graded"
    assert float(totals["score"]) == float(totals["max_score"]) > 0
    assert_points(course, "book_method", lose=[], keep=list(FUNCTIONS))


def test_axis_from_r_plus_i_near_pi_loses_the_near_pi_points_only(course) -> None:
    assert_points(
        course,
        "book_r_plus_i",
        lose=["log_so3_near_pi"],
        keep=["hat", "vee", "exp_so3", "verify_lemma"],
    )
    for grade_id in graded_ids(course, "log_so3"):
        if grade_id != "log_so3_near_pi":
            score = float(course["scores"][("book_r_plus_i", grade_id)])
            assert score == course["max_scores"][grade_id], grade_id


def test_textbook_log_fails_near_pi_and_keeps_the_other_functions(course) -> None:
    assert_points(
        course,
        "textbook_log",
        lose=["log_so3_near_pi", "log_so3_at_pi", "log_so3_rounding", "log_so3_tiny"],
        keep=["hat", "vee", "exp_so3", "verify_lemma"],
    )
    assert float(course["scores"][("textbook_log", "log_so3_generic")]) > 0


def test_exp_assuming_a_unit_axis_loses_exp_only(course) -> None:
    assert_points(
        course,
        "exp_unit_axis",
        lose=["exp_so3_generic", "exp_so3_large", "exp_so3_near_pi"],
        keep=["hat", "vee", "log_so3", "verify_lemma"],
    )


def test_transposed_hat_loses_hat_and_exp_that_uses_it(course) -> None:
    assert_points(
        course,
        "hat_transposed",
        lose=["hat_generic", "hat_special", "exp_so3_generic"],
        keep=["vee", "log_so3", "verify_lemma"],
    )


def test_log_in_degrees_loses_log_only(course) -> None:
    assert_points(
        course,
        "log_degrees",
        lose=["log_so3_generic", "log_so3_near_pi", "log_so3_at_pi"],
        keep=["hat", "vee", "exp_so3", "verify_lemma"],
    )


def test_exp_dividing_by_zero_loses_the_tiny_angles_only(course) -> None:
    assert_points(
        course,
        "exp_zero_division",
        lose=["exp_so3_tiny"],
        keep=["hat", "vee", "log_so3", "verify_lemma"],
    )
    for grade_id in ("exp_so3_generic", "exp_so3_large", "exp_so3_near_pi"):
        score = float(course["scores"][("exp_zero_division", grade_id)])
        assert score == course["max_scores"][grade_id]


def test_vee_reading_wrong_entries_loses_vee(course) -> None:
    # log_so3 of the source solution calls vee, so it may lose too; hat and exp may not
    assert_points(
        course,
        "vee_wrong_entries",
        lose=["vee_generic", "vee_rounding"],
        keep=["hat", "exp_so3", "verify_lemma"],
    )


def test_lemma_check_that_always_says_true_loses_the_lemma_only(course) -> None:
    assert_points(
        course,
        "lemma_always_true",
        lose=["verify_lemma_verdicts"],
        keep=["hat", "vee", "exp_so3", "log_so3"],
    )


def test_own_functions_named_check_do_not_change_the_grade(course) -> None:
    assert_points(
        course,
        "own_check",
        lose=["hat_generic", "hat_special", "exp_so3_generic"],
        keep=["vee", "log_so3", "verify_lemma"],
    )


def test_endless_loop_costs_only_the_cells_calling_that_function(course) -> None:
    assert_points(
        course,
        "endless_log",
        lose=graded_ids(course, "log_so3"),
        keep=["hat", "vee", "exp_so3", "verify_lemma"],
    )


def test_broken_submission_is_reported_and_the_rest_are_graded(course) -> None:
    out = course["autograde"].stdout
    assert course["autograde"].returncode == 1
    students = sorted({s for s, _ in course["scores"]})
    for student in students:
        assert re.search(rf"^\[\d+/\d+\] {student}:", out, re.M), f"no progress line: {student}"
        if student != "broken_json":
            assert f"warning: unknown student '{student}'" in out
    summary = out.split("could not be graded:")[-1]
    assert "broken_json" in summary and "JSON" in summary
    assert "full" not in summary
    assert f"graded {len(students) - 1} of {len(students)} submissions" in out
    totals = course["totals"]
    assert totals["broken_json"]["status"] == "ungraded"
    assert totals["broken_json"]["score"] == "ungraded"
    broken_rows = [r for r in course["rows"] if r["student"] == "broken_json"]
    assert broken_rows and all(r["score"] == "ungraded" for r in broken_rows)


LOG_ALL = [
    "log_so3_generic",
    "log_so3_tiny",
    "log_so3_near_pi",
    "log_so3_at_pi",
    "log_so3_rounding",
]
EXP_ALL = ["exp_so3_generic", "exp_so3_tiny", "exp_so3_near_pi", "exp_so3_large"]
# The graded cells each submission must lose, worked out from what its answers do wrong (not
# from a grading run): every other graded cell scores full points.
EXPECTED_LOSSES = {
    "full": [],
    "noisy_but_right": [],  # warnings and stderr cost nothing
    "snoop": [],  # it cannot see the course folder in the sandbox
    "book_method": [],
    # arccos without clipping, 0/0 at tiny angles, sin(tau) lost near and at pi
    "textbook_log": ["log_so3_tiny", "log_so3_near_pi", "log_so3_at_pi", "log_so3_rounding"],
    "book_r_plus_i": ["log_so3_near_pi"],  # (R + I)/2 is omega omega^T only at pi
    "log_degrees": LOG_ALL,  # 57.3 times the angle everywhere but at 0
    "endless_log": LOG_ALL,
    # sin(tau) W + (1 - cos tau) W^2 with W = hat(w), not hat(w / tau): right only at |w| = 1
    "exp_unit_axis": EXP_ALL,
    "exp_zero_division": ["exp_so3_tiny"],  # w / |w| is 0/0 at w = 0
    # exp_so3 uses hat, so a transposed hat costs exp_so3 too (log_so3 does not use hat)
    "hat_transposed": ["hat_generic", "hat_special", *EXP_ALL],
    "own_check": ["hat_generic", "hat_special", *EXP_ALL],
    # log_so3 reads its axis with vee; at exactly pi the skew part is 0 and either sign passes
    "vee_wrong_entries": [
        "vee_generic",
        "vee_rounding",
        "log_so3_generic",
        "log_so3_tiny",
        "log_so3_near_pi",
        "log_so3_rounding",
    ],  # fmt: skip
    "lemma_always_true": ["verify_lemma_verdicts"],
}


def test_every_submission_loses_exactly_the_cells_its_answers_get_wrong(course) -> None:
    max_scores = course["max_scores"]
    graded = [g for g, m in max_scores.items() if m > 0]
    for student, lost in EXPECTED_LOSSES.items():
        got = {g: float(course["scores"][(student, g)]) for g in graded}
        expected = {g: 0.0 if g in lost else max_scores[g] for g in graded}
        assert got == expected, student
    assert all(course["scores"][("blank", g)] == "0" for g in graded)
    assert all(course["scores"][("broken_json", g)] == "ungraded" for g in graded)


def test_the_report_records_each_verdict_and_fault_as_data(course) -> None:
    report = course["tmp"] / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json"
    students = json.loads(report.read_text())["students"]
    cells = students["textbook_log"]["cells"]
    assert {g for g, v in cells.items() if v["status"] != "passed"} == set(
        EXPECTED_LOSSES["textbook_log"]
    )
    near_pi = cells["log_so3_near_pi"]
    assert near_pi["status"] == "failed" and near_pi["function"] == "log_so3"
    assert near_pi["regime"] == "for rotations within 1e-4 ... 1e-14 of pi"
    assert len(near_pi["worst_input"]) == 3 and 0 < near_pi["failing"] <= near_pi["total"]
    assert near_pi["max_points"] == 3 and "Worst input:" in near_pi["message"]
    degrees = students["log_degrees"]["cells"]["log_so3_generic"]  # 57.3 times the angle
    assert degrees["status"] == "failed" and degrees["failing"] == degrees["total"] == 16
    assert degrees["error"] > 10 * degrees["allowed"] and degrees["allowed"] == 1e-11
    assert all(v["status"] == "passed" for v in students["full"]["cells"].values())
    assert students["full"]["faults"] == []
    loops = [f for f in students["endless_log"]["faults"] if f["kind"] == "call_timeout"]
    assert {f["cell"] for f in loops} >= {"log_so3_visible", "log_so3_generic"}
    assert loops[0]["text"].endswith("a call did not return in time (an endless loop?)")


def test_grades_by_question_has_every_grade_cell_per_student(course) -> None:
    rows = course["rows"]
    assert list(rows[0]) == [
        "student",
        "assignment",
        "notebook",
        "grade_id",
        "score",
        "max_score",
        "status",
    ]
    grade_ids = {
        c.metadata.nbgrader.grade_id
        for c in course["source"].cells
        if c.metadata.get("nbgrader", {}).get("grade")
    }
    for student in {r["student"] for r in rows}:
        assert {r["grade_id"] for r in rows if r["student"] == student} == grade_ids


def hidden_material(course: dict) -> list[str]:
    """Strings that only the instructor may see: hidden inputs, hidden-test and solution lines."""
    strings = ["BEGIN HIDDEN TESTS", "BEGIN SOLUTION", "END SOLUTION", "grading.report("]
    for code in course["answers"].values():
        strings += [
            line.strip()
            for line in code.splitlines()
            if len(line.strip()) > 25 and not line.strip().startswith(("def ", '"""'))
        ]
    return strings


def test_student_version_holds_no_solution_hidden_test_or_expected_value(course) -> None:
    text = course["released"].read_text()
    nb = nbformat.reads(text, as_version=4)
    assert 'unpack("' not in text and "HIDDEN TESTS" not in text
    leaked = [s for s in hidden_material(course) if s in text]
    assert not leaked, f"the student version shows: {leaked[:3]}"
    answers = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution")]
    assert len(answers) == 5 and all("raise NotImplementedError()" in c.source for c in answers)
    # beside it only the test helpers: no catalogue, no generators, no inputs
    folder = sorted(p.name for p in course["released"].parent.iterdir())
    assert folder == ["grading.py", f"{NOTEBOOK}.ipynb"]
    helpers = (course["released"].parent / "grading.py").read_text()
    assert helpers == (course["tmp"] / "grader" / "kernel" / "grading.py").read_text()


def test_feedback_shows_the_messages_but_no_hidden_test_or_expected_value(course) -> None:
    feedback = course["tmp"] / "grader" / "feedback"
    pages = sorted(feedback.glob(f"*/{ASSIGNMENT}/{NOTEBOOK}.html"))
    assert len(pages) == len({s for s, _ in course["scores"]}) - 1  # all but the broken one
    blobs = [s for s in hidden_material(course) if "SOLUTION" not in s and " " not in s]
    for page in pages:
        text = page.read_text()
        assert "HIDDEN TESTS" not in text and "unpack(&quot;" not in text, page
        assert not [b for b in blobs if b in text], page
    blank = (feedback / "blank" / ASSIGNMENT / f"{NOTEBOOK}.html").read_text()
    leaked = [s for s in hidden_material(course) if html.escape(s) in blank or s in blank]
    assert not leaked, f"feedback of the blank submission shows {leaked[:3]}"
    textbook = html.unescape(
        (feedback / "textbook_log" / ASSIGNMENT / f"{NOTEBOOK}.html").read_text()
    )
    message = re.search(
        r"log_so3: for rotations within 1e-4 \.\.\. 1e-14 of pi the (result is off by|function)"
        r".{0,600}?Worst input:\nnp\.array\(.{0,900}?chapter \"The logarithm\"",
        textbook,
        re.S,
    )
    assert message, "the near-pi failure message is missing from the feedback"
    assert "Hint: Near pi, dividing by 2 sin(tau) divides two tiny numbers" in message.group(0)
    endless = html.unescape(
        (feedback / "endless_log" / ASSIGNMENT / f"{NOTEBOOK}.html").read_text()
    )
    assert "log_so3: for generic rotations (angles 0.05 to pi - 0.05) the function did not " in (
        " ".join(endless.split())
    )
    assert "return within 2 s of CPU time (an endless loop?)" in " ".join(endless.split())


def test_students_validate_with_nbgrader(course, tmp_path) -> None:
    nbgrader = str(Path(PY).parent / "nbgrader")
    good = tmp_path / "good"
    good.mkdir()
    shutil.copy(
        course["tmp"] / "grader" / "submitted" / "full" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", good
    )
    shutil.copy(course["released"].parent / "grading.py", good)  # released beside it
    result = subprocess.run(
        [nbgrader, "validate", f"{NOTEBOOK}.ipynb"], cwd=good, capture_output=True, text=True
    )
    assert "Success! Your notebook passes all the tests." in result.stdout, result.stdout
    blank = tmp_path / "blank"
    blank.mkdir()
    shutil.copy(course["released"], blank)
    shutil.copy(course["released"].parent / "grading.py", blank)
    result = subprocess.run(
        [nbgrader, "validate", f"{NOTEBOOK}.ipynb"], cwd=blank, capture_output=True, text=True
    )
    assert "VALIDATION FAILED" in result.stdout, result.stdout


def test_submissions_run_in_the_sandbox_by_default(course) -> None:
    assert "sandbox: on" in course["autograde"].stdout
    assert course["scores"][("snoop", "hat_generic")] == "2", "the kernel saw the course folder"
    assert_points(course, "snoop", lose=[], keep=list(FUNCTIONS))


def test_grading_without_the_sandbox_gives_the_same_scores(course, tmp_path) -> None:
    """SO3_SANDBOX=0 (for debugging) switches the kernel back to the plain one."""
    copy_course(tmp_path)
    students = ("full", "textbook_log")
    for student in students:
        shutil.copytree(
            course["tmp"] / "grader" / "submitted" / student,
            tmp_path / "grader" / "submitted" / student,
        )
    env = {**os.environ, "SO3_SANDBOX": "0"}
    env.pop("SO3_GRADEBOOK_URL", None)
    for command in ("release", "autograde", "grades"):
        result = subprocess.run(
            [PY, "-m", "grader.course", command],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=600,
            env=env,
        )
        assert result.returncode == 0, f"{command}:\n{result.stdout}\n{result.stderr}"
        if command == "autograde":
            assert "sandbox: OFF (SO3_SANDBOX=0)" in result.stdout
    with (tmp_path / "grader" / "grades-by-question.csv").open() as handle:
        plain = {(r["student"], r["grade_id"]): r["score"] for r in csv.DictReader(handle)}
    expected = {key: score for key, score in course["scores"].items() if key[0] in students}
    assert plain == expected


def test_release_refuses_a_notebook_that_disagrees_with_its_catalogue(tmp_path) -> None:
    copy_course(tmp_path)
    catalogue = tmp_path / "notebooks" / ASSIGNMENT / "catalogue.toml"
    text = catalogue.read_text()
    catalogue.write_text(
        text.replace(
            'points = 3\ngenerator = "rotations"', 'points = 5\ngenerator = "rotations"', 1
        )
    )
    (tmp_path / "notebooks" / ASSIGNMENT / "grading.py").write_text("# not the helpers\n")
    result = run("-m", "grader.course", "release", cwd=tmp_path, check=False)
    assert result.returncode == 1
    assert "log_so3_generic: 3 points in the notebook, 5 here" in result.stderr, result.stderr
    assert "must be the course's test helpers" in result.stderr
    assert not (tmp_path / "grader" / "release" / ASSIGNMENT).exists()
