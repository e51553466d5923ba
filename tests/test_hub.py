"""The course on a real JupyterHub (deploy/, `make hub`), end to end in Debian's Chromium.

Root makes the accounts (an instructor and two students, each with a password, the students in
the hub's student group) and starts the hub with `make hub`; everything else runs as the
account it belongs to. The instructor, as itself, releases and publishes so3-exp-log. Each
student logs in on the hub's login page (PAM), opens the Assignments tab of its JupyterLab,
fetches the assignment, puts its answers into the notebook by writing the file through its
own server (the contents API, with the page's session), opens the notebook, runs *Validate*
from the notebook's toolbar and reads the result in the dialog, and clicks *Submit* (bo twice:
first the notebook as fetched, then its work). The instructor, as itself, collects and
autogrades in the sandbox, logs in to the formgrader service, sees both submissions with the
scores the answers must get, finds that the formgrader's autograde button refuses (pointing to
`make autograde`), and returns the feedback; each student clicks *Fetch Feedback* and opens its
page, whose math renders. A student reaches neither the formgrader nor the other student's
server, through the browser or the API; its server runs as itself. A screenshot of each step
goes to tests/artifacts/hub/ (book/deployment.md shows copies of some, from
book/_static/deployment/). `make hub-stop` and the removal of the accounts run also on failure,
and no process of the accounts may be left.
"""

from __future__ import annotations

import json
import os
import pwd
import re
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import nbformat
import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright

from grader.course import load_config
from tests.assignments import NOTEBOOKS, mistakes
from tests.course_copy import copy_course, solution_code
from tests.test_book import CHROMIUM, CHROMIUM_ARGS
from tests.test_grading_report import MATH_JS, MATH_READY_JS
from tests.unprivileged import PYTHON, as_user

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "tests" / "artifacts" / "hub"
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
COURSE_ID = load_config().CourseDirectory.course_id
TAG = f"{os.getpid() % 100_000}"
INSTRUCTOR, ADA, BO = f"so3hi{TAG}", f"so3ha{TAG}", f"so3hb{TAG}"
LABEL = {ADA: "ada", BO: "bo"}  # in the screenshots' names
STUDENTS = f"so3hs{TAG}"  # the Unix group of the students
BUG = "hat_transposed"  # bo's mistake (notebooks/so3-exp-log/mistakes.toml)
MISTAKES = {m.name: m for m in mistakes(NOTEBOOKS / ASSIGNMENT)}
VIEW = {"width": 1280, "height": 800}
WAIT_MS = 90_000  # a spawn, a validation or a fetch on a busy machine
FORMGRADER = f"/services/{COURSE_ID}/formgrader"

# In the page: the notebook through the server's contents API, its answer cells (by cell id)
# replaced, written back; the session's cookie and XSRF token are the page's own.
WRITE_ANSWERS = """async ([base, path, answers]) => {
    const xsrf = document.cookie.match(/_xsrf=([^;]+)/)[1];
    const url = base + 'api/contents/' + path;
    const headers = {'X-XSRFToken': decodeURIComponent(xsrf), 'Content-Type': 'application/json'};
    const nb = await (await fetch(url + '?content=1', {headers})).json();
    let written = 0;
    for (const cell of nb.content.cells) {
        if (cell.id in answers) { cell.source = answers[cell.id]; written += 1; }
    }
    const put = await fetch(url, {method: 'PUT', headers,
        body: JSON.stringify({type: 'notebook', format: 'json', content: nb.content})});
    return [written, put.status];
}"""
# As a student: what listing each folder on stdin gives ('ok' or the error's name).
PROBE = """import json, os, sys
found = {}
for path in json.load(sys.stdin):
    try:
        os.listdir(path)
        found[path] = "ok"
    except OSError as error:
        found[path] = type(error).__name__
print(json.dumps(found))
"""
# In the page: the status of a GET with the session's cookies, after the redirects (through
# the hub's OAuth, which refuses an account without access).
STATUS_OF = """async (url) => (await fetch(url)).status"""
# a POST as the formgrader's own page sends it (the XSRF token of its cookie): [status, text]
POST_JS = """async (url) => {
  const token = decodeURIComponent((document.cookie.match(/(?:^|; )_xsrf=([^;]*)/) || [])[1] || "");
  const answer = await fetch(url, {method: "POST", headers: {"X-XSRFToken": token}});
  return [answer.status, await answer.text()];
}"""


