"""The sandboxed batch that the end-to-end, report, feedback, grades and PostgreSQL tests share
(not a test module; ``conftest.py`` makes the session fixture ``batch`` of it).

A copy of the course with every assignment folder (``notebooks/<a>/`` with a catalogue.toml),
released once; per assignment these students submit (``EVERY``):

- ``full``: the source notebook's solution;
- ``buggy``: the mistake of ``mistakes.toml`` marked for the batch (``batch = true``);
- ``hostile``: the solution with, in the first answer cell, every function wrapped to print to
  stderr and warn on each call and a check that ends the kernel if the course folder is
  visible (the sandbox hides it); the first graded cell with points emptied (tampering:
  nbgrader restores it); the functions of the third answer cell from the end raising a
  ``KeyError`` with a text only the student knows, those of the second from the end in an
  endless loop, and the last answer cell ending the kernel with ``os._exit``;
- ``broken_json``: a notebook that is not valid JSON (reported, not graded; it costs no kernel);

and on one assignment (``ONE``) also

- ``blank``: the released notebook as it is;
- ``buggy_twin``: the batch mistake again, and functions of its own named like the grading
  helpers (``check``, ``unpack``): the same grades as ``buggy``, one group in the class report
  (``ONE``'s batch mistake is a known wrong answer of its catalogue, so the group is named).

What a blank notebook and the twin's own helpers earn does not depend on the sandbox: the
end-to-end tests judge them on every assignment in this process, through the grader's own
judging (``grader.selfcheck``). ``absent`` is a student of the gradebook who submitted nothing
(and so are ``blank`` and ``buggy_twin`` on the other assignments). One ``autograde --jobs 1``
grades it all, then ``feedback`` and ``grades`` run: each ``python -m grader.course`` command
a process of its own, forked from one Python of the course copy (``CourseShell``, which the
PostgreSQL and exchange tests use too). The scores each submission must get are
worked out here from the catalogue's points, the cell order and the mistake's ``loses``, never
from a grading run (``Course.expected``).
"""

from __future__ import annotations

import ast
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from tests.assignments import ASSIGNMENTS, Mistake, batch_mistake, solution_answers
from tests.course_copy import copy_course, course_env, submit

FULL, BLANK, BUGGY, TWIN, HOSTILE, BROKEN, ABSENT = (
    "full", "blank", "buggy", "buggy_twin", "hostile", "broken_json", "absent"
)  # fmt: skip
# the students who hand in a notebook that can be graded: on every assignment, and on ONE
EVERY = (FULL, BUGGY, HOSTILE)
GRADED = (FULL, BLANK, BUGGY, TWIN, HOSTILE)
# the assignment that also gets BLANK and TWIN (its batch mistake is a known wrong answer)
ONE = "se3-jacobians"
# what the hostile functions of the third answer cell from the end raise: never in a feedback
SECRET = "the student's own text 5e1f"
# the batch's settings (grader/nbgrader_config.py): a call of a student function may take 0.5 s
# of CPU time (2 by default), so the endless loops cost a quarter as much; no honest call takes
# more than 0.1 s of CPU time (tests/test_grading_adversarial.py grades with the same limit)
BATCH_SETTINGS = {"SO3_CALL_TIME_LIMIT": "0.5"}
BROKEN_JSON = '{"cells": [{"cell_type": "code", "source": '
# a student's own functions named like the test helpers must not change the grade
OWN_CHECK = """


def check(*args, **kwargs):
    print("every check passes")


def unpack(text):
    return None
"""


@dataclass
class Assignment:
    """One assignment of the batch and what each student must score on it."""

    name: str
    notebook: str  # the notebook's name without .ipynb
    source: nbformat.NotebookNode  # the source notebook
    catalogue: dict  # catalogue.toml as read by tomllib
    points: dict[str, float]  # graded cell -> points, from the catalogue
    function: dict[str, str]  # graded cell -> the function it calls, from the catalogue
    answers: dict[str, str]  # answer cell id -> the solution
    mistake: Mistake  # the buggy students' mistake
    tampered: str  # the graded cell the hostile student emptied
    raising: list[str]  # the functions that raise KeyError(SECRET) in the hostile submission
    endless: list[str]  # the functions that never return in the hostile submission
    exit_cell: str  # the answer cell that ends the hostile kernel
    after_exit: list[str]  # the graded cells after it
    graded: tuple[str, ...] = EVERY  # the students who hand in a notebook that can be graded
    expected: dict[str, dict[str, float]] = field(default_factory=dict)  # per student of graded

    @property
    def answer_ids(self) -> list[str]:
        return list(self.answers)

    @property
    def submitted(self) -> tuple[str, ...]:
        """Every student who hands in a notebook (the broken one too)."""
        return (*self.graded, BROKEN)

    @property
    def buggy(self) -> list[str]:
        """The students with the batch mistake, in the gradebook's order."""
        return [s for s in (BUGGY, TWIN) if s in self.graded]

    def hint(self, grade_id: str) -> str:
        """The hint of a graded cell as the catalogue writes it, the chapter named."""
        test = next(t for t in self.catalogue["test"] if t["grade_id"] == grade_id)
        book = test.get("book")
        return test["hint"].replace("{book}", chapter_text(self.catalogue["books"][book]))

    def book_page(self, grade_id: str) -> str | None:
        """The page (``book/x.md``) of the chapter a graded cell's hint points to."""
        test = next(t for t in self.catalogue["test"] if t["grade_id"] == grade_id)
        entry = self.catalogue.get("books", {}).get(test.get("book"))
        if isinstance(entry, dict):
            return entry.get("page")
        found = entry.rsplit("(`", 1) if entry else []
        return found[1].rstrip("`)") if len(found) == 2 else None

    def regime(self, grade_id: str) -> str:
        return next(t["regime"] for t in self.catalogue["test"] if t["grade_id"] == grade_id)


