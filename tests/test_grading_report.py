"""The class report and the feedback summary of every assignment, on the shared batch
(tests/batch.py), whose mistakes are known: the solution, the batch mistake, a hostile
submission, a broken one and a student who submitted nothing; on one assignment (ONE) also a
blank notebook and the batch mistake a second time.

The report's figures are recomputed here from the CSV files nbgrader's gradebook was exported
to, the grouping of failures is checked against the mistakes put in, and the reports and
feedback pages are opened in headless Chromium with every request recorded.
"""

from __future__ import annotations

import html
import re
import shutil
import statistics
import tempfile
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

import solutions
from grader.catalogue import Assignment as Catalogue
from tests.assignments import ASSIGNMENTS, NOTEBOOKS
from tests.batch import (
    ABSENT,
    BLANK,
    BROKEN,
    BUGGY,
    FULL,
    HOSTILE,
    ONE,
    SECRET,
    TWIN,
    Assignment,
    Batch,
)

# the shared batch: graded once, by the one worker of the group "batch" (conftest.py)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("batch")]

NAMES = [folder.name for folder in ASSIGNMENTS]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update"]  # fmt: skip


@pytest.fixture(params=NAMES)
def assignment(request, batch: Batch) -> Assignment:
    return batch.assignments[request.param]


def class_report(batch: Batch, a: Assignment) -> dict:
    import json

    return json.loads((batch.root / "grader" / "reports" / f"class-{a.name}.json").read_text())


def rows_of(batch: Batch, a: Assignment) -> list[dict]:
    """The graded rows of grades-by-question.csv of the assignment."""
    return [r for r in batch.by_question if r["assignment"] == a.name and r["status"] == "graded"]


def question(report: dict, grade_id: str) -> dict:
    return next(q for q in report["questions"] if q["grade_id"] == grade_id)


# -- the report's figures, recomputed from the CSV files ------------------------------------


def test_make_grades_writes_the_report(batch) -> None:
    for name in NAMES:
        assert f"class report: grader/reports/class-{name}.html" in batch.grades.stdout
        assert (batch.root / "grader" / "reports" / f"class-{name}.html").is_file()


def test_counts_mean_and_median_agree_with_grades_csv(batch, assignment) -> None:
    report = class_report(batch, assignment)["totals"]
    totals = [r for r in batch.totals if r["assignment"] == assignment.name]
    status = [row["status"] for row in totals]
    assert report["graded"] == status.count("graded") == len(assignment.graded)
    assert report["ungraded"] == status.count("ungraded") == 1
    # the absent student, and on the other assignments those who submitted only to ONE
    absent = {r["student_id"] for r in batch.totals} - set(assignment.submitted)
    assert ABSENT in absent and len(absent) == (1 if assignment.name == ONE else 3)
    assert report["missing"] == status.count("missing") == len(absent)
    scores = [float(row["score"]) for row in totals if row["status"] == "graded"]
    assert report["mean"] == pytest.approx(statistics.fmean(scores))
    assert report["median"] == pytest.approx(statistics.median(scores))
    assert report["max_score"] == pytest.approx(float(totals[0]["max_score"]))
    by_student = {r["student_id"]: float(r["score"]) for r in totals if r["status"] == "graded"}
    assert report["scores"] == pytest.approx(by_student)
    expected = {s: sum(assignment.expected[s].values()) for s in assignment.graded}
    assert by_student == expected


