"""The JupyterHub flow through nbgrader's exchange, end to end, with real Unix accounts: the
instructor releases and publishes, two students created for the test fetch, work and submit
as themselves with nbgrader's own commands, the instructor collects (beside a submission copied
into grader/submitted/ by hand), autogrades in the sandbox, writes and returns the feedback,
and each student fetches its own. The accounts are removed at the end, also on failure.

Each student's commands run in children of one Python of its own, started at the beginning
(``SHELL``: nbgrader imported once, each step forked from it), rather than in a new interpreter
per command: nbgrader's own command line all the same, a second or two less per step; so do the
instructor's commands, ``python -m grader.course ...`` each forked from one Python of the
instructor's (tests/batch.py, ``CourseShell``)."""

from __future__ import annotations

import html
import json
import os
import pwd
import re
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

import nbformat
import pytest
from nbgrader.api import Gradebook

from grader.course import load_config
from tests.assignments import NOTEBOOKS, mistakes
from tests.batch import CourseShell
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

# What a student's Python runs first: the name rfc3987_syntax taken, as grader/__init__.py takes
# it for the instructor's commands, so that jsonschema (imported by nbformat) does not compile
# the grammars of that package at import (seconds per process, for string formats no schema of
# nbformat or nbgrader uses).
NO_GRAMMARS = "import sys; sys.modules.setdefault('rfc3987_syntax', None)"
# The student's Python, started once: it imports nbgrader, then runs each step asked on stdin
# (one JSON line: {"nbgrader": ARGS}, nbgrader's own command line, what `nbgrader ARGS` runs; or
# {"python": CODE, "argv": ..., "stdin": ...}) in a child process of its own, forked for that
# step alone, and answers with one JSON line: the child's exit status, stdout and stderr.
SHELL = f"""{NO_GRAMMARS}
import io, json, os, tempfile, traceback
import nbformat
from nbgrader.apps.nbgraderapp import main


def step(request):
    if "nbgrader" in request:
        sys.argv = ["nbgrader", *request["nbgrader"]]
        main()
    else:
        sys.argv = ["-c", *request["argv"]]
        sys.stdin = io.StringIO(request["stdin"])
        exec(compile(request["python"], "<step>", "exec"), {{"__name__": "__main__"}})


for line in sys.stdin:
    request = json.loads(line)
    out, err = tempfile.TemporaryFile(), tempfile.TemporaryFile()
    pid = os.fork()
    if pid == 0:
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        code = 0
        try:
            step(request)
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    status = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    out.seek(0)
    err.seek(0)
    found = {{"status": status, "stdout": out.read().decode(), "stderr": err.read().decode()}}
    print(json.dumps(found), flush=True)
"""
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
STEP_SECONDS = 300  # at most, for one step of a student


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
        self.shell: subprocess.Popen | None = None
        self.log = homes.parent / f"{name}-python.log"  # the student's Python's own stderr

    def start(self) -> None:
        """Start the student's Python (SHELL), as the student, in its home, with its own
        environment; it imports nbgrader while the caller goes on."""
        env = {
            "HOME": str(self.home),
            "USER": self.name,
            "LOGNAME": self.name,
            "PATH": "/usr/bin:/bin",
            "LANG": "C.UTF-8",
            "PYTHONWARNINGS": "ignore",
        }
        stage = self.home.parent.parent / "stage" / self.name
        command = as_user(
            [str(PYTHON), "-c", SHELL], uid=self.uid, gid=self.gid, env=env, stage=stage
        )
        with self.log.open("w") as log:
            self.shell = subprocess.Popen(
                command, cwd=self.home, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=log, text=True,
            )  # fmt: skip

    def step(self, request: dict) -> dict:
        """One step in a child of the student's Python: its status (asserted 0) and output."""
        assert self.shell is not None and self.shell.stdin and self.shell.stdout
        watchdog = threading.Timer(STEP_SECONDS, self.shell.kill)
        watchdog.start()
        try:
            self.shell.stdin.write(json.dumps(request) + "\n")
            self.shell.stdin.flush()
            answer = self.shell.stdout.readline()
        finally:
            watchdog.cancel()
        assert answer, f"{self.name}: its Python ended\n{self.log.read_text()}"
        found = json.loads(answer)
        assert found["status"] == 0, f"{self.name}: {request}\n{found}"
        return found

    def nbgrader(self, *args: str) -> dict:
        """``nbgrader ARGS`` as the student."""
        return self.step({"nbgrader": list(args)})

    def python(self, code: str, *argv: str, stdin: str = "") -> dict:
        """``python -c CODE ARGV`` as the student, ``stdin`` its input."""
        return self.step({"python": code, "argv": list(argv), "stdin": stdin})

    def probe(self, checks: list[tuple[str, Path]]) -> dict[str, str]:
        found = self.python(PROBE, stdin=json.dumps([(k, str(p)) for k, p in checks]))
        return json.loads(found["stdout"])

    def remove(self) -> None:
        if self.shell is not None:  # idle between steps: ended at once (no teardown)
            self.shell.kill()
            self.shell.wait()
        subprocess.run(["userdel", self.name], capture_output=True, timeout=60)


