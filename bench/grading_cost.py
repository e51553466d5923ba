"""Cost of grading: ``grader/course.py autograde`` on N submissions against the floor.

The real pipeline on a temporary copy of the course: ``course.py release``, N submissions made
from the released notebook with the source notebook's answers typed in (solution delimiters
removed), then ``course.py autograde so3-exp-log``, timed from the outside (interpreter start
included). The floor is the same (autograded) notebook executed once by nbclient, kernel start
included. CPU seconds of the autograde process and its children over its wall time tell how many
cores it keeps busy.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import nbformat
from jupyter_client.manager import KernelManager, start_new_kernel
from jupyter_core.paths import jupyter_runtime_dir
from nbclient import NotebookClient
from nbgrader.api import Gradebook

from grader.catalogue import Assignment
from grader.course import SETTINGS, load_config
from grader.kernel.grading import INPUTS_FILE

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
KERNEL = "python3"
SANDBOX_KERNEL = "grader-sandbox"  # grader/sandbox/kernels/grader-sandbox
CELL_TIMEOUT = 60
COURSE_ID = load_config().CourseDirectory.course_id  # grader/nbgrader_config.py


def _env(sandbox: bool | None = None) -> dict[str, str]:
    """The environment of the grading commands: the course's default configuration (SQLite
    gradebook in the copy; the sandbox as configured, or SO3_SANDBOX=1/0), Python warnings off,
    this interpreter's scripts (nbgrader, alembic) first on the PATH."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for name in SETTINGS:  # the course's defaults
        env.pop(name, None)
    if sandbox is not None:
        env["SO3_SANDBOX"] = "1" if sandbox else "0"
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def _course_py(course: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "grader.course", *args],
        cwd=course,
        capture_output=True,
        text=True,
        env=_env(),
        timeout=3600,
    )


def copy_course(dest: Path) -> Path:
    """The grading part of the course: grader/ without generated files, the exercise source and
    solutions/ (the grader computes the expected values with it)."""
    generated = {"release", "submitted", "autograded", "feedback", "solution", "__pycache__"}
    shutil.copytree(
        ROOT / "grader",
        dest / "grader",
        ignore=lambda folder, names: [
            n for n in names if n in generated or n.endswith((".db", ".csv"))
        ],
    )
    shutil.copytree(ROOT / "notebooks" / ASSIGNMENT, dest / "notebooks" / ASSIGNMENT)
    shutil.copytree(
        ROOT / "solutions", dest / "solutions", ignore=shutil.ignore_patterns("__pycache__")
    )
    return dest


def student_answers(source: nbformat.NotebookNode) -> dict[str, str]:
    """The source notebook's answer cells without the solution delimiters: what a student types."""
    return {
        cell.id: "\n".join(line for line in cell.source.splitlines() if "### " not in line)
        for cell in source.cells
        if cell.metadata.get("nbgrader", {}).get("solution")
    }