def test_question_figures_agree_with_grades_by_question_csv(batch, assignment) -> None:
    report = class_report(batch, assignment)
    rows = rows_of(batch, assignment)
    ids = sorted({r["grade_id"] for r in rows if float(r["max_score"]) > 0})
    assert sorted(q["grade_id"] for q in report["questions"]) == ids == sorted(assignment.points)
    totals: dict[str, float] = {}
    for r in rows:
        totals[r["student"]] = totals.get(r["student"], 0.0) + float(r["score"])
    discriminating = 0
    for grade_id in ids:
        mine = [r for r in rows if r["grade_id"] == grade_id]
        top = float(mine[0]["max_score"])
        scores = np.array([float(r["score"]) for r in mine])
        q = question(report, grade_id)
        assert q["max_score"] == top
        assert q["mean"] == pytest.approx(scores.mean())
        assert q["full"] == int(np.sum(scores == top))
        assert q["zero"] == int(np.sum(scores == 0))
        rest = np.array([totals[r["student"]] - float(r["score"]) for r in mine])
        if scores.std() == 0 or rest.std() == 0:
            assert q["discrimination"] is None
        else:
            assert q["discrimination"] == pytest.approx(np.corrcoef(scores, rest)[0, 1])
            discriminating += 1
    if BLANK in assignment.graded:  # ONE: every question has a blank and a full score
        assert discriminating == len(ids)
    else:  # the questions the mistake or the hostile submission lost
        assert discriminating > 0


# -- failures grouped by kind ---------------------------------------------------------------


def test_the_same_mistake_is_one_group_with_its_count(batch, assignment) -> None:
    """The students with the batch mistake (two on ONE) are one group on each cell it loses;
    the hostile functions that raise are one group of their own, with the public message only."""
    report = class_report(batch, assignment)
    buggy = assignment.buggy
    assert len(buggy) == (2 if assignment.name == ONE else 1)
    for grade_id in assignment.mistake.loses:
        groups = [g for g in question(report, grade_id)["failures"] if BUGGY in g["student_ids"]]
        assert len(groups) == 1, question(report, grade_id)["failures"]
        assert groups[0]["student_ids"] == buggy and groups[0]["students"] == len(buggy)
        assert assignment.function[grade_id] in groups[0]["message"]
    raising = [g for g, f in assignment.function.items() if f in assignment.raising]
    assert raising
    for grade_id in raising:
        groups = [
            g for g in question(report, grade_id)["failures"] if g["kind"] == "raised KeyError"
        ]
        assert len(groups) == 1 and groups[0]["student_ids"] == [HOSTILE], grade_id
        assert SECRET not in groups[0]["message"]  # the public message only
        assert assignment.function[grade_id] in groups[0]["message"]


def test_a_known_wrong_answer_is_named_in_the_feedback_and_the_report(batch) -> None:
    """Where the catalogue recognised the batch mistake as a known wrong answer, the feedback
    summary shows its message beside the regime and the class report groups its students
    under its name; ONE's batch mistake is one, so two students are grouped under it."""
    named = set()
    for name, a in batch.assignments.items():
        cells = batch.record(name)[BUGGY]["cells"]
        head = html.unescape(
            batch.feedback_page(name, BUGGY).read_text().split('id="summary"', 1)[1]
        ).split("</table>", 1)[0]
        report = class_report(batch, a)
        for grade_id, cell in cells.items():
            if not cell.get("diagnosis"):
                continue
            named.add(name)
            assert " ".join(cell["diagnosis_message"].split()) in " ".join(head.split())
            group = next(
                g for g in question(report, grade_id)["failures"] if BUGGY in g["student_ids"]
            )
            assert group["kind"] == f"known mistake: {cell['diagnosis']}", grade_id
            assert group["diagnosis"] == cell["diagnosis"]
            assert group["student_ids"] == a.buggy
    assert ONE in named and batch.assignments[ONE].buggy == [BUGGY, TWIN]


def test_every_lost_point_is_in_a_group(batch, assignment) -> None:
    rows = rows_of(batch, assignment)
    for q in class_report(batch, assignment)["questions"]:
        lost = sorted(
            r["student"]
            for r in rows
            if r["grade_id"] == q["grade_id"] and float(r["score"]) < float(r["max_score"])
        )
        grouped = sorted(s for g in q["failures"] for s in g["student_ids"])
        assert grouped == lost, q["grade_id"]
        assert all(g["students"] == len(g["student_ids"]) for g in q["failures"])


