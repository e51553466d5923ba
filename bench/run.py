"""Benchmarks of the course: reference module vs SciPy (speed, accuracy), grading cost, book build.

    .venv/bin/python -m bench.run                  full run (minutes), writes bench/RESULTS.md
    .venv/bin/python -m bench.run --smoke -o X.md  tiny sizes (a few minutes), by hand
    options: --skip-numerics, --skip-grading, --skip-parallel, --skip-book, --skip-report,
             --submissions 1,10,50, --parallel-submissions 50, --batches 1,1000,1000000,
             --class-size 300

Prints the tables (one markdown block) and writes them, with the machine they ran on, to the
output file. No number here is checked by a test; the goals are stated beside the numbers.
Exit status 1 if grading two at a time gave other grades than one at a time. The test suite
runs ``--smoke --skip-grading --skip-parallel --skip-book`` (tests/test_bench_smoke.py: the
numerics and the class report; the grading and book tables on made-up results); the grading and
book benchmarks run with ``make bench``.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench import book_build, grading_cost, numerics, parallel_grading, report_cost

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent

# speed vs SciPy at 1e6 rotations or twists
GOALS = {"exp_so3": 1.0, "log_so3": 2.0, "exp_se3": 3.0, "log_se3": 3.0}
GOAL_BATCH = 10**6
GRADING_GOAL, GRADING_GOAL_AT = 1.5, 50  # seconds per submission vs floor, at 50 submissions
PARALLEL_GOAL, PARALLEL_AT = 1.7, 50  # speed-up of autograde --jobs 2 over --jobs 1, at 50
REPORT_GOAL, REPORT_CLASS = 60.0, 300  # seconds of `course.py report` for a class of 300


def machine() -> list[str]:
    """Lines describing the machine, the versions and the commit."""
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    versions = ", ".join(
        f"{name} {importlib.metadata.version(name)}"
        for name in ("numpy", "scipy", "mpmath", "nbgrader", "nbclient", "jupyter-book")
    )
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.splitlines()
        changed = [line[3:] for line in changed if line[3:] != "bench/RESULTS.md"]
        if changed:
            commit += " with uncommitted changes in " + ", ".join(f"`{c}`" for c in changed)
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return [
        f"- CPU: {model}, {os.cpu_count()} cores ({usable} usable by this process)",
        f"- Python {platform.python_version()} ({platform.system()} {platform.release()}), "
        + versions,
        f"- Date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, commit {commit}",
        f"- Load average (1, 5, 15 min) at the start: {load}",
    ]


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _batch(n: int) -> str:
    return f"1e{round(np.log10(n))}" if n >= 1000 and 10 ** round(np.log10(n)) == n else str(n)


def _micro(seconds: float) -> str:
    """Microseconds, four significant digits, without an exponent."""
    us = seconds * 1e6
    return f"{us:.0f}" if us >= 1000 else f"{us:.4g}"


def _goal(ratio: float, goal: float) -> str:
    return f">= {goal:.1f}: {'met' if ratio >= goal else 'NOT met'}"


def speed_table(results: list[numerics.Speed], allocation: float) -> list[str]:
    rows = []
    for r in results:
        goal = "-"
        if r.batch == GOAL_BATCH:
            goal = _goal(r.ratio, GOALS[r.function])
        rows.append(
            [
                r.function,
                _batch(r.batch),
                _micro(r.ours),
                _micro(r.scipy),
                f"{r.batch / r.ours:.3g}",
                f"{r.batch / r.scipy:.3g}",
                f"{r.ratio:.2f}",
                goal,
            ]
        )
    runs = results[0].runs
    return [
        f"**Speed** (median of {runs} runs, the two libraries timed alternately on the same "
        "random rotations, angles in [0, pi); twists: the same rotation vectors and translations "
        "with normal entries); SciPy: `Rotation.from_rotvec(w).as_matrix()`, "
        "`Rotation.from_matrix(R).as_rotvec()`, `RigidTransform.from_exp_coords(c).as_matrix()`, "
        "`RigidTransform.from_matrix(T).as_exp_coords()` (its coordinates c = (w, v) prepared "
        "untimed); speed ratio = SciPy time / solutions time",
        "",
        *table(
            [
                "function",
                "batch",
                "solutions: µs per call",
                "SciPy: µs per call",
                "solutions: elements/s",
                "SciPy: elements/s",
                "speed ratio (×)",
                "goal (× SciPy at 1e6)",
            ],
            rows,
        ),
        "",
        f"Allocating and writing once the ({_batch(results[-1].batch)}, 3, 3) output array alone "
        f"takes {_micro(allocation)} µs (median), part of every exp call above at that size.",
    ]


def accuracy_table(results: list[numerics.Accuracy]) -> list[str]:
    rows = [
        [
            r.regime,
            numerics.REGIME_ANGLES[r.regime],
            str(r.samples),
            f"{r.exp_ours:.2g}",
            f"{r.exp_scipy:.2g}",
            f"{r.log_ours:.2g}",
            f"{r.log_scipy:.2g}",
        ]
        for r in results
    ]
    return [
        "**Accuracy** against mpmath at 50 digits (random axes; at pi also the coordinate "
        "axes): exp error = max |R - R_ref| over the entries; log error = |w - w_ref| / |w_ref| "
        "for the float64 rounding of exp(w), w_ref the logarithm of its nearest rotation "
        "(up to sign at pi)",
        "",
        *table(
            [
                "regime",
                "angle",
                "samples",
                "exp_so3: solutions",
                "exp_so3: SciPy",
                "log_so3: solutions",
                "log_so3: SciPy",
            ],
            rows,
        ),
    ]


def grading_table(
    results: list[grading_cost.Autograde],
    unsandboxed: grading_cost.Autograde,
    floor: grading_cost.Floor,
    parallel: grading_cost.Parallel | None,
) -> list[str]:
    f = floor.seconds

    def row(what: str, n: int, wall: float, per: float, cores: str = "-", goal: str = "-"):
        return [what, str(n), f"{wall:.2f}", f"{per:.2f}", f"{per / f:.2f}", cores, goal]

    rows = [
        row("floor: the graded notebook run once by nbclient, kernel start included", 1, f, f),
        row("the same in the course's sandboxed kernel", 1, *[floor.sandboxed] * 2),
        row("kernel start alone (start, ready, shut down)", 1, *[floor.kernel_start] * 2),
        row(
            "floor in its own Python process (interpreter start included)",
            1,
            *[floor.one_process] * 2,
        ),
        row(
            "two such processes at once (per notebook)",
            2,
            2 * floor.two_at_once,
            floor.two_at_once,
        ),
    ]
    for r in results:
        goal = "-"
        if r.submissions == GRADING_GOAL_AT:
            ratio = r.per_submission / f
            goal = f"<= {GRADING_GOAL:.1f}: {'met' if ratio <= GRADING_GOAL else 'NOT met'}"
        rows.append(
            row(
                "`course.py autograde so3-exp-log --jobs 1` (full-mark submissions)",
                r.submissions,
                r.wall,
                r.per_submission,
                f"{r.cores_used:.2f}",
                goal,
            )
        )
    last = results[-1]
    rows.append(
        row(
            "of which nbgrader's autograde of one student (mean, as course.py times it)",
            last.submissions,
            sum(last.per_student),
            last.mean_student,
        )
    )
    rows.append(
        row(
            "`course.py autograde --jobs 1` with SO3_SANDBOX=0 (no sandbox)",
            unsandboxed.submissions,
            unsandboxed.wall,
            unsandboxed.per_submission,
            f"{unsandboxed.cores_used:.2f}",
        )
    )
    if parallel is not None:
        verdict = (
            f"{parallel.graded}/{parallel.submissions} graded full marks, {parallel.errors} errors"
        )
        rows.append(
            row(
                f"{parallel.processes} `nbgrader autograde --student=<glob>` at once, one SQLite "
                f"gradebook ({verdict})",
                parallel.submissions,
                parallel.wall,
                parallel.per_submission,
                f"{parallel.cores_used:.2f}",
            )
        )
    return [
        "**Grading cost** (the course's default configuration, as `make autograde`: SQLite "
        "gradebook, grading sandbox unless a row says otherwise; a fresh copy of the course per "
        f"row; floor and its variants: median of {floor.runs} runs); × floor = seconds per "
        "submission / floor; cores busy = CPU seconds of the command's process tree (sampled "
        "from /proc every 0.1 s, a lower bound) / wall seconds",
        "",
        *table(
            [
                "what",
                "submissions",
                "wall (s)",
                "s per submission",
                "× floor",
                "cores busy",
                "goal (× floor at 50)",
            ],
            rows,
        ),
    ]


def parallel_table(c: parallel_grading.Comparison) -> list[str]:
    one = c.runs[0]
    rows = [
        [
            f"jobs {r.jobs}",
            str(r.submissions),
            f"{r.wall:.2f}",
            f"{r.per_submission:.2f}",
            f"{sum(r.per_student) / len(r.per_student):.2f}",
            f"{r.cores_used:.2f}",
            f"{one.wall / r.wall:.2f}",
        ]
        for r in c.runs
    ]
    goal = "-"
    if one.submissions >= PARALLEL_AT:
        goal = f"{'met' if c.speedup >= PARALLEL_GOAL else 'NOT met'}"
    verdict = (
        "identical"
        if c.identical
        else "DIFFERENT (rows: jobs 1 / jobs 2):\n\n"
        + "\n".join(f"    {line}" for line in c.differing)
    )
    load = ["/".join(f"{x:.2f}" for x in loads) for loads in (c.load_before, c.load_after)]
    return [
        f"**Parallel grading** (`course.py autograde {parallel_grading.ASSIGNMENT} --jobs 1` "
        "against `--jobs 2`, in the same run: two fresh copies of the course with the same "
        f"{one.submissions} submissions, {c.mistakes} of them with a mistake (textbook log, "
        "hat transposed, exp dividing by the angle, blank), the rest right; the course's default "
        "configuration, grading sandbox on; wall = the whole command, interpreter start "
        "included; cores busy as in the grading cost; load average (1/5/15 min) "
        f"{load[0]} before, {load[1]} after)",
        "",
        *table(
            [
                "jobs",
                "submissions",
                "wall (s)",
                "s per submission",
                "s per submission, each (course.py's own timing)",
                "cores busy",
                "speed-up over jobs 1 (×)",
            ],
            rows,
        ),
        "",
        f"Speed-up of `--jobs 2`: {c.speedup:.2f}× (goal: >= {PARALLEL_GOAL:.1f}× at "
        f"{PARALLEL_AT} submissions: {goal}). `grades-by-question.csv` of the two runs: "
        f"{verdict}",
    ]


def book_table(b: book_build.BookBuild) -> list[str]:
    command = " ".join(("jupyter-book build .", *b.flags))
    what = "a two-page book (smoke run)" if b.smoke else "the book"
    status = {True: "ok", False: "FAILED"}
    return [
        f"**Book** (`{command}` on a temporary copy of the files of {what}; "
        "notebook times from jupyter-cache)",
        "",
        *table(
            ["build", "wall (s)", "result"],
            [
                [
                    f"clean build ({b.pages} notebooks executed)",
                    f"{b.clean:.1f}",
                    status[b.clean_ok],
                ],
                ["cached rebuild (nothing changed)", f"{b.cached:.1f}", status[b.cached_ok]],
                ["execution of all notebooks (sum)", f"{b.executing:.1f}", "-"],
                [f"slowest notebook: `{b.slowest}`", f"{b.slowest_seconds:.1f}", "-"],
            ],
        ),
    ]


def report_table(r: report_cost.ReportCost) -> list[str]:
    goal = "met" if r.report < REPORT_GOAL else "NOT met"
    return [
        f"**Class report** (`course.py report` on a generated gradebook of {r.students} "
        f"students, {r.questions} graded cells; generating the data took {r.generate:.1f} s, "
        "not counted)",
        "",
        *table(
            ["students", "report: s", "HTML: kB", "JSON: kB", f"goal (< {REPORT_GOAL:g} s)"],
            [
                [
                    str(r.students),
                    f"{r.report:.2f}",
                    f"{r.html_bytes / 1000:.0f}",
                    f"{r.json_bytes / 1000:.0f}",
                    goal if r.students >= REPORT_CLASS else "-",
                ]
            ],
        ),
    ]


def _ints(text: str) -> list[int]:
    try:
        values = [int(float(x)) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny sizes (a quick check)")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        help="markdown file to write (default bench/RESULTS.md; none for --smoke)",
    )
    parser.add_argument("--skip-numerics", action="store_true", help="no speed, no accuracy")
    parser.add_argument(
        "--skip-grading", action="store_true", help="no grading cost, no command cost"
    )
    parser.add_argument("--skip-parallel", action="store_true")
    parser.add_argument("--skip-book", action="store_true")
    parser.add_argument("--skip-report", action="store_true")
    parser.add_argument("--class-size", type=int, default=None, help="default 300")
    parser.add_argument("--submissions", type=_ints, default=None, help="default 1,10,50")
    parser.add_argument(
        "--parallel-submissions",
        type=int,
        default=None,
        help=f"submissions graded with --jobs 1 and --jobs 2 (default {PARALLEL_AT})",
    )
    parser.add_argument("--batches", type=_ints, default=None, help="default 1,1000,1000000")
    args = parser.parse_args(argv)
    if args.parallel_submissions is not None and args.parallel_submissions < 1:
        parser.error("--parallel-submissions takes a number of at least 1")
    smoke = args.smoke
    batches = args.batches or ([1, 10, 100] if smoke else [1, 1000, GOAL_BATCH])
    submissions = args.submissions or ([1] if smoke else [1, 10, GRADING_GOAL_AT])
    runs = 5 if smoke else 7
    samples = 10 if smoke else 300
    floor_runs = 1 if smoke else 6
    output = args.output if args.output or smoke else BENCH / "RESULTS.md"

    header = machine()
    rng = np.random.default_rng(20261214)
    started = time.perf_counter()

    def progress(what: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {what}", file=sys.stderr, flush=True)

    sections = []
    if not args.skip_numerics:
        progress(f"speed, batches {batches}")
        allocation = numerics.output_allocation(max(batches), runs)
        max_calls = 20 if smoke else 5000  # smoke: the rows and their numbers, not the speed
        sections.append(
            speed_table(numerics.speed(batches, runs, rng, max_calls=max_calls), allocation)
        )
        sections.append(
            numerics.jacobian_speed_lines(
                numerics.jacobian_speed(batches, runs, max_calls=max_calls)
            )
        )
        progress(f"accuracy, {samples} samples per regime")
        sections.append(accuracy_table(numerics.accuracy(samples, rng)))
    if not args.skip_grading:
        progress(f"grading, {submissions} submissions")
        sections.append(
            grading_table(
                **grading_cost.grading(submissions, floor_runs, parallel=2 if smoke else 10)
            )
        )
    identical = True
    if not args.skip_parallel:
        n = args.parallel_submissions or (4 if smoke else PARALLEL_AT)
        progress(f"parallel grading, {n} submissions, --jobs 1 and --jobs 2")
        comparison = parallel_grading.parallel_grading(n)
        identical = comparison.identical
        sections.append(parallel_table(comparison))
    if not args.skip_report:
        size = args.class_size or (20 if smoke else REPORT_CLASS)
        progress(f"class report, {size} students")
        sections.append(report_table(report_cost.report_cost(size)))
        sections.append(importlib.import_module("bench.similarity_cost").section(size, progress))
    if not args.skip_book:
        progress("book: clean build, cached rebuild")
        sections.append(book_table(book_build.book(smoke=smoke)))
    if not args.skip_grading:  # the command cost regrades a submission: a grading benchmark
        sections.append(importlib.import_module("bench.command_cost").section(smoke, progress))
    progress("done")

    body = []
    for section in sections:
        body += [*section, ""]
    text = "\n".join(body).rstrip() + "\n"
    print(text)
    if output is not None:
        total = time.perf_counter() - started
        command = "bench/run.py " + " ".join(argv if argv is not None else sys.argv[1:])
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        page = [
            "# Benchmark results",
            "",
            f"Written by `{command.strip()}` ({total:.0f} s). Machine:",
            "",
            *header,
            f"- Load average (1, 5, 15 min) at the end: {load}",
            "",
            text,
        ]
        output.write_text("\n".join(page))
        print(f"written to {output}", file=sys.stderr)
    if not identical:
        print("autograde --jobs 2 gave other grades than --jobs 1", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
