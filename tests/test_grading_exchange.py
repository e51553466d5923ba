"""The JupyterHub flow through nbgrader's exchange, end to end, with real Unix accounts: the
instructor releases and publishes, two students created for the test fetch, work and submit
as themselves with nbgrader's own commands, the instructor collects (beside a submission copied
into grader/submitted/ by hand), autogrades in the sandbox, writes and returns the feedback,
and each student fetches its own. The accounts are removed at the end, also on failure."""

from __future__ import annotations

import csv
import html
import json
import os
import pwd
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import nbformat
import pytest

from grader.course import load_config
from tests.assignments import NOTEBOOKS, mistakes
from tests.course_copy import copy_course, solution_code
from tests.course_copy import submit as submit_by_hand
from tests.so3_submissions import HAT_TRANSPOSED
from tests.test_grading_report import MATH_JS, MATH_READY_JS, open_offline
from tests.unprivileged import PYTHON, as_user

pytestmark = pytest.mark.slow

ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
COURSE_ID = load_config().CourseDirectory.course_id  # the course's name in the exchange
# Unique on a machine where several test runs may go on at once.
TAG = f"{os.getpid() % 100_000}"
ADA, BO = f"so3ada{TAG}", f"so3bo{TAG}"  # ada: the solution; bo: hat with its signs swapped
BY_HAND = "byhand"  # copied into grader/submitted/ by the instructor, as without JupyterHub
BUG = "hat_transposed"  # bo's mistake (notebooks/so3-exp-log/mistakes.toml)
# the graded cells the mistake must lose (mistakes.toml: worked out from the bug)
EXPECTED_LOSSES = {m.name: sorted(m.loses) for m in mistakes(NOTEBOOKS / ASSIGNMENT)}

# Run as a student: fill the answer cells of the fetched notebook with the answers on stdin.
EDIT = """import json, sys
import nbformat
answers = json.load(sys.stdin)
nb = nbformat.read(sys.argv[1], as_version=4)
for cell in nb.cells:
    if cell.get("id") in answers:
        cell.source = answers[cell.id]
nbformat.write(nb, sys.argv[1])
"""
# Run as a student: what it can do with each (kind, path) on stdin: 'ok' or the error's name.
PROBE = """import json, os, sys
found = {}
for kind, path in json.load(sys.stdin):
    try:
        if kind == "list":
            os.listdir(path)
        else:
            with open(path, "rb") as handle:
                handle.read(1)
        found[path] = "ok"
    except OSError as error:
        found[path] = type(error).__name__
print(json.dumps(found))
"""


class Student:
    """A Unix account made for the test, and its commands run as itself."""

    def __init__(self, name: str, homes: Path) -> None:
        self.name = name
        self.home = homes / name
        subprocess.run(
            ["useradd", "--create-home", "--home-dir", str(self.home), "--shell", "/bin/sh",
             "--user-group", name],
            check=True, capture_output=True, timeout=60,
        )  # fmt: skip
        entry = pwd.getpwnam(name)
        self.uid, self.gid = entry.pw_uid, entry.pw_gid
        self.home.chmod(0o700)

    def run(self, *args: str, stdin: str = "") -> subprocess.CompletedProcess:
        """This Python with ``args``, as the student, in its home, with its own environment."""
        env = {
            "HOME": str(self.home),
            "USER": self.name,
            "LOGNAME": self.name,
            "PATH": "/usr/bin:/bin",
            "LANG": "C.UTF-8",
            "PYTHONWARNINGS": "ignore",
        }
        stage = self.home.parent.parent / "stage" / self.name
        command = as_user([str(PYTHON), *args], uid=self.uid, gid=self.gid, env=env, stage=stage)
        result = subprocess.run(
            command, cwd=self.home, input=stdin, capture_output=True, text=True, timeout=300
        )
        assert result.returncode == 0, f"{self.name}: {args}\n{result.stdout}\n{result.stderr}"
        return result

    def nbgrader(self, *args: str) -> subprocess.CompletedProcess:
        return self.run("-m", "nbgrader", *args)

    def probe(self, checks: list[tuple[str, Path]]) -> dict[str, str]:
        found = self.run("-c", PROBE, stdin=json.dumps([(k, str(p)) for k, p in checks]))
        return json.loads(found.stdout)

    def remove(self) -> None:
        subprocess.run(["userdel", self.name], capture_output=True, timeout=60)


def instructor(*args: str, cwd: Path, exchange: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "SO3_EXCHANGE": str(exchange)}
    env.pop("SO3_GRADEBOOK_URL", None)
    env.pop("SO3_SANDBOX", None)  # the default: every submission runs in the sandbox
    result = subprocess.run(
        [sys.executable, "-m", "grader.course", *args],
        cwd=cwd, capture_output=True, text=True, timeout=600, env=env,
    )  # fmt: skip
    assert result.returncode == 0, f"{args} failed:\n{result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="module")
