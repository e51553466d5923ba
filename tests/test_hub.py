"""The course on a real JupyterHub (deploy/, `make hub`), end to end in Debian's Chromium.

Root makes the accounts (an instructor and two students, each with a password, the students in
the hub's student group) and starts the hub with `make hub`; everything else runs as the
account it belongs to. The instructor, as itself, releases and publishes so3-exp-log (while the
hub starts). Each student logs in on the hub's login page (PAM), opens the Assignments tab of
its JupyterLab, fetches the assignment, puts its answers into the notebook by writing the file
through its own server (the contents API, with the page's session), opens the notebook, runs
*Validate* from the notebook's toolbar and reads the result in the dialog, and clicks *Submit*
(bo twice: first the notebook as fetched, then its work); the two students work side by side,
each step clicked in both pages before either is waited for. The instructor logs in to the
formgrader service (while the students validate), collects and autogrades in the sandbox as
itself, sees both submissions with the scores the answers must get, finds that the
formgrader's autograde button and feedback buttons refuse (pointing to `make autograde` and
`make feedback`) and write nothing, and returns the feedback (`make grades` runs meanwhile);
each student clicks *Fetch Feedback* and opens its page, whose math renders. A student reaches
neither the formgrader nor the other student's server, through the browser or the API, nor the
course's folders as itself (tried while the instructor grades); its server runs as itself. A
screenshot of each step goes to tests/artifacts/hub/ (book/deployment.md shows copies of some,
from book/_static/deployment/), with the commands' output (commands.log) and the time each step
ended (steps.log). `make hub-stop` and the removal of the accounts run also on failure, and no
process of the accounts may be left.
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
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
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
        deadline = time.monotonic() + 30
        while self.processes() and time.monotonic() < deadline:  # userdel refuses until gone
            time.sleep(0.1)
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
    out: dict[str, str] = field(default_factory=dict)  # each instructor command's output
    steps: list[str] = field(default_factory=list)
    started: float = field(default_factory=time.monotonic)

    def step(self, name: str) -> None:
        """Note the time a step ended (steps.log among the artifacts: where the time goes)."""
        self.steps.append(f"{time.monotonic() - self.started:6.1f} s  {name}")

    def release(self) -> None:
        """``make release`` and ``make publish``, as the instructor."""
        self.out["release"] = self.instructor_runs("release")
        self.out["publish"] = self.instructor_runs("publish")

    def instructor_runs(self, command: str, *options: str) -> str:
        """``python -m grader.course <command> so3-exp-log [options]`` (what ``make <command>``
        runs) as the instructor, in the course."""
        env = {"SO3_EXCHANGE": str(self.exchange), "PYTHONWARNINGS": "ignore"}
        result = self.instructor.run(
            "-m", "grader.course", command, ASSIGNMENT, *options, cwd=self.course, env=env
        )
        self.log.append(f"$ make {command}\n{result.stdout}{result.stderr}")
        self.step(f"make {command}")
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
    hub = None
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
        hub = Hub(
            url=f"http://127.0.0.1:{port}", base=base, course=course, exchange=exchange,
            instructor=instructor, students={a.name: a for a in accounts[1:]},
            state=base / "state", log=[],
        )  # fmt: skip
        with ThreadPoolExecutor(max_workers=1) as pool:
            # the instructor releases and publishes while the hub starts (neither needs the other)
            released = pool.submit(hub.release)
            started = make("hub", f"HUB_PORT={port}", env=env)
            hub.step("make hub")
            released.result()
        hub.log.insert(0, started.stdout)
        assert started.returncode == 0, f"make hub:\n{started.stdout}\n{started.stderr}"
        yield hub
    finally:
        stopped = make("hub-stop", env=env) if env else None
        left = {a.name: a.remove() for a in accounts}
        if grouped:
            subprocess.run(["groupdel", STUDENTS], capture_output=True, timeout=60, check=False)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        log = base / "state" / "hub.log"
        if log.is_file():
            shutil.copy(log, ARTIFACTS / "hub.log")
        if hub is not None:
            hub.step("make hub-stop, the accounts removed")
            (ARTIFACTS / "commands.log").write_text("\n".join(hub.log))
            (ARTIFACTS / "steps.log").write_text("\n".join(hub.steps) + "\n")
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


def submit(page: Page) -> None:
    """Click Submit in the Assignments tab (``submitted`` waits for the listing)."""
    fetched_row(page).get_by_role("button", name="Submit").first.click()


def submitted(page: Page, times: int) -> None:
    """Then ``times`` submissions are listed."""
    expect(submitted_rows(page)).to_have_count(times, timeout=WAIT_MS)


def write_answers(page: Page, student: Account, answers: dict) -> None:
    """The answers into the fetched notebook through the student's own server, then the
    notebook opened from the Assignments tab (its kernel starts)."""
    base = f"/user/{student.name}/"
    written, status = page.evaluate(
        WRITE_ANSWERS, [base, f"{ASSIGNMENT}/{NOTEBOOK}.ipynb", answers]
    )
    assert (written, status) == (len(answers), 200)
    fetched_row(page).get_by_text(ASSIGNMENT).first.click()  # its notebooks
    link = page.locator("#fetched_assignments_list").get_by_text(NOTEBOOK, exact=True).first
    link.click()


def validated(page: Page, name: str) -> str:
    """(Validate clicked in the notebook's toolbar:) the text of the result dialog, closed."""
    dialog = page.locator(".jp-Dialog")
    expect(dialog).to_be_visible(timeout=WAIT_MS)
    text = dialog.inner_text()
    shot(page, f"{name}-validate")
    dialog.get_by_role("button").last.click()
    return text


def students_work(
    pages: dict[str, Page], hub: Hub, answers: dict[str, dict], meanwhile: Callable[[], None]
) -> dict[str, str]:
    """(Logged in:) each student fetches, answers, validates and submits, bo twice (first the
    notebook as fetched); the two side by side, each step clicked in both pages before either
    is waited for (``meanwhile`` runs while their servers validate). The validations' texts."""
    students = {name: hub.students[name] for name in pages}
    for name, page in pages.items():
        page.wait_for_url(re.compile(rf"/user/{name}/lab"), timeout=WAIT_MS)
        expect(page.get_by_text("Nbgrader", exact=True)).to_be_visible(timeout=WAIT_MS)
        shot(page, f"{LABEL[name]}-lab")
    hub.step("both JupyterLabs loaded")
    for page in pages.values():
        open_assignments(page)
        released = page.locator("#released_assignments_list .list_item").filter(has_text=ASSIGNMENT)
        released.get_by_role("button", name="Fetch").click()
    for name, page in pages.items():
        expect(fetched_row(page)).to_have_count(1, timeout=WAIT_MS)
        shot(page, f"{LABEL[name]}-fetched")
    hub.step("both fetched")
    submit(pages[BO])  # the notebook as fetched
    write_answers(pages[ADA], students[ADA], answers[ADA])
    submitted(pages[BO], 1)
    write_answers(pages[BO], students[BO], answers[BO])
    for name, page in pages.items():
        expect(page.locator(".validate-button").first).to_be_visible(timeout=WAIT_MS)
        shot(page, f"{LABEL[name]}-notebook")
    hub.step("both notebooks open")
    for page in pages.values():
        page.locator(".validate-button").first.click()
    meanwhile()
    texts = {name: validated(page, LABEL[name]) for name, page in pages.items()}
    hub.step("both validated")
    for page in pages.values():
        open_assignments(page)
        submit(page)
    for name, page in pages.items():
        submitted(page, {ADA: 1, BO: 2}[name])
        shot(page, f"{LABEL[name]}-submitted")
    hub.step("both submitted")
    return texts


def fetch_feedback(page: Page) -> None:
    """Click Fetch Feedback in the Assignments tab."""
    open_assignments(page)
    page.locator("#submitted_assignments_list").get_by_role(
        "button", name="Fetch Feedback"
    ).first.click()


def open_feedback(page: Page, hub: Hub, student: Account) -> Page:
    """(Fetch Feedback clicked:) the page it brought, opened through the server."""
    expect(page.get_by_text("(view feedback)")).to_have_count(1, timeout=WAIT_MS)
    shot(page, f"{LABEL[student.name]}-feedback-fetched")
    pages = sorted((student.home / ASSIGNMENT / "feedback").glob(f"*/{NOTEBOOK}.html"))
    assert len(pages) == 1, pages  # its newest submission's, none of the other's
    relative = pages[0].relative_to(student.home).as_posix()
    view = page.context.new_page()
    view.goto(f"{hub.url}/user/{student.name}/files/{relative}")
    return view


def feedback_read(view: Page, student: Account) -> dict:
    """The feedback page once its math is typeset: what MathJax did and the page's text."""
    view.wait_for_function(MATH_READY_JS, timeout=WAIT_MS)
    found = view.evaluate(MATH_JS)
    found["text"] = view.inner_text("body")
    shot(view, f"{LABEL[student.name]}-feedback")
    view.close()
    return found


def refused_to_a_student(page: Page, hub: Hub) -> None:
    """What a student (ada, in a page of its session) cannot reach, through the browser and
    through the API: the formgrader, the other student's server, a folder outside its own."""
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


def closed_to_a_student(hub: Hub) -> None:
    """Through Unix permissions, as the student itself (a kernel or a terminal could): the
    course's folders, the other's home and the exchange's inbound cannot be listed."""
    closed = [hub.course / "grader", hub.course / "solutions", hub.course / "notebooks",
              hub.students[BO].home, hub.exchange / COURSE_ID / "inbound"]  # fmt: skip
    ada = hub.students[ADA]
    found = ada.run("-c", PROBE, cwd=ada.home, env={}, stdin=json.dumps([str(p) for p in closed]))
    assert set(json.loads(found.stdout).values()) == {"PermissionError"}, found.stdout


def formgrader_log_in(page: Page, hub: Hub, path: str) -> None:
    """The instructor logs in to the formgrader's page ``path`` (through the hub's OAuth)."""
    log_in(page, hub, hub.instructor, next_path=path)
    page.wait_for_url(re.compile(re.escape(path)), timeout=WAIT_MS)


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
    out = hub.out  # release and publish ran while the hub started
    assert f"published {ASSIGNMENT} into" in out["publish"]
    source = nbformat.read(hub.course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", 4)
    answers = solution_code(source)
    bug = {**answers, **MISTAKES[BUG].answers}
    with sync_playwright() as p, ThreadPoolExecutor(max_workers=2) as pool:
        browser: Browser = p.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        try:
            pages = {name: browser.new_context(viewport=VIEW).new_page() for name in (ADA, BO)}
            for name in (ADA, BO):  # both spawn at once
                log_in(pages[name], hub, hub.students[name], name=f"{LABEL[name]}-login")
            teacher = browser.new_context(viewport=VIEW).new_page()
            submissions = FORMGRADER + "/manage_submissions/" + ASSIGNMENT
            validations = students_work(
                pages, hub, {ADA: answers, BO: bug},
                meanwhile=lambda: formgrader_log_in(teacher, hub, submissions),
            )  # fmt: skip
            assert "Success! Your notebook passes all the tests." in validations[ADA], validations
            assert "Success!" not in validations[BO] and "failed" in validations[BO], validations

            # the instructor, as itself: collect, autograde in the sandbox; meanwhile a student
            # tries what it may not reach
            def grade() -> None:
                out["collect"] = hub.instructor_runs("collect")
                out["autograde"] = hub.instructor_runs("autograde", "--jobs", "2")

            graded_now = pool.submit(grade)
            probed = pool.submit(closed_to_a_student, hub)
            refused = pages[ADA].context.new_page()
            refused_to_a_student(refused, hub)
            refused.close()
            hub.step("a student refused")
            graded_now.result()
            probed.result()
            assert f"{ADA}: collected" in out["collect"] and f"{BO}: collected" in out["collect"]
            assert "sandbox: on" in out["autograde"]
            assert "graded 2 of 2 submissions" in out["autograde"], out["autograde"]
            grades = pool.submit(hub.instructor_runs, "grades")  # it only reads the gradebook

            teacher.goto(hub.url + submissions)  # logged in while the students validated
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
            hub.step("the formgrader refused")
            out["feedback"] = hub.instructor_runs("feedback")
            out["return"] = hub.instructor_runs("return-feedback")
            for name in (ADA, BO):
                assert f"{name}: feedback returned" in out["return"], out["return"]

            for name in (ADA, BO):
                fetch_feedback(pages[name])
            views = {name: open_feedback(pages[name], hub, hub.students[name]) for name in pages}
            for name, lost in [(ADA, []), (BO, sorted(MISTAKES[BUG].loses))]:
                found = feedback_read(views[name], hub.students[name])
                assert found["typeset"] > 0 and str(found["version"]).startswith("3."), found
                score, total = expected_score(lost)
                points = re.search(rf"{NOTEBOOK}: ([\d.]+) of ([\d.]+) points", found["text"])
                assert points, found["text"][:400]
                assert (float(points[1]), float(points[2])) == (score, total), name
            hub.step("both read their feedback")
            out["grades"] = grades.result()
        finally:
            browser.close()
    for name, student in hub.students.items():  # each server runs as its user
        servers = [pid for pid in student.processes() if b"jupyterhub-singleuser" in
                   Path(f"/proc/{pid}/cmdline").read_bytes()]  # fmt: skip
        assert servers, name