def test_review_lists_tampering_and_the_ungraded_submission(batch, assignment) -> None:
    review = {item["student"]: item for item in class_report(batch, assignment)["review"]}
    reasons = review[HOSTILE]["reasons"]
    assert any(r.startswith(f"tampering: test cell {assignment.tampered}") for r in reasons)
    assert review[BROKEN]["status"] == "ungraded"
    assert FULL not in review and ABSENT not in review and BUGGY not in review
    assert TWIN not in review and BLANK not in review


# -- the pages in headless Chromium -----------------------------------------------------------


def open_offline(path: Path, check_js: str, ready_js: str = "") -> tuple[object, list[str], str]:
    """Open a file in headless Chromium; every request other than file: and data: is recorded
    and aborted. Once ready_js is true, returns what check_js evaluates to, the requests and
    the visible text."""
    return open_pages([(path, check_js, ready_js)])[0]


def open_pages(pages: list[tuple[Path, str, str]]) -> list[tuple[object, list[str], str]]:
    """Open files (path, check_js, ready_js) one after the other in one headless Chromium;
    every request other than file: and data: is recorded and aborted. Per file, once its
    ready_js is true (if not empty): what its check_js evaluates to, the requests and the
    visible text."""
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    found = []
    profile = tempfile.mkdtemp(prefix="report-chromium-")
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
            )
            requests: list[str] = []
            context.on("request", lambda r: requests.append(r.url))
            context.route(
                "**/*",
                lambda route: (
                    route.continue_()
                    if urlsplit(route.request.url).scheme in ("file", "data")
                    else route.abort()
                ),
            )
            for path, check_js, ready_js in pages:
                requests.clear()
                page = context.new_page()
                errors: list[str] = []
                page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
                page.goto(path.as_uri(), wait_until="load")
                if ready_js:
                    page.wait_for_function(ready_js, timeout=30_000)
                value = page.evaluate(check_js)
                text = page.inner_text("body")
                page.close()
                assert not errors, (path, errors)
                found.append((value, list(requests), text))
            context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return found


IMAGES_JS = """() => Array.from(document.images).map(i => ({
    ok: i.complete && i.naturalWidth > 0, src: i.src.slice(0, 30)}))"""


def outside(requests: list[str]) -> list[str]:
    return [u for u in requests if urlsplit(u).scheme not in ("file", "data")]


MATH_JS = """() => ({
    typeset: document.querySelectorAll('mjx-container').length,
    version: window.MathJax && window.MathJax.version,
    summary: document.querySelector('#summary') !== null})"""
MATH_READY_JS = "() => document.querySelectorAll('mjx-container').length > 0"


@pytest.fixture(scope="module")
def rendered(batch) -> dict[str, list[tuple[object, list[str], str]]]:
    """The class reports (their images) and the buggy student's feedback pages (their math)
    of every assignment, in one headless Chromium: "report" and "feedback", per assignment."""
    reports = [
        (batch.root / "grader" / "reports" / f"class-{name}.html", IMAGES_JS, "") for name in NAMES
    ]
    feedback = [(batch.feedback_page(name, BUGGY), MATH_JS, MATH_READY_JS) for name in NAMES]
    found = open_pages(reports + feedback)
    return {"report": found[: len(NAMES)], "feedback": found[len(NAMES) :]}


def test_report_renders_offline_with_its_plots(batch, rendered) -> None:
    for name, (images, requests, text) in zip(NAMES, rendered["report"], strict=True):
        a = batch.assignments[name]
        report = class_report(batch, a)
        functions = {q["function"] for q in report["questions"]}
        assert len(images) == 1 + len(functions)  # the histogram and one plot per function
        assert all(i["ok"] and i["src"].startswith("data:image/svg+xml") for i in images)
        assert not outside(requests)
        grade_id = sorted(a.mistake.loses)[0]
        group = next(g for g in question(report, grade_id)["failures"] if BUGGY in g["student_ids"])
        # the group's row: regime and kind, students, message
        assert f"{a.regime(grade_id)}: {group['kind']}\t{len(a.buggy)}\t" in text, name
        assert "item-rest point-biserial" in text