def make_submissions(course: Path, students: list[str]) -> None:
    """One submission per student: the released notebook with every answer filled in."""
    released = course / "grader" / "release" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    source = nbformat.read(course / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = student_answers(source)
    for student in students:
        nb = nbformat.read(released, as_version=4)
        filled = 0
        for cell in nb.cells:
            if cell.id in answers:
                cell.source = answers[cell.id]
                filled += 1
        if filled != len(answers):
            raise RuntimeError(f"released notebook has {filled} of {len(answers)} answer cells")
        folder = course / "grader" / "submitted" / student / ASSIGNMENT
        folder.mkdir(parents=True)
        nbformat.write(nb, folder / f"{NOTEBOOK}.ipynb")


def released_course(dest: Path) -> Path:
    """A copy of the course with the assignment released (``course.py release``)."""
    course = copy_course(dest)
    release = _course_py(course, "release", ASSIGNMENT)
    if release.returncode != 0:
        raise RuntimeError(f"release failed:\n{release.stdout}\n{release.stderr}")
    return course


class TimedGrading:
    """What a timed grading command gives per submission; its dataclasses have ``submissions``,
    ``wall`` (seconds, the whole command), ``cpu`` (seconds of its process tree) and
    ``per_student`` (seconds per submission, as course.py prints them)."""

    submissions: int
    wall: float
    cpu: float
    per_student: list[float]

    @property
    def per_submission(self) -> float:
        return self.wall / self.submissions

    @property
    def cores_used(self) -> float:
        return self.cpu / self.wall

    @property
    def mean_student(self) -> float:
        """Mean seconds of nbgrader's autograde of one student (course.py's own timing)."""
        return statistics.fmean(self.per_student)


@dataclass
class Autograde(TimedGrading):
    submissions: int
    wall: float  # seconds, whole command
    cpu: float  # user + system seconds of the command and its children
    graded: int  # submissions graded with full marks
    per_student: list[float]  # seconds per student, as course.py prints them
    sandbox: bool | None  # None: the course's default configuration


CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def _process_table() -> dict[tuple[int, int], tuple[int, float]]:
    """``{(pid, start time): (parent pid, CPU seconds)}`` of every process, from /proc."""
    table = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # fields 3 ... of proc(5)
        ppid, utime, stime, started = int(fields[1]), int(fields[11]), int(fields[12]), fields[19]
        table[(int(entry.name), int(started))] = (ppid, (utime + stime) / CLOCK_TICKS)
    return table


def _run_monitored(
    commands: list[list[str]], cwd: Path, env: dict[str, str]
) -> tuple[float, float, list[subprocess.CompletedProcess]]:
    """Run the commands at once; wall seconds, CPU seconds of their process trees, results.

    The CPU time is sampled from /proc every 0.1 s over every descendant (the sandboxed kernels
    included, which ``getrusage`` does not see), so it is a lower bound: the last 0.1 s of each
    process may be missed.
    """
    start = time.perf_counter()
    procs = [
        subprocess.Popen(
            command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for command in commands
    ]
    seen: dict[tuple[int, int], float] = {}
    outputs: list[tuple[str, str]] = [("", "")] * len(procs)

    def read(k: int) -> None:
        outputs[k] = procs[k].communicate()

    readers = [threading.Thread(target=read, args=(k,)) for k in range(len(procs))]
    for reader in readers:
        reader.start()
    roots = {p.pid for p in procs}
    while any(reader.is_alive() for reader in readers):
        table = _process_table()
        parent = {pid: ppid for (pid, _), (ppid, _) in table.items()}
        for (pid, started), (_, cpu) in table.items():
            ancestor, hops = pid, 0
            while ancestor not in roots and ancestor > 1 and hops < 64:
                ancestor, hops = parent.get(ancestor, 0), hops + 1
            if ancestor in roots:
                seen[(pid, started)] = max(cpu, seen.get((pid, started), 0.0))
        time.sleep(0.1)
    wall = time.perf_counter() - start
    for reader in readers:
        reader.join()
    results = [
        subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
        for proc, (out, err) in zip(procs, outputs, strict=True)
    ]
    return wall, sum(seen.values()), results


def autograde(n: int, workdir: Path, sandbox: bool | None = None) -> tuple[Autograde, Path]:
    """Release, ``n`` submissions, timed ``course.py autograde --jobs 1`` (one submission at a
    time, against the floor of one notebook; ``parallel_grading`` measures ``--jobs 2``);
    returns also the course copy.

    ``sandbox``: None for the course's default, else SO3_SANDBOX=1 or 0."""
    course = released_course(workdir / f"course-{n}-{sandbox}")
    make_submissions(course, [f"student{i:03d}" for i in range(1, n + 1)])
    wall, cpu, (result,) = _run_monitored(
        [[sys.executable, "-m", "grader.course", "autograde", ASSIGNMENT, "--jobs", "1"]],
        course,
        _env(sandbox),
    )
    lines = re.findall(
        r"^\[\d+/\d+\] \S+: graded, ([\d.]+)/([\d.]+) points \(([\d.]+) s\)$",
        result.stdout,
        re.M,
    )
    full = sum(1 for score, top, _ in lines if float(score) == float(top) > 0)
    if result.returncode != 0 or full != n:
        raise RuntimeError(
            f"autograde of {n} full-mark submissions graded {full} with full marks:\n"
            f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
        )
    return Autograde(n, wall, cpu, full, [float(s) for *_, s in lines], sandbox), course


def _execute(path: Path) -> float:
    """Seconds to execute the notebook at ``path`` with nbclient, kernel start included."""
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name=KERNEL,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute(stderr=subprocess.DEVNULL)  # the kernel's banner warnings
    return time.perf_counter() - start


def _execute_sandboxed(path: Path, course: Path) -> float:
    """``_execute`` in the course's sandboxed kernel (the spec and transport its config sets)."""
    nb = nbformat.read(path, as_version=4)
    saved = os.environ.get("JUPYTER_PATH")
    os.environ["JUPYTER_PATH"] = os.pathsep.join(
        filter(None, [str(course / "grader" / "sandbox"), saved])
    )
    runtime = Path(jupyter_runtime_dir())
    runtime.mkdir(mode=0o700, parents=True, exist_ok=True)
    try:
        start = time.perf_counter()
        manager = KernelManager(
            kernel_name=SANDBOX_KERNEL,
            transport="ipc",
            ip=str(runtime / f"bench-sandbox-{os.getpid()}"),
        )
        client = NotebookClient(
            nb, km=manager, timeout=CELL_TIMEOUT, resources={"metadata": {"path": str(path.parent)}}
        )
        client.execute(stderr=subprocess.DEVNULL)
        return time.perf_counter() - start
    finally:
        if saved is None:
            os.environ.pop("JUPYTER_PATH", None)
        else:
            os.environ["JUPYTER_PATH"] = saved


def _kernel_start() -> float:
    """Seconds from nothing to a kernel that answers (start, wait until ready), then shut down."""
    start = time.perf_counter()
    manager, client = start_new_kernel(
        kernel_name=KERNEL, startup_timeout=120, stderr=subprocess.DEVNULL
    )
    seconds = time.perf_counter() - start
    client.stop_channels()
    manager.shutdown_kernel(now=True)
    return seconds


@dataclass
class Floor:
    seconds: float  # median, one notebook, kernel start included
    sandboxed: float  # median, the same in the course's sandboxed kernel
    kernel_start: float  # median
    runs: int
    one_process: float  # seconds, one execution in its own process (interpreter start included)
    two_at_once: float  # seconds per notebook when two such processes run at the same time


def _execute_in_subprocess(path: Path) -> subprocess.Popen:
    code = (
        "import sys, nbformat; from nbclient import NotebookClient; "
        "nb = nbformat.read(sys.argv[1], as_version=4); "
        f"NotebookClient(nb, timeout={CELL_TIMEOUT}, kernel_name={KERNEL!r}, "
        "resources={'metadata': {'path': sys.argv[2]}}).execute()"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code, str(path), str(path.parent)],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def floor_samples(course: Path, runs: int) -> dict[str, list[float]]:
    """Timings of the floor and its variants, ``runs`` of each, on the first autograded
    notebook of ``course``."""
    graded = sorted((course / "grader" / "autograded").glob(f"*/{ASSIGNMENT}/{NOTEBOOK}.ipynb"))
    if not graded:
        raise RuntimeError("no autograded notebook to execute")
    samples: dict[str, list[float]] = {k: [] for k in ("plain", "sandboxed", "kernel", "1", "2")}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{NOTEBOOK}.ipynb"
        shutil.copy(graded[0], path)
        # what grading puts beside the notebook: the test helpers and the graded tests' inputs
        shutil.copy(graded[0].parent / "grading.py", Path(tmp) / "grading.py")
        assignment = Assignment.load(course / "notebooks" / ASSIGNMENT)
        assignment.write_inputs(Path(tmp) / INPUTS_FILE)
        _execute(path)  # warm-up: file caches, bytecode
        for _ in range(runs):
            samples["plain"].append(_execute(path))
            samples["sandboxed"].append(_execute_sandboxed(path, course))
            samples["kernel"].append(_kernel_start())
            # One execution in its own process, then two at once (interpreter start included).
            for count in (1, 2):
                start = time.perf_counter()
                procs = [_execute_in_subprocess(path) for _ in range(count)]
                codes = [p.wait(timeout=600) for p in procs]
                samples[str(count)].append((time.perf_counter() - start) / count)
                if any(codes):
                    raise RuntimeError(f"execution in a subprocess failed with exit codes {codes}")
    return samples


def floor(samples: dict[str, list[float]]) -> Floor:
    """Medians of the samples."""
    m = {k: statistics.median(v) for k, v in samples.items()}
    return Floor(m["plain"], m["sandboxed"], m["kernel"], len(samples["plain"]), m["1"], m["2"])


@dataclass
class Parallel:
    submissions: int
    processes: int
    wall: float
    cpu: float
    graded: int  # full-mark submissions in the gradebook afterwards
    errors: int  # processes that failed, plus "database is locked" messages

    @property
    def per_submission(self) -> float:
        return self.wall / self.submissions

    @property
    def cores_used(self) -> float:
        return self.cpu / self.wall


def parallel_autograde(n: int, processes: int, workdir: Path) -> Parallel:
    """``processes`` runs of ``nbgrader autograde`` at once, each on its own share of ``n``
    submissions (``--student`` glob), on one SQLite gradebook: does it speed up, is it safe?"""
    course = released_course(workdir / f"parallel-{n}")
    groups = [[f"w{k}-{i:03d}" for i in range(k, n, processes)] for k in range(processes)]
    make_submissions(course, [s for group in groups for s in group])
    nbgrader = str(Path(sys.executable).parent / "nbgrader")
    wall, cpu, results = _run_monitored(
        [
            [nbgrader, "autograde", ASSIGNMENT, f"--student=w{k}-*", "--force"]
            for k in range(processes)
        ],
        course / "grader",
        {**_env(), "PYTHONPATH": str(course)},  # the copy's grader package, for its config
    )
    errors = sum(r.returncode != 0 for r in results)
    errors += sum((r.stdout + r.stderr).count("database is locked") for r in results)
    # Read from the gradebook with nbgrader's API: `course.py grades` counts a submission as
    # graded only when its own autograde recorded it, which plain nbgrader does not.
    graded = 0
    with Gradebook(f"sqlite:///{course / 'grader' / 'gradebook.db'}", COURSE_ID) as gb:
        for submission in gb.assignment_submissions(ASSIGNMENT):
            graded += submission.max_score > 0 and submission.score == submission.max_score
    return Parallel(n, processes, wall, cpu, graded, errors)


def grading(sizes: list[int], floor_runs: int, parallel: int) -> dict:
    """Autograde at each size (default configuration) and at the largest without the sandbox,
    two nbgrader processes at once on ``parallel`` submissions (0: not run), and the floor,
    whose runs are split between before and after the batches (the load of a shared machine
    changes)."""
    with tempfile.TemporaryDirectory(prefix="bench-grading-") as tmp:
        results = []
        first_course = None
        samples: dict[str, list[float]] = {}
        for n in sizes:
            result, course = autograde(n, Path(tmp))
            results.append(result)
            if first_course is None:  # half of the floor runs before the batches, half after
                first_course = course
                samples = floor_samples(course, (floor_runs + 1) // 2)
        unsandboxed, _ = autograde(max(sizes), Path(tmp), sandbox=False)
        both = parallel_autograde(parallel, 2, Path(tmp)) if parallel else None
        for key, values in floor_samples(first_course, floor_runs // 2).items():
            samples[key] += values
        return {
            "results": results,
            "unsandboxed": unsandboxed,
            "floor": floor(samples),
            "parallel": both,
        }
