"""End to end, the assignment se3-exp-log: released with so3-exp-log by one release, then
graded with the real nbgrader in the sandbox, fed back and exported, in a copy of the course.
One autograde batch grades the notebook's own solution, a blank notebook and one submission per
realistic mistake (``tests/se3_submissions.py``): each loses exactly the cells its mistake
touches and keeps every other point."""

from __future__ import annotations

import csv
import html
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import nbformat
import pytest

from tests.course_copy import copy_course, solution_code
from tests.course_copy import submit as submit_to
from tests.se3_submissions import MISTAKES

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
ASSIGNMENT = "se3-exp-log"
NOTEBOOK = "se3_exp_log"
# the points of each graded cell, as the catalogue declares them (data, not the grader's output)
POINTS = {
    t["grade_id"]: float(t["points"])
    for t in tomllib.loads((ROOT / "notebooks" / ASSIGNMENT / "catalogue.toml").read_text())["test"]
}

pytestmark = pytest.mark.slow


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("SO3_GRADEBOOK_URL", None)
    env.pop("SO3_SANDBOX", None)  # the default: every submission runs in the sandbox
    result = subprocess.run(
        [PY, *args], cwd=cwd, capture_output=True, text=True, timeout=900, env=env
    )
    if result.returncode != 0:
        raise AssertionError(f"{args} failed:\n{result.stdout}\n{result.stderr}")
    return result


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> dict:
    """A copy of the course with both assignments released, every se3-exp-log submission
    graded, fed back and exported."""
    tmp = tmp_path_factory.mktemp("course")
    copy_course(tmp, assignments=("so3-exp-log", ASSIGNMENT))
    release = run("-m", "grader.course", "release", cwd=tmp)
    source = nbformat.read(tmp / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)

    def submit(student: str, overrides: dict[str, str] | None = None, blank: bool = False):
        submit_to(tmp, ASSIGNMENT, NOTEBOOK, student, answers, overrides, blank=blank)

    submit("full")
    submit("blank", blank=True)
    for student, (overrides, _lose) in MISTAKES.items():
        submit(student, overrides)
    autograde = run("-m", "grader.course", "autograde", ASSIGNMENT, cwd=tmp)
    run("-m", "grader.course", "feedback", ASSIGNMENT, cwd=tmp)
    run("-m", "grader.course", "grades", ASSIGNMENT, cwd=tmp)
    with (tmp / "grader" / "grades-by-question.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    with (tmp / "grader" / "grades.csv").open() as handle:
        totals = {row["student_id"]: row for row in csv.DictReader(handle)}
    return {
        "tmp": tmp,
        "release": release,
        "autograde": autograde,
        "scores": {(r["student"], r["grade_id"]): float(r["score"]) for r in rows},
        "max_scores": {r["grade_id"]: float(r["max_score"]) for r in rows},
        "totals": totals,
    }


def feedback_of(course: dict, student: str) -> str:
    page = course["tmp"] / "grader" / "feedback" / student / ASSIGNMENT / f"{NOTEBOOK}.html"
    return " ".join(html.unescape(page.read_text()).split())


def test_one_release_releases_both_assignments_with_their_points(course) -> None:
    out = course["release"].stdout
    assert "released so3-exp-log" in out and "released se3-exp-log" in out
    assert f"({sum(POINTS.values()):g} points)" in out
    graded = {g: m for g, m in course["max_scores"].items() if not g.endswith("_visible")}
    assert graded == POINTS  # every graded cell is in the gradebook, with its points
    visible = [g for g in course["max_scores"] if g.endswith("_visible")]
    assert len(visible) == 8 and all(course["max_scores"][g] == 0 for g in visible)


def test_the_solution_scores_full_marks_and_a_blank_notebook_zero(course) -> None:
    assert "sandbox: on" in course["autograde"].stdout
    for grade_id, points in POINTS.items():
        assert course["scores"][("full", grade_id)] == points, grade_id
        assert course["scores"][("blank", grade_id)] == 0, grade_id
    assert float(course["totals"]["full"]["score"]) == sum(POINTS.values()) == 48


@pytest.mark.parametrize("student", sorted(MISTAKES))
def test_each_mistake_loses_exactly_its_cells(course, student) -> None:
    _overrides, lose = MISTAKES[student]
    assert lose <= set(POINTS)
    scores = {g: course["scores"][(student, g)] for g in POINTS}
    expected = {g: 0.0 if g in lose else points for g, points in POINTS.items()}
    assert scores == expected


def test_round_trip_mistakes_keep_their_rotation_points(course) -> None:
    # V left out in both directions: the rotation cells and the pure screw keep their points
    kept = ["exp_se3_generic_rotation", "exp_se3_screw_translation", "log_se3_tiny_rotation"]
    assert [course["scores"][("without_v", g)] for g in kept] == [2.0, 1.0, 1.0]
    # a swapped twist costs every SE(3) point (34, in 22 cells) and no SE(2) point
    assert float(course["totals"]["twist_swapped"]["score"]) == 48 - 3 - 3 - 13 - 15


def test_feedback_names_the_function_regime_and_chapter_of_a_failure(course) -> None:
    text = feedback_of(course, "v_without_series")
    assert (
        "exp_se3: translation, for tiny angles (|w| = 0, 1e-300 ... 1e-5) with translations "
        "the function returned NaN or infinity" in text
    )
    assert 'chapter "The exponential of a twist" (`book/se3-exponential.md`)' in text
    text = feedback_of(course, "up_to_sign_at_pi")
    assert "log_se3: for transforms rotating by exactly pi (either of the two twists accepted)" in (
        text
    )
    assert "the result is off by" in text
    assert "(-v, -w) is one of them only when v is perpendicular to w" in text
    text = feedback_of(course, "arctan_log_se2")
    assert "log_se2: for transforms rotating by both signs of |theta| pi/2 + 0.05" in text
    assert "use arctan2(sin, cos)" in text