def instructor_env(exchange: Path) -> dict[str, str]:
    """The environment of the instructor's commands: the exchange at ``exchange``."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "SO3_EXCHANGE": str(exchange)}
    env.pop("SO3_GRADEBOOK_URL", None)
    env.pop("SO3_SANDBOX", None)  # the default: every submission runs in the sandbox
    return env


def instructor(shell: CourseShell, *args: str, exchange: Path) -> subprocess.CompletedProcess:
    """``python -m grader.course ARGS`` in the course of ``shell`` (tests/batch.py: each
    command a process of its own, forked from one Python that imported the grader once)."""
    result = shell.run(*args, env=instructor_env(exchange))
    assert result.returncode == 0, f"{args} failed:\n{result.stdout}\n{result.stderr}"
    return result


def gradebook_scores(course: Path) -> tuple[dict[tuple[str, str], float], dict[str, float]]:
    """The gradebook's scores by (student, grade id), and the max score by grade id."""
    scores, max_scores = {}, {}
    with Gradebook(f"sqlite:///{course / 'grader' / 'gradebook.db'}") as gradebook:
        for submission in gradebook.assignment_submissions(ASSIGNMENT):
            for notebook in submission.notebooks:
                for grade in notebook.grades:
                    scores[(submission.student_id, grade.name)] = grade.score
                    max_scores[grade.name] = grade.max_score
    return scores, max_scores


@pytest.fixture(scope="module")
def flow() -> Iterator[dict]:
    assert os.geteuid() == 0, "this test makes Unix accounts: run it as root (as CI does)"
    base = Path(tempfile.mkdtemp(prefix="grading-exchange-"))
    base.chmod(0o755)  # students reach their homes and the exchange through it
    students: list[Student] = []
    shell: CourseShell | None = None
    try:
        exchange = base / "exchange"
        exchange.mkdir()
        exchange.chmod(0o1777)  # what nbgrader's docs ask of the exchange root
        course = copy_course(base / "course")
        # the instructor's Python imports the grader while the accounts are made
        shell = CourseShell(course, instructor_env(exchange), timeout=600)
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

        for student in students:
            student.start()  # its Python imports nbgrader while the instructor releases

        def run(*args: str) -> subprocess.CompletedProcess:
            return instructor(shell, *args, exchange=exchange)

        out = {"release": run("release", ASSIGNMENT), "publish": run("publish", ASSIGNMENT)}
        source = nbformat.read(course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", 4)
        answers = solution_code(source)
        for student in students:
            student.nbgrader("fetch_assignment", ASSIGNMENT)
        fetched = {s.name: s.home / ASSIGNMENT / f"{NOTEBOOK}.ipynb" for s in students}
        student_answers = {ADA: answers, BO: {**answers, "hat_answer": HAT_TRANSPOSED}}
        ada.python(EDIT, str(fetched[ADA]), stdin=json.dumps(student_answers[ADA]))
        ada.nbgrader("submit", ASSIGNMENT)
        bo.nbgrader("submit", ASSIGNMENT)  # first the notebook as fetched, blank
        out["collect_first"] = run("collect", ASSIGNMENT)
        bo.python(EDIT, str(fetched[BO]), stdin=json.dumps(student_answers[BO]))
        bo.nbgrader("submit", ASSIGNMENT)  # then its work: collect takes the newer one
        out["collect"] = run("collect", ASSIGNMENT)
        submit_by_hand(course, ASSIGNMENT, NOTEBOOK, BY_HAND, answers)
        out["autograde"] = run("autograde", ASSIGNMENT, "--jobs", "2")
        out["feedback"] = run("feedback", ASSIGNMENT)
        out["return"] = run("return-feedback", ASSIGNMENT)
        for student in students:
            student.nbgrader("fetch_feedback", ASSIGNMENT)
        scores, max_scores = gradebook_scores(course)
        yield {
            "base": base,
            "exchange": exchange,
            "course": course,
            "students": {s.name: s for s in students},
            "fetched": fetched,
            "out": out,
            "scores": scores,
            "max_scores": max_scores,
        }
    finally:
        if shell is not None:
            shell.close()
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