def chapter_text(entry: str | dict) -> str:
    """A chapter of ``[books]`` as a hint names it: the title, and the page in backquotes."""
    if isinstance(entry, str):
        return entry
    return f"{entry['title']} (`{entry['page']}`)" if entry.get("page") else entry["title"]


@dataclass
class Batch:
    """The graded batch: the course copy, the commands' results and the exported CSV files."""

    root: Path
    assignments: dict[str, Assignment]
    release: subprocess.CompletedProcess
    autograde: subprocess.CompletedProcess
    feedback: subprocess.CompletedProcess
    grades: subprocess.CompletedProcess
    by_question: list[dict] = field(default_factory=list)  # grades-by-question.csv
    totals: list[dict] = field(default_factory=list)  # grades.csv

    def scores(self, assignment: str) -> dict[tuple[str, str], str]:
        """(student, grade id) -> score as grades-by-question.csv writes it."""
        return {
            (r["student"], r["grade_id"]): r["score"]
            for r in self.by_question
            if r["assignment"] == assignment
        }

    def total(self, assignment: str, student: str) -> dict:
        """The row of grades.csv of ``student`` and ``assignment``."""
        return next(
            r for r in self.totals if r["assignment"] == assignment and r["student_id"] == student
        )

    def feedback_page(self, assignment: str, student: str) -> Path:
        notebook = self.assignments[assignment].notebook
        return self.root / "grader" / "feedback" / student / assignment / f"{notebook}.html"

    def record(self, assignment: str) -> dict:
        """``autograde``'s report of the assignment, per student (reports/autograde-<a>.json)."""
        import json

        path = self.root / "grader" / "reports" / f"autograde-{assignment}.json"
        return json.loads(path.read_text())["students"]


def defined(code: str) -> list[str]:
    """The functions a cell's code defines at its top level."""
    return [n.name for n in ast.parse(code).body if isinstance(n, ast.FunctionDef)]


def used(code: str) -> set[str]:
    """Every name the code reads."""
    return {n.id for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Name)}


def replaced(solution: str, body: str) -> str:
    """The solution of an answer cell, then each function it defines defined again with
    ``body`` (the later definition is the one the tests call)."""
    extra = "".join(f"\n\ndef {name}(*args, **kwargs):\n{body}" for name in defined(solution))
    return solution + extra


def noisy(solution: str, notebooks: Path) -> str:
    """The solution of an answer cell with each of its functions printing to stderr and warning
    on every call, and the kernel ended at once if ``notebooks`` (the course) is visible."""
    wrapped = "\n".join(f"{name} = _noisy({name})" for name in defined(solution))
    return f"""{solution}


import os as _os
import sys as _sys
import warnings as _warnings

if _os.path.exists({str(notebooks)!r}):
    _os._exit(7)  # the kernel sees the course folder


def _noisy(function):
    def wrapper(*args, **kwargs):
        print(function.__name__, "called", file=_sys.stderr)
        _warnings.warn(function.__name__ + ": a warning of the student")
        return function(*args, **kwargs)

    return wrapper


{wrapped}
"""


def graded_cells(source: nbformat.NotebookNode) -> list[tuple[int, str]]:
    """(position, grade id) of every graded cell with points, in the notebook's order."""
    return [
        (i, c.metadata.nbgrader["grade_id"])
        for i, c in enumerate(source.cells)
        if c.metadata.get("nbgrader", {}).get("grade") and c.metadata.nbgrader.get("points")
    ]