class Account:
    """A Unix account made for the test, with a password."""

    def __init__(self, name: str, homes: Path, groups: tuple[str, ...] = ()) -> None:
        self.name = name
        self.home = homes / name
        self.password = secrets.token_urlsafe(12)
        extra = ["--groups", ",".join(groups)] if groups else []
        root(["useradd", "--create-home", "--home-dir", str(self.home), "--shell", "/bin/sh",
              "--user-group", *extra, name])  # fmt: skip
        root(["chpasswd"], stdin=f"{name}:{self.password}\n")
        entry = pwd.getpwnam(name)
        self.uid, self.gid = entry.pw_uid, entry.pw_gid
        self.home.chmod(0o700)

    def run(
        self, *args: str, cwd: Path, env: dict[str, str], stdin: str = ""
    ) -> subprocess.CompletedProcess:
        """This Python with ``args`` as the account itself, with only ``env`` (and its own)."""
        env = {"HOME": str(self.home), "USER": self.name, "LOGNAME": self.name,
               "PATH": f"{PYTHON.parent}:/usr/bin:/bin", "LANG": "C.UTF-8", **env}  # fmt: skip
        stage = self.home.parent.parent / "stage" / self.name
        command = as_user([str(PYTHON), *args], uid=self.uid, gid=self.gid, env=env, stage=stage)
        result = subprocess.run(
            command, cwd=cwd, input=stdin, capture_output=True, text=True, timeout=300,
            check=False,
        )  # fmt: skip
        assert result.returncode == 0, f"{self.name}: {args}\n{result.stdout}\n{result.stderr}"
        return result

    def processes(self) -> list[int]:
        """The pids of the processes running as this account."""
        found = []
        for status in Path("/proc").glob("[0-9]*/status"):
            try:
                uids = re.search(r"^Uid:\s+(\d+)", status.read_text(), re.M)
            except OSError:
                continue
            if uids and int(uids[1]) == self.uid:
                found.append(int(status.parent.name))
        return found

    def remove(self) -> list[int]:
        """Kill what still runs as the account (returned), then remove the account."""
        left = self.processes()
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(["userdel", self.name], capture_output=True, timeout=60, check=False)
        return left


def root(command: list[str], stdin: str = "") -> None:
    subprocess.run(command, input=stdin, check=True, capture_output=True, text=True, timeout=60)


def free_ports(count: int) -> int:
    """The first of ``count`` consecutive free ports on 127.0.0.1."""
    for base in range(20_000 + (os.getpid() % 4000) * 8, 60_000, 8):
        try:
            for port in range(base, base + count):
                with socket.socket() as probe:
                    probe.bind(("127.0.0.1", port))
        except OSError:
            continue
        return base
    raise RuntimeError("no free ports")


@dataclass
class Hub:
    url: str
    base: Path
    course: Path
    exchange: Path
    instructor: Account
    students: dict[str, Account]
    state: Path
    log: list[str]

    def instructor_runs(self, command: str, *options: str) -> str:
        """``python -m grader.course <command> so3-exp-log [options]`` (what ``make <command>``
        runs) as the instructor, in the course."""
        env = {"SO3_EXCHANGE": str(self.exchange), "PYTHONWARNINGS": "ignore"}
        result = self.instructor.run(
            "-m", "grader.course", command, ASSIGNMENT, *options, cwd=self.course, env=env
        )
        self.log.append(f"$ make {command}\n{result.stdout}{result.stderr}")
        return result.stdout