# -- the feedback -----------------------------------------------------------------------------


def test_feedback_renders_offline_with_math_typeset(rendered) -> None:
    for found, requests, text in rendered["feedback"]:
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


def test_feedback_summary_agrees_with_the_gradebook(batch, assignment) -> None:
    rows = rows_of(batch, assignment)
    for student in assignment.graded:
        page = batch.feedback_page(assignment.name, student).read_text()
        shown = summary_points(page)
        expected: dict[str, list[float]] = {}
        for r in rows:
            if r["student"] != student or float(r["max_score"]) == 0:
                continue
            got = expected.setdefault(assignment.function[r["grade_id"]], [0.0, 0.0])
            got[0] += float(r["score"])
            got[1] += float(r["max_score"])
        assert shown.keys() == expected.keys(), student
        for function, (score, top) in expected.items():
            assert shown[function] == f"{round(score, 2):.1f} / {round(top, 2):.1f}", student


def test_feedback_says_what_to_fix_and_where_to_read(batch, assignment) -> None:
    page = batch.feedback_page(assignment.name, BUGGY).read_text()
    head = html.unescape(page.split('id="summary"', 1)[1].split("</table>", 1)[0])
    lost = assignment.mistake.loses
    to_fix = list(dict.fromkeys(assignment.function[g] for g in assignment.points if g in lost))
    assert f"<b>To fix:</b> {', '.join(to_fix)}." in head
    record = batch.record(assignment.name)[BUGGY]["cells"]
    for grade_id in lost:
        assert f"{record[grade_id]['failure']} on" in head, grade_id
        page_md = assignment.book_page(grade_id)
        if page_md:
            assert f"_build/html/{page_md.removesuffix('.md')}.html" in head, grade_id
    full = batch.feedback_page(assignment.name, FULL).read_text()
    assert "Every graded test passes." in full


def test_feedback_has_no_hidden_test_helpers_or_expected_value(batch, assignment) -> None:
    cells = assignment.source.cells
    helpers = next(c for c in cells if c.metadata.nbgrader.get("grade_id") == "grading_helpers")
    reference = __import__(assignment.catalogue["reference"])
    assert reference is solutions
    records = batch.record(assignment.name)
    checked = 0
    for student in (BUGGY, HOSTILE):
        page = batch.feedback_page(assignment.name, student).read_text()
        assert "BEGIN HIDDEN TESTS" not in page and "grading.report(" not in page
        assert helpers.source.splitlines()[0] not in page
        failed = [
            cell
            for cell in records[student]["cells"].values()
            if cell["status"] == "failed" and cell["worst_input"] is not None
            if cell["kind"] == "values"
        ]
        # the worst inputs are shown, by design (hat(w) holds the entries of w)
        inputs = np.abs(np.concatenate([np.ravel(c["worst_input"]) for c in failed]))
        shown = {t for v in inputs for t in (repr(float(v)), f"{v:.6g}")}
        catalogue = Catalogue.load(NOTEBOOKS / assignment.name)
        for cell in failed:
            test = catalogue.test(cell["grade_id"])
            function = getattr(reference, cell["function"])
            expected = catalogue.values_of(function, test, np.array([cell["worst_input"]]))[0]
            for x in np.abs(np.ravel(expected)):
                # as the grader prints numbers (shortest round trip) and rounded; only numbers
                # with enough digits to be told apart from anything else on the page
                for text in {repr(float(x)), f"{x:.6g}"} - shown:
                    if sum(c.isdigit() for c in text) >= 6:
                        checked += 1
                        assert text not in page, (student, cell["grade_id"], x)
    assert checked > 0
