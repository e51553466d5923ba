"""The class report and the feedback summary, on a batch with known mistakes.

One autograde batch (sandboxed, on a copy of the course) grades the submissions below; then
`course.py feedback` and `course.py grades` (which writes the class report) run. The report's
figures are recomputed here from the CSV files nbgrader's gradebook was exported to, the
grouping of failures is checked against the mistakes put in, and the report and a feedback
page are opened in headless Chromium with every request recorded.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from urllib.parse import urlsplit

import nbformat
import numpy as np
import pytest
from playwright.sync_api import sync_playwright

import solutions
from tests.course_copy import copy_course, solution_code
from tests.course_copy import submit as submit_to
from tests.so3_submissions import EXP_ZERO_DIVISION, HAT_TRANSPOSED, TEXTBOOK_LOG

pytestmark = pytest.mark.slow

ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update"]  # fmt: skip

VEE_RAISES = """\
def vee(W):
    raise KeyError("no vee yet")
"""
MISTAKES = {
    "exp_nan_1": {"exp_so3_answer": EXP_ZERO_DIVISION},
    "exp_nan_2": {"exp_so3_answer": EXP_ZERO_DIVISION},
    "exp_nan_3": {"exp_so3_answer": EXP_ZERO_DIVISION},
    "hat_swapped_1": {"hat_answer": HAT_TRANSPOSED},
    "hat_swapped_2": {"hat_answer": HAT_TRANSPOSED},
    "textbook_log": {"log_so3_answer": TEXTBOOK_LOG},
    "vee_raises": {"vee_answer": VEE_RAISES},
}


def run(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("SO3_GRADEBOOK_URL", None)
    env.pop("SO3_SANDBOX", None)
    env.pop("SO3_BOOK_URL", None)
    result = subprocess.run(
        [sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=900, env=env
    )
    if check and result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> dict:
    """The course copy after release, one autograde batch, feedback and grades."""
    tmp = copy_course(tmp_path_factory.mktemp("report"))
    run("-m", "grader.course", "release", cwd=tmp)
    source = nbformat.read(tmp / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)

    def tamper_with_hat_generic(nb: nbformat.NotebookNode) -> None:
        for cell in nb.cells:
            if cell.metadata.get("nbgrader", {}).get("grade_id") == "hat_generic":
                cell.source = "pass"

    def submit(student: str, overrides: dict[str, str], tamper: bool = False) -> None:
        edit = tamper_with_hat_generic if tamper else None
        submit_to(tmp, ASSIGNMENT, NOTEBOOK, student, answers, overrides, edit=edit)

    submit("full", {})
    for student, overrides in MISTAKES.items():
        submit(student, overrides)
    submit("tampered", {}, tamper=True)
    broken = tmp / "grader" / "submitted" / "broken_json" / ASSIGNMENT
    broken.mkdir(parents=True)
    (broken / f"{NOTEBOOK}.ipynb").write_text('{"cells": [')
    # a student of the gradebook who submitted nothing
    code = (
        "from grader.course import Course\n"
        "with Course().gradebook() as gb:\n"
        "    gb.update_or_create_student('absent')\n"
    )
    run("-c", code, cwd=tmp)
    autograde = run("-m", "grader.course", "autograde", cwd=tmp, check=False)
    run("-m", "grader.course", "feedback", cwd=tmp)
    grades = run("-m", "grader.course", "grades", cwd=tmp)
    reports = tmp / "grader" / "reports"
    return {
        "tmp": tmp,
        "autograde": autograde,
        "grades": grades,
        "report": json.loads((reports / f"class-{ASSIGNMENT}.json").read_text()),
        "html": reports / f"class-{ASSIGNMENT}.html",
        "records": json.loads((reports / f"autograde-{ASSIGNMENT}.json").read_text()),
        "by_question": read_csv(tmp / "grader" / "grades-by-question.csv"),
        "totals": read_csv(tmp / "grader" / "grades.csv"),
        "feedback": tmp / "grader" / "feedback",
    }


def graded_rows(course: dict) -> list[dict]:
    return [r for r in course["by_question"] if r["status"] == "graded"]


def question(course: dict, grade_id: str) -> dict:
    return next(q for q in course["report"]["questions"] if q["grade_id"] == grade_id)


# -- the report's figures, recomputed from the CSV files ------------------------------------


def test_make_grades_writes_the_report(course) -> None:
    assert "class report: grader/reports/class-so3-exp-log.html" in course["grades"].stdout
    assert course["html"].is_file()


def test_counts_mean_and_median_agree_with_grades_csv(course) -> None:
    report, totals = course["report"]["totals"], course["totals"]
    status = [row["status"] for row in totals]
    assert report["graded"] == status.count("graded") == 9
    assert report["ungraded"] == status.count("ungraded") == 1
    assert report["missing"] == status.count("missing") == 1
    scores = [float(row["score"]) for row in totals if row["status"] == "graded"]
    assert report["mean"] == pytest.approx(statistics.fmean(scores))
    assert report["median"] == pytest.approx(statistics.median(scores))
    assert report["max_score"] == pytest.approx(float(totals[0]["max_score"]))
    by_student = {r["student_id"]: float(r["score"]) for r in totals if r["status"] == "graded"}
    assert report["scores"] == pytest.approx(by_student)


def test_question_figures_agree_with_grades_by_question_csv(course) -> None:
    rows = graded_rows(course)
    ids = sorted({r["grade_id"] for r in rows if float(r["max_score"]) > 0})
    assert sorted(q["grade_id"] for q in course["report"]["questions"]) == ids
    totals: dict[str, float] = {}
    for r in rows:
        totals[r["student"]] = totals.get(r["student"], 0.0) + float(r["score"])
    for grade_id in ids:
        mine = [r for r in rows if r["grade_id"] == grade_id]
        top = float(mine[0]["max_score"])
        scores = np.array([float(r["score"]) for r in mine])
        q = question(course, grade_id)
        assert q["max_score"] == top
        assert q["mean"] == pytest.approx(scores.mean())
        assert q["full"] == int(np.sum(scores == top))
        assert q["zero"] == int(np.sum(scores == 0))
        rest = np.array([totals[r["student"]] - float(r["score"]) for r in mine])
        if scores.std() == 0 or rest.std() == 0:
            assert q["discrimination"] is None
        else:
            assert q["discrimination"] == pytest.approx(np.corrcoef(scores, rest)[0, 1])


def test_a_question_everybody_fails_but_one_discriminates(course) -> None:
    # exp_so3_tiny: the three NaN students and the blank-like ones lose it; values exist
    assert question(course, "exp_so3_tiny")["discrimination"] is not None


# -- failures grouped by kind ---------------------------------------------------------------


def group(course: dict, grade_id: str, kind: str) -> dict:
    found = [g for g in question(course, grade_id)["failures"] if g["kind"] == kind]
    assert len(found) == 1, question(course, grade_id)["failures"]
    return found[0]


def test_the_same_mistake_is_one_group_with_its_count(course) -> None:
    nan = group(course, "exp_so3_tiny", "NaN or infinity")
    assert nan["students"] == 3
    assert nan["student_ids"] == ["exp_nan_1", "exp_nan_2", "exp_nan_3"]
    assert "exp_so3" in nan["message"] and "NaN" in nan["message"]
    swapped = group(course, "hat_generic", "error above tolerance")
    assert swapped["student_ids"] == ["hat_swapped_1", "hat_swapped_2"]
    raised = group(course, "vee_generic", "raised KeyError")
    assert raised["students"] == 1 and raised["student_ids"] == ["vee_raises"]
    assert "no vee yet" not in raised["message"]  # the public message only


def test_every_lost_point_is_in_a_group(course) -> None:
    rows = graded_rows(course)
    for q in course["report"]["questions"]:
        lost = sorted(
            r["student"]
            for r in rows
            if r["grade_id"] == q["grade_id"] and float(r["score"]) < float(r["max_score"])
        )
        grouped = sorted(s for g in q["failures"] for s in g["student_ids"])
        assert grouped == lost, q["grade_id"]
        assert all(g["students"] == len(g["student_ids"]) for g in q["failures"])


def test_review_lists_tampering_and_the_ungraded_submission(course) -> None:
    review = {item["student"]: item for item in course["report"]["review"]}
    reasons = review["tampered"]["reasons"]
    assert any(r.startswith("tampering: test cell hat_generic") for r in reasons)
    assert review["broken_json"]["status"] == "ungraded"
    assert "full" not in review and "absent" not in review


# -- the pages in headless Chromium -----------------------------------------------------------


def open_offline(path: Path, check_js: str, ready_js: str = "") -> tuple[dict, list[str], str]:
    """Open a file in headless Chromium; every request other than file: and data: is recorded
    and aborted. Once ready_js is true, returns what check_js evaluates to, the requests and
    the visible text."""
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    requests: list[str] = []
    profile = tempfile.mkdtemp(prefix="report-chromium-")
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
            )
            context.on("request", lambda r: requests.append(r.url))
            context.route(
                "**/*",
                lambda route: (
                    route.continue_()
                    if urlsplit(route.request.url).scheme in ("file", "data")
                    else route.abort()
                ),
            )
            page = context.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(path.as_uri(), wait_until="load")
            if ready_js:
                page.wait_for_function(ready_js, timeout=30_000)
            found = page.evaluate(check_js)
            text = page.inner_text("body")
            context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    assert not errors, errors
    return found, requests, text


IMAGES_JS = """() => Array.from(document.images).map(i => ({
    ok: i.complete && i.naturalWidth > 0, src: i.src.slice(0, 30)}))"""


def outside(requests: list[str]) -> list[str]:
    return [u for u in requests if urlsplit(u).scheme not in ("file", "data")]


def test_report_renders_offline_with_its_plots(course) -> None:
    images, requests, text = open_offline(course["html"], IMAGES_JS)
    functions = {q["function"] for q in course["report"]["questions"]}
    assert len(images) == 1 + len(functions)  # the histogram and one plot per function
    assert all(i["ok"] and i["src"].startswith("data:image/svg+xml") for i in images)
    assert not outside(requests)
    regime = question(course, "exp_so3_tiny")["regime"]
    assert f"{regime}: NaN or infinity\t3\t" in text  # the group's row: kind, students, message
    assert "item-rest point-biserial" in text


# -- the feedback -----------------------------------------------------------------------------


def feedback_page(course: dict, student: str) -> Path:
    return course["feedback"] / student / ASSIGNMENT / f"{NOTEBOOK}.html"


MATH_JS = """() => ({
    typeset: document.querySelectorAll('mjx-container').length,
    version: window.MathJax && window.MathJax.version,
    summary: document.querySelector('#summary') !== null})"""
MATH_READY_JS = "() => document.querySelectorAll('mjx-container').length > 0"


def test_feedback_renders_offline_with_math_typeset(course) -> None:
    found, requests, text = open_offline(
        feedback_page(course, "textbook_log"), MATH_JS, MATH_READY_JS
    )
    assert found["summary"]
    assert str(found["version"]).startswith("3.")
    assert found["typeset"] > 0
    assert not outside(requests)
    assert any(u.endswith("/mathjax/tex-svg.js") for u in requests)
    assert "Test cell (Score" not in text
    assert "$" not in text.split("Before you submit")[0].split("points")[0]


def summary_points(page: str) -> dict[str, str]:
    """function -> 'score / max' as the summary shows it (the cells with class points)."""
    table = page.split('id="summary"', 1)[1].split("</table>", 1)[0]
    found = re.findall(
        r"<code>(\w+)</code></td>\s*<td[^>]*class=\"points\"[^>]*>([^<]+)</td>", table
    )
    return {name: points.strip() for name, points in found}


def test_feedback_summary_agrees_with_the_gradebook(course) -> None:
    rows = graded_rows(course)
    records = course["records"]["students"]
    for student in ["full", *MISTAKES]:
        page = feedback_page(course, student).read_text()
        shown = summary_points(page)
        expected: dict[str, list[float]] = {}
        for r in rows:
            if r["student"] != student or float(r["max_score"]) == 0:
                continue
            function = records[student]["cells"][r["grade_id"]]["function"]
            got = expected.setdefault(function, [0.0, 0.0])
            got[0] += float(r["score"])
            got[1] += float(r["max_score"])
        assert shown.keys() == expected.keys(), student
        for function, (score, top) in expected.items():
            assert shown[function] == f"{round(score, 2):.1f} / {round(top, 2):.1f}", student


def test_feedback_says_what_to_fix_and_where_to_read(course) -> None:
    page = feedback_page(course, "exp_nan_1").read_text()
    head = page.split('id="summary"', 1)[1].split("</table>", 1)[0]
    assert "<b>To fix:</b> exp_so3." in head
    assert "NaN or infinity on" in head
    assert "_build/html/book/rodrigues.html" in head
    full = feedback_page(course, "full").read_text()
    assert "Every graded test passes." in full


def test_feedback_has_no_hidden_test_helpers_or_expected_value(course) -> None:
    source = nbformat.read(
        course["tmp"] / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4
    )
    cells = source.cells
    helpers = next(c for c in cells if c.metadata.nbgrader.get("grade_id") == "grading_helpers")
    for student in ["textbook_log", "exp_nan_1"]:
        page = feedback_page(course, student).read_text()
        assert "BEGIN HIDDEN TESTS" not in page and "grading.report(" not in page
        assert helpers.source.splitlines()[0] not in page
        for cell in course["records"]["students"][student]["cells"].values():
            if cell["status"] != "failed" or cell["worst_input"] is None:
                continue
            reference = getattr(solutions, cell["function"])
            value = np.ravel(reference(np.array(cell["worst_input"])))
            for x in value:
                # as the grader prints numbers (shortest round trip) and rounded; only numbers
                # with enough digits to be told apart from anything else on the page
                for text in {repr(float(x)), f"{x:.6g}"}:
                    if sum(c.isdigit() for c in text) >= 6:
                        assert text not in page, (student, cell["grade_id"], x)