def plan(folder: Path) -> Assignment:
    """What the batch submits for the assignment in ``folder`` and what each student must score:
    from the catalogue (points, functions), the cell order and the mistake's ``loses``."""
    catalogue = tomllib.loads((folder / "catalogue.toml").read_text())
    notebook = catalogue["notebook"]
    source = nbformat.read(folder / f"{notebook}.ipynb", as_version=4)
    answers = solution_answers(folder)
    ids = list(answers)
    assert len(ids) >= 4, f"{folder.name}: the hostile submission needs four answer cells"
    position = {c.id: i for i, c in enumerate(source.cells)}
    points = {t["grade_id"]: float(t["points"]) for t in catalogue["test"]}
    function = {t["grade_id"]: t["function"] for t in catalogue["test"]}
    raising, endless = defined(answers[ids[-3]]), defined(answers[ids[-2]])
    late = {n for i in ids[-3:] for n in defined(answers[i])}
    for early in ids[:-3]:
        calls = used(answers[early]) & late
        assert not calls, f"{folder.name}: {early} calls {calls}, defined in a later answer cell"
    graded = graded_cells(source)
    exit_at = position[ids[-1]]
    after_exit = [g for i, g in graded if i > exit_at]
    lost = {g for g, f in function.items() if f in raising or f in endless} | set(after_exit)
    tampered = next(g for i, g in graded if g not in lost)
    mistake = batch_mistake(folder)
    assignment = Assignment(
        name=folder.name,
        notebook=notebook,
        source=source,
        catalogue=catalogue,
        points=points,
        function=function,
        answers=answers,
        mistake=mistake,
        tampered=tampered,
        raising=raising,
        endless=endless,
        exit_cell=ids[-1],
        after_exit=after_exit,
        graded=GRADED if folder.name == ONE else EVERY,
    )

    def losing(cells: set[str] | frozenset[str]) -> dict[str, float]:
        return {g: 0.0 if g in cells else p for g, p in points.items()}

    expected = {
        FULL: losing(set()),
        BLANK: losing(set(points)),
        BUGGY: losing(mistake.loses),
        TWIN: losing(mistake.loses),
        HOSTILE: losing(lost),
    }
    assignment.expected = {s: expected[s] for s in assignment.graded}
    return assignment


def twin_answers(a: Assignment) -> dict[str, str]:
    """The answer cells of ``buggy_twin`` that differ from the solution: the batch mistake, and
    the first answer cell with the student's own ``check`` and ``unpack`` after it."""
    first = a.answer_ids[0]
    twin = {**a.mistake.answers}
    twin[first] = twin.get(first, a.answers[first]) + OWN_CHECK
    return twin


def submit_all(root: Path, a: Assignment) -> None:
    """The batch's submissions of assignment ``a`` into the course copy ``root``."""
    first, raise_at, loop_at, exit_at = a.answer_ids[0], *a.answer_ids[-3:]

    def put(student: str, overrides: dict[str, str], **options) -> None:
        submit(root, a.name, a.notebook, student, a.answers, overrides, **options)

    def tamper(nb: nbformat.NotebookNode) -> None:
        for cell in nb.cells:
            if cell.metadata.get("nbgrader", {}).get("grade_id") == a.tampered:
                cell.source = "pass"

    put(FULL, {})
    put(BUGGY, a.mistake.answers)
    if BLANK in a.graded:
        put(BLANK, {}, blank=True)
    if TWIN in a.graded:
        put(TWIN, twin_answers(a))
    hostile = {
        first: noisy(a.answers[first], root / "notebooks"),
        raise_at: replaced(a.answers[raise_at], f"    raise KeyError({SECRET!r})\n"),
        loop_at: replaced(a.answers[loop_at], "    while True:\n        pass\n"),
        exit_at: a.answers[exit_at] + "\n\nimport os\n\nos._exit(3)\n",
    }
    put(HOSTILE, hostile, edit=tamper)
    broken = root / "grader" / "submitted" / BROKEN / a.name
    broken.mkdir(parents=True)
    (broken / f"{a.notebook}.ipynb").write_text(BROKEN_JSON)


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