def make(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    """A target of the Makefile, taking the virtual environment as it is (not rebuilt)."""
    command = ["make", "--no-print-directory", "-o", ".venv/.requirements-installed", *args]
    return subprocess.run(
        command, cwd=ROOT, env={**os.environ, **env}, capture_output=True, text=True,
        timeout=240, check=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def hub() -> Iterator[Hub]:
    assert os.geteuid() == 0, "this test makes Unix accounts and starts a hub: run it as root"
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    base = Path(tempfile.mkdtemp(prefix="hub-"))
    base.chmod(0o755)
    accounts: list[Account] = []
    env: dict[str, str] = {}
    grouped = False
    try:
        exchange = base / "exchange"
        exchange.mkdir()
        exchange.chmod(0o1777)
        (base / "homes").mkdir()
        root(["groupadd", STUDENTS])
        grouped = True
        instructor = Account(INSTRUCTOR, base / "homes")
        accounts.append(instructor)
        for name in (ADA, BO):
            accounts.append(Account(name, base / "homes", groups=(STUDENTS,)))
        course = copy_course(instructor.home / "course")
        root(["chown", "-R", f"{INSTRUCTOR}:{INSTRUCTOR}", str(course)])
        port = free_ports(4)
        env = {
            "SO3_HUB_STATE": str(base / "state"),
            "SO3_HUB_INSTRUCTORS": INSTRUCTOR,
            "SO3_HUB_STUDENTS": STUDENTS,
            "SO3_COURSE_ROOT": str(course),
            "SO3_EXCHANGE": str(exchange),
            "SO3_HUB_SHOW_CLOSED": "1",  # this machine's Python lies under /root
        }
        started = make("hub", f"HUB_PORT={port}", env=env)
        assert started.returncode == 0, f"make hub:\n{started.stdout}\n{started.stderr}"
        yield Hub(
            url=f"http://127.0.0.1:{port}", base=base, course=course, exchange=exchange,
            instructor=instructor, students={a.name: a for a in accounts[1:]},
            state=base / "state", log=[started.stdout],
        )  # fmt: skip
    finally:
        stopped = make("hub-stop", env=env) if env else None
        left = {a.name: a.remove() for a in accounts}
        if grouped:
            subprocess.run(["groupdel", STUDENTS], capture_output=True, timeout=60, check=False)
        log = base / "state" / "hub.log"
        if log.is_file():
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            shutil.copy(log, ARTIFACTS / "hub.log")
        shutil.rmtree(base, ignore_errors=True)
        assert stopped is None or stopped.returncode == 0, stopped.stderr
        assert not any(left.values()), f"processes left after make hub-stop: {left}"


def shot(page: Page, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"))


def log_in(page: Page, hub: Hub, account: Account, next_path: str = "", name: str = "") -> None:
    """The hub's login page: the account's name and Unix password (a screenshot ``name`` of
    the page filled in)."""
    page.goto(hub.url + (next_path or "/hub/login"))
    page.fill("#username_input", account.name)
    page.fill("#password_input", account.password)
    if name:
        shot(page, name)
    page.click("#login_submit")


def open_assignments(page: Page) -> None:
    """The Assignments tab, from JupyterLab's Nbgrader menu."""
    page.get_by_text("Nbgrader", exact=True).click()
    page.get_by_text("Assignment List", exact=True).click()
    expect(page.locator("#nbgrader-assignment-list")).to_be_visible(timeout=WAIT_MS)


def fetched_row(page: Page) -> object:
    return page.locator("#fetched_assignments_list .list_item").filter(has_text=ASSIGNMENT)


def submitted_rows(page: Page) -> object:
    """The submissions listed under Submitted assignments (one line per time stamp)."""
    stamp = re.compile(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d+ UTC")
    return page.locator("#submitted_assignments_list").get_by_text(stamp)


def submit(page: Page, times: int) -> None:
    """Click Submit in the Assignments tab; then ``times`` submissions are listed."""
    fetched_row(page).get_by_role("button", name="Submit").first.click()
    expect(submitted_rows(page)).to_have_count(times, timeout=WAIT_MS)


def validate(page: Page, name: str) -> str:
    """Validate from the notebook's toolbar; the text of the result dialog."""
    page.locator(".validate-button").first.click()
    dialog = page.locator(".jp-Dialog")
    expect(dialog).to_be_visible(timeout=WAIT_MS)
    text = dialog.inner_text()
    shot(page, f"{name}-validate")
    dialog.get_by_role("button").last.click()
    return text


def student_works(page: Page, hub: Hub, student: Account, answers: dict, submits: int) -> str:
    """(Logged in:) fetch, answer, validate, submit (``submits`` times, the first one blank if
    twice): the validation's text."""
    name = LABEL[student.name]
    page.wait_for_url(re.compile(rf"/user/{student.name}/lab"), timeout=WAIT_MS)
    expect(page.get_by_text("Nbgrader", exact=True)).to_be_visible(timeout=WAIT_MS)
    shot(page, f"{name}-lab")
    open_assignments(page)
    released = page.locator("#released_assignments_list .list_item").filter(has_text=ASSIGNMENT)
    released.get_by_role("button", name="Fetch").click()
    expect(fetched_row(page)).to_have_count(1, timeout=WAIT_MS)
    shot(page, f"{name}-fetched")
    if submits == 2:
        submit(page, 1)  # the notebook as fetched
    base = f"/user/{student.name}/"
    written, status = page.evaluate(
        WRITE_ANSWERS, [base, f"{ASSIGNMENT}/{NOTEBOOK}.ipynb", answers]
    )
    assert (written, status) == (len(answers), 200)
    fetched_row(page).get_by_text(ASSIGNMENT).first.click()  # its notebooks
    link = page.locator("#fetched_assignments_list").get_by_text(NOTEBOOK, exact=True).first
    link.click()
    expect(page.locator(".validate-button").first).to_be_visible(timeout=WAIT_MS)
    shot(page, f"{name}-notebook")
    text = validate(page, name)
    open_assignments(page)
    submit(page, submits)
    shot(page, f"{name}-submitted")
    return text


def feedback_page(page: Page, hub: Hub, student: Account) -> dict:
    """Fetch Feedback in the Assignments tab, then the page it brought, through the server."""
    open_assignments(page)
    page.locator("#submitted_assignments_list").get_by_role(
        "button", name="Fetch Feedback"
    ).first.click()
    expect(page.get_by_text("(view feedback)")).to_have_count(1, timeout=WAIT_MS)
    shot(page, f"{LABEL[student.name]}-feedback-fetched")
    pages = sorted((student.home / ASSIGNMENT / "feedback").glob(f"*/{NOTEBOOK}.html"))
    assert len(pages) == 1, pages  # its newest submission's, none of the other's
    relative = pages[0].relative_to(student.home).as_posix()
    view = page.context.new_page()
    view.goto(f"{hub.url}/user/{student.name}/files/{relative}")
    view.wait_for_function(MATH_READY_JS, timeout=WAIT_MS)
    found = view.evaluate(MATH_JS)
    found["text"] = view.inner_text("body")
    shot(view, f"{LABEL[student.name]}-feedback")
    view.close()
    return found


def expected_score(lost: list[str]) -> tuple[float, float]:
    """(score, max) of so3-exp-log with the graded cells ``lost`` at zero, from the release's
    cell metadata (the points each graded cell is worth)."""
    released = Path(ROOT / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb")
    cells = json.loads(released.read_text())["cells"]
    points = {
        c["metadata"]["nbgrader"]["grade_id"]: float(c["metadata"]["nbgrader"]["points"])
        for c in cells
        if c.get("metadata", {}).get("nbgrader", {}).get("grade")
    }
    assert set(lost) <= set(points), lost
    total = sum(points.values())
    return total - sum(points[g] for g in lost), total


def test_the_course_on_a_hub_in_a_browser(hub: Hub) -> None:
    out = {
        "release": hub.instructor_runs("release"),
        "publish": hub.instructor_runs("publish"),
    }
    assert f"published {ASSIGNMENT} into" in out["publish"]
    source = nbformat.read(hub.course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", 4)
    answers = solution_code(source)
    bug = {**answers, **MISTAKES[BUG].answers}
    ada, bo = hub.students[ADA], hub.students[BO]
    with sync_playwright() as p:
        browser: Browser = p.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        try:
            pages = {name: browser.new_context(viewport=VIEW).new_page() for name in (ADA, BO)}
            for name in (ADA, BO):  # both spawn at once
                log_in(pages[name], hub, hub.students[name], name=f"{LABEL[name]}-login")
            validated = {
                ADA: student_works(pages[ADA], hub, ada, answers, submits=1),
                BO: student_works(pages[BO], hub, bo, bug, submits=2),
            }
            assert "Success! Your notebook passes all the tests." in validated[ADA], validated
            assert "Success!" not in validated[BO] and "failed" in validated[BO], validated

            # the instructor, as itself: collect, autograde in the sandbox
            out["collect"] = hub.instructor_runs("collect")
            out["autograde"] = hub.instructor_runs("autograde", "--jobs", "1")
            assert f"{ADA}: collected" in out["collect"] and f"{BO}: collected" in out["collect"]
            assert "sandbox: on" in out["autograde"]
            assert "graded 2 of 2 submissions" in out["autograde"], out["autograde"]

            teacher = browser.new_context(viewport=VIEW).new_page()
            log_in(teacher, hub, hub.instructor, next_path=FORMGRADER + "/manage_submissions/"
                   + ASSIGNMENT)  # fmt: skip
            rows = teacher.locator("#main-table tr")
            expect(rows).to_have_count(2, timeout=WAIT_MS)
            shot(teacher, "formgrader-submissions")
            shown = {
                rows.nth(i).locator(".student-id").inner_text().strip(): rows.nth(i)
                .locator(".score")
                .inner_text()
                .strip()
                for i in range(2)
            }
            for name, lost in [(ADA, []), (BO, sorted(MISTAKES[BUG].loses))]:
                score, total = expected_score(lost)
                assert shown[name] == f"{score:g} / {total:g}", (name, shown)
            assert MISTAKES[BUG].loses  # bo's mistake does cost points

            # the formgrader's autograde button: refused, pointing to make autograde
            rows.filter(has_text=BO).locator(".autograde a").click()
            modal = teacher.locator("#error-modal")
            expect(modal).to_be_visible(timeout=WAIT_MS)
            expect(modal).to_have_class(re.compile(r"\bin\b"))  # faded in
            teacher.wait_for_timeout(500)  # the end of the fade (the picture)
            assert "make autograde ASSIGNMENT=so3-exp-log" in modal.inner_text()
            shot(teacher, "formgrader-autograde-refused")
            modal.get_by_role("button").last.click()
            expect(rows.filter(has_text=BO).locator(".score")).to_have_text(shown[BO])
            graded = hub.course / "grader" / "autograded" / BO / ASSIGNMENT
            assert (graded / ".grading-run.json").is_file()  # make autograde's grade stays

            # the feedback buttons (an assignment's and a student's): refused, nothing written
            for route in ("generate_feedback", "release_feedback", f"{BO}/generate_feedback"):
                url = f"{hub.url}{FORMGRADER}/api/assignment/{ASSIGNMENT}/{route}"
                status, text = teacher.evaluate(POST_JS, url)
                assert status == 200, (route, status, text[:300])
                answer = json.loads(text)
                assert answer["success"] is False, (route, answer)
                assert f"make feedback ASSIGNMENT={ASSIGNMENT}" in answer["log"], answer
            assert not list((hub.course / "grader" / "feedback").glob(f"*/{ASSIGNMENT}/*.html"))
            out["feedback"] = hub.instructor_runs("feedback")
            out["return"] = hub.instructor_runs("return-feedback")
            out["grades"] = hub.instructor_runs("grades")
            for name in (ADA, BO):
                assert f"{name}: feedback returned" in out["return"], out["return"]

            for name, lost in [(ADA, []), (BO, sorted(MISTAKES[BUG].loses))]:
                found = feedback_page(pages[name], hub, hub.students[name])
                assert found["typeset"] > 0 and str(found["version"]).startswith("3.")
                score, total = expected_score(lost)
                points = re.search(rf"{NOTEBOOK}: ([\d.]+) of ([\d.]+) points", found["text"])
                assert points, found["text"][:400]
                assert (float(points[1]), float(points[2])) == (score, total), name

            # what a student cannot reach, through the browser and through the API
            page = pages[ADA]
            page.goto(hub.url + FORMGRADER)
            expect(page.locator("body")).to_contain_text("403", timeout=WAIT_MS)
            shot(page, "student-formgrader-refused")
            api = f"{hub.url}{FORMGRADER}/api/submissions/{ASSIGNMENT}"
            assert page.evaluate(STATUS_OF, api) == 403
            theirs = f"{hub.url}/user/{BO}/api/contents/{ASSIGNMENT}/{NOTEBOOK}.ipynb"
            assert page.evaluate(STATUS_OF, theirs) == 403
            page.goto(f"{hub.url}/user/{BO}/lab")
            expect(page.locator("body")).to_contain_text("403", timeout=WAIT_MS)
            outside = f"{hub.url}/user/{ADA}/api/contents/..%2F{BO}"
            assert page.evaluate(STATUS_OF, outside) in (400, 403, 404)
        finally:
            browser.close()
    # and through Unix permissions, as the student itself (a kernel or a terminal could)
    closed = [hub.course / "grader", hub.course / "solutions", hub.course / "notebooks",
              hub.students[BO].home, hub.exchange / COURSE_ID / "inbound"]  # fmt: skip
    ada = hub.students[ADA]
    found = ada.run("-c", PROBE, cwd=ada.home, env={}, stdin=json.dumps([str(p) for p in closed]))
    assert set(json.loads(found.stdout).values()) == {"PermissionError"}, found.stdout
    for name, student in hub.students.items():  # each server runs as its user
        servers = [pid for pid in student.processes() if b"jupyterhub-singleuser" in
                   Path(f"/proc/{pid}/cmdline").read_bytes()]  # fmt: skip
        assert servers, name
    (ARTIFACTS / "commands.log").write_text("\n".join(hub.log))