def flow() -> Iterator[dict]:
    assert os.geteuid() == 0, "this test makes Unix accounts: run it as root (as CI does)"
    base = Path(tempfile.mkdtemp(prefix="grading-exchange-"))
    base.chmod(0o755)  # students reach their homes and the exchange through it
    students: list[Student] = []
    try:
        exchange = base / "exchange"
        exchange.mkdir()
        exchange.chmod(0o1777)  # what nbgrader's docs ask of the exchange root
        course = copy_course(base / "course")
        (base / "homes").mkdir()
        ada, bo = Student(ADA, base / "homes"), None
        students.append(ada)
        bo = Student(BO, base / "homes")
        students.append(bo)
        for student in students:  # the student's nbgrader configuration, as a hub sets it
            config = student.home / ".jupyter" / "nbgrader_config.py"
            config.parent.mkdir()
            config.write_text(
                f"c = get_config()\nc.Exchange.root = {str(exchange)!r}\n"
                f"c.CourseDirectory.course_id = {COURSE_ID!r}\n"
            )
            for path in (config.parent, config):
                os.chown(path, student.uid, student.gid)

        def run(*args: str) -> subprocess.CompletedProcess:
            return instructor(*args, cwd=course, exchange=exchange)

        out = {"release": run("release", ASSIGNMENT), "publish": run("publish", ASSIGNMENT)}
        source = nbformat.read(course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", 4)
        answers = solution_code(source)
        for student in students:
            student.nbgrader("fetch_assignment", ASSIGNMENT)
        fetched = {s.name: s.home / ASSIGNMENT / f"{NOTEBOOK}.ipynb" for s in students}
        student_answers = {ADA: answers, BO: {**answers, "hat_answer": HAT_TRANSPOSED}}
        ada.run("-c", EDIT, str(fetched[ADA]), stdin=json.dumps(student_answers[ADA]))
        ada.nbgrader("submit", ASSIGNMENT)
        bo.nbgrader("submit", ASSIGNMENT)  # first the notebook as fetched, blank
        out["collect_first"] = run("collect", ASSIGNMENT)
        bo.run("-c", EDIT, str(fetched[BO]), stdin=json.dumps(student_answers[BO]))
        bo.nbgrader("submit", ASSIGNMENT)  # then its work: collect takes the newer one
        out["collect"] = run("collect", ASSIGNMENT)
        submit_by_hand(course, ASSIGNMENT, NOTEBOOK, BY_HAND, answers)
        out["autograde"] = run("autograde", ASSIGNMENT, "--jobs", "1")
        out["feedback"] = run("feedback", ASSIGNMENT)
        out["return"] = run("return-feedback", ASSIGNMENT)
        out["grades"] = run("grades", ASSIGNMENT)
        for student in students:
            student.nbgrader("fetch_feedback", ASSIGNMENT)
        with (course / "grader" / "grades-by-question.csv").open() as handle:
            rows = list(csv.DictReader(handle))
        yield {
            "base": base,
            "exchange": exchange,
            "course": course,
            "students": {s.name: s for s in students},
            "fetched": fetched,
            "out": out,
            "scores": {(r["student"], r["grade_id"]): r["score"] for r in rows},
            "max_scores": {r["grade_id"]: float(r["max_score"]) for r in rows},
        }
    finally:
        for student in students:
            student.remove()
        shutil.rmtree(base, ignore_errors=True)


def inbound(flow: dict) -> Path:
    return flow["exchange"] / COURSE_ID / "inbound"


def submissions_of(flow: dict, student: str) -> list[Path]:
    """The student's submissions in the exchange, as the instructor (root) sees them."""
    return sorted(inbound(flow).glob(f"{student}+{ASSIGNMENT}+*"))


def fetched_feedback(flow: dict, student: str) -> list[Path]:
    home = flow["students"][student].home
    return sorted((home / ASSIGNMENT / "feedback").glob(f"*/{NOTEBOOK}.html"))


def expected_scores(flow: dict, lost: list[str]) -> dict[str, float]:
    return {g: 0.0 if g in lost else m for g, m in flow["max_scores"].items()}


def test_students_submit_as_themselves_into_the_exchange(flow) -> None:
    assert "published so3-exp-log into" in flow["out"]["publish"].stdout
    for name, student in flow["students"].items():
        assert flow["fetched"][name].stat().st_uid == student.uid
        found = submissions_of(flow, name)
        assert len(found) == (2 if name == BO else 1)
        assert all(path.stat().st_uid == student.uid for path in found)


def test_collect_puts_the_newest_submissions_where_autograde_reads_them(flow) -> None:
    first, second = flow["out"]["collect_first"].stdout, flow["out"]["collect"].stdout
    assert f"{ADA}: collected" in first and f"{BO}: collected" in first
    assert f"{BO}: updated" in second and ADA not in second  # ada's was already collected
    submitted = flow["course"] / "grader" / "submitted"
    for name in (ADA, BO):
        assert (submitted / name / ASSIGNMENT / f"{NOTEBOOK}.ipynb").is_file()
    newest = (submissions_of(flow, BO)[-1] / "timestamp.txt").read_text()
    assert (submitted / BO / ASSIGNMENT / "timestamp.txt").read_text() == newest


def test_grades_are_those_the_mistake_costs_with_the_sandbox_on(flow) -> None:
    out = flow["out"]["autograde"].stdout
    assert "sandbox: on" in out and "graded 3 of 3 submissions" in out
    for student, lost in [(ADA, []), (BY_HAND, []), (BO, EXPECTED_LOSSES[BUG])]:
        got = {g: float(flow["scores"][(student, g)]) for g in flow["max_scores"]}
        assert got == expected_scores(flow, lost), student
    assert EXPECTED_LOSSES[BUG]  # the buggy one does lose points


def test_each_student_fetches_its_own_feedback_and_not_the_others(flow) -> None:
    returned = flow["out"]["return"].stdout
    assert f"{ADA}: feedback returned" in returned and f"{BO}: feedback returned" in returned
    assert f"not through the exchange (no submission secret): {BY_HAND}" in returned
    total = sum(flow["max_scores"].values())
    lost = sum(flow["max_scores"][g] for g in EXPECTED_LOSSES[BUG])
    for name, score in [(ADA, total), (BO, total - lost)]:
        pages = fetched_feedback(flow, name)
        assert len(pages) == 1, pages  # its one submission graded, none of the other's
        page = pages[0].read_text()
        found = re.search(rf"{NOTEBOOK}: ([\d.]+) of ([\d.]+) points", page)
        assert found, f"{name}: no score in its feedback"
        assert (float(found[1]), float(found[2])) == (score, total), name
        shown = html.unescape(re.sub(r"<[^>]+>", "", page))  # the text, code unhighlighted
        signs_swapped = "[0, z, -y]" in shown  # bo's hat, shown in its own feedback only
        assert signs_swapped == (name == BO)


def test_the_fetched_feedback_renders_its_math_offline_by_itself(flow) -> None:
    page = fetched_feedback(flow, BO)[0]
    assert not (page.parent / "mathjax").exists()  # nbgrader hands out the page alone
    found, requests, _text = open_offline(page, MATH_JS, MATH_READY_JS)
    assert found["summary"] and str(found["version"]).startswith("3.")
    assert found["typeset"] > 0
    assert requests == [page.as_uri()], requests  # nothing else loaded, not even a file


def test_a_student_reads_neither_the_others_work_nor_the_instructors_files(flow) -> None:
    course, exchange = flow["course"], flow["exchange"] / COURSE_ID
    students = flow["students"]
    gradebook = course / "grader" / "gradebook.db"
    for name, other in [(ADA, BO), (BO, ADA)]:
        theirs = submissions_of(flow, other)[-1]
        guessed = Path(str(theirs).rsplit("+", 1)[0])  # its name without the random part
        denied = [
            ("list", exchange / "inbound"),  # where the submissions are: not listed
            ("list", exchange / "feedback"),  # where the feedback pages are: not listed
            ("read", flow["fetched"][other]),  # in the other's home
            ("read", guessed / f"{NOTEBOOK}.ipynb"),
            ("read", gradebook),
            ("list", course / "grader"),
            ("read", course / "grader" / "submitted" / other / ASSIGNMENT / f"{NOTEBOOK}.ipynb"),
            ("read", course / "solutions" / "__init__.py"),
            ("read", course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"),  # the solutions
        ]
        for _kind, path in denied:
            assert path.exists() or path.parent == guessed, path  # (as root) it is there
        allowed = [
            ("read", exchange / "outbound" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"),
            ("read", flow["fetched"][name]),
            ("list", course),  # the course folder is open: what is inside is closed
        ]
        found = students[name].probe(denied + allowed)
        for kind, path in denied:
            assert found[str(path)] in ("PermissionError", "FileNotFoundError"), (kind, path)
        # the folders closed to others are refused outright, not merely missing
        for path in (exchange / "inbound", gradebook, course / "solutions" / "__init__.py"):
            assert found[str(path)] == "PermissionError", path
        assert all(found[str(path)] == "ok" for _kind, path in allowed), found