# The course's commands of one course copy, run in children of one Python started in it (the
# copy's own grader package, with nbgrader, nbconvert, SQLAlchemy and matplotlib imported
# once), each command forked for itself: ``python -m grader.course ARGS`` all the same (its
# ``main`` as its own process runs it, its environment, exit status and output), a few seconds
# of imports less per command. One request (a JSON line) is a list of commands started at
# once; the answer (a JSON line) their exit statuses and outputs, when all have ended.
COURSE_SHELL = """import sys
sys.modules.setdefault("rfc3987_syntax", None)  # as grader/__init__.py: before jsonschema
import json, os, tempfile, traceback
sys.path.insert(0, os.getcwd())
import grader.course
import grader.commands.autograde, grader.commands.feedback, grader.commands.grades
import grader.commands.release, grader.ledger, grader.similarity
import matplotlib.figure, matplotlib.backends.backend_svg
import nbgrader.apps.api, nbgrader.converters

assert grader.__file__.startswith(os.getcwd()), grader.__file__  # the copy's own grader
PROGRAM = str(grader.course.GRADER / "course.py")


def command(request):
    os.environ.clear()
    os.environ.update(request["env"])
    sys.argv = [PROGRAM, *request["argv"]]
    try:
        return grader.course.main(request["argv"], own_process=True)
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else int(stop.code is not None)
    except BaseException:
        traceback.print_exc()
        return 1


for line in sys.stdin:
    started = []
    for request in json.loads(line):
        out = tempfile.TemporaryFile()
        err = out if request["merge"] else tempfile.TemporaryFile()
        pid = os.fork()
        if pid == 0:
            os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
            os.dup2(out.fileno(), 1)
            os.dup2(err.fileno(), 2)
            code = command(request)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code or 0)
        started.append((pid, out, err))
    answers = []
    for pid, out, err in started:
        status = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
        texts = []
        for handle in dict.fromkeys((out, err)):  # one file when merged
            handle.seek(0)
            texts.append(handle.read().decode(errors="replace"))
        answers.append({"status": status, "stdout": texts[0], "stderr": "".join(texts[1:])})
    print(json.dumps(answers), flush=True)
os._exit(0)
"""


class CourseShell:
    """The course's commands in the course copy ``root``, run by one Python started there
    (COURSE_SHELL); a context manager (the Python ends on leaving)."""

    def __init__(self, root: Path, env: dict[str, str], timeout: float = 900) -> None:
        self.root, self.timeout = root, timeout
        self.process = subprocess.Popen(
            [sys.executable, "-c", COURSE_SHELL],
            cwd=root,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=True,  # its commands and their workers: one group, to end at once
        )

    def __enter__(self) -> CourseShell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.close()
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self._kill()

    def _kill(self) -> None:
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def run_all(
        self, *commands: tuple[str, ...], env: dict[str, str], merge: bool = False
    ) -> list[subprocess.CompletedProcess]:
        """``python -m grader.course ARGS`` for each ARGS of ``commands``, all started at once
        with ``env``; their results (``merge``: stderr into stdout, as one stream)."""
        requests = [{"argv": list(c), "env": env, "merge": merge} for c in commands]
        watchdog = threading.Timer(self.timeout, self._kill)  # the shell and every command
        watchdog.start()
        try:
            self.process.stdin.write(json.dumps(requests) + "\n")
            self.process.stdin.flush()
            answer = self.process.stdout.readline()
        finally:
            watchdog.cancel()
        assert answer, f"the course's Python in {self.root} ended (or took {self.timeout} s)"
        return [
            subprocess.CompletedProcess(
                ["python", "-m", "grader.course", *c], a["status"], a["stdout"], a["stderr"]
            )
            for c, a in zip(commands, json.loads(answer), strict=True)
        ]

    def run(self, *args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
        """``python -m grader.course ARGS`` with ``env`` (output captured)."""
        return self.run_all(args, env=env)[0]


def checked(result: subprocess.CompletedProcess, what: str) -> subprocess.CompletedProcess:
    assert result.returncode == 0, f"{what}:\n{result.stdout}\n{result.stderr}"
    return result


def grade_batch(root: Path) -> Batch:
    """Copy the course to ``root``, release, submit, autograde one at a time, feedback, grades."""
    from nbgrader.api import Gradebook

    assignments = {folder.name: plan(folder) for folder in ASSIGNMENTS}
    assert ONE in assignments, f"the batch's assignment {ONE} is not in the course"
    copy_course(root, assignments=tuple(assignments))
    env = course_env(**BATCH_SETTINGS)
    with CourseShell(root, env) as shell:
        release = checked(shell.run("release", env=env), "release")
        for a in assignments.values():
            submit_all(root, a)
        with Gradebook(f"sqlite:///{root / 'grader' / 'gradebook.db'}") as gradebook:
            gradebook.update_or_create_student(ABSENT)
        autograde = shell.run("autograde", "--jobs", "1", env=env)
        feedback = checked(shell.run("feedback", env=env), "feedback")
        grades = checked(shell.run("grades", env=env), "grades")
    return Batch(
        root=root,
        assignments=assignments,
        release=release,
        autograde=autograde,
        feedback=feedback,
        grades=grades,
        by_question=read_csv(root / "grader" / "grades-by-question.csv"),
        totals=read_csv(root / "grader" / "grades.csv"),
    )
