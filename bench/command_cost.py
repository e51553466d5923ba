"""A command's own cost: regrading one submission, and the import time of each command.

On a temporary copy of the course (``grading_cost.copy_course``, from this repository or from
another checkout given as ``source``): ``course.py release``, a class of ``class_size``
submissions (every answer filled in), then, timed from the outside (interpreter start
included), ``course.py autograde so3-exp-log --student <one> --jobs 1 --regrade``. The grading
itself is the time the command prints for the submission (the worker's, from the job handed
over to its answer; it includes what is left of the worker's own start, which runs beside the
grading process's from the first line); the rest is what the command costs around it: imports,
the gradebook backup, the states of the class, the autograde report. Then
``python -X importtime -c 'import <module>'`` for each command module gives the cumulative
import time of that module alone.

    .venv/bin/python -m bench.command_cost [--class-size N] [--before CHECKOUT]

``--before`` measures an older checkout (say, ``git archive <commit> | tar -x -C DIR``) in the
same run, for a before/after table.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench import grading_cost
from bench.grading_cost import ASSIGNMENT, _env

ROOT = Path(__file__).resolve().parents[1]
# The modules a command imports (those that exist in the checkout measured).
MODULES = (
    "grader.course",
    "grader.commands.release",
    "grader.commands.publish",
    "grader.commands.collect",
    "grader.commands.autograde",
    "grader.commands.feedback",
    "grader.commands.return_feedback",
    "grader.commands.grades",
    "grader.commands.report",
    "grader.commands.status",
    "grader.autograde",
)
SMOKE_MODULES = ("grader.course", "grader.commands.autograde")
GOAL_SECONDS = 3.0  # the command's own cost beyond the grading


@dataclass
class CommandCost:
    """One checkout's regrading of one submission and its import times."""

    label: str
    class_size: int
    total: float  # seconds of the whole command, from the outside
    grading: float  # seconds the command reports for the submission
    imports: dict[str, float] = field(default_factory=dict)  # module -> seconds

    @property
    def own(self) -> float:
        """What the command costs beyond the grading."""
        return self.total - self.grading


def _copy(source: Path, dest: Path) -> Path:
    """The grading part of the checkout ``source`` in ``dest`` (grading_cost.copy_course)."""
    previous = grading_cost.ROOT
    grading_cost.ROOT = source
    try:
        return grading_cost.copy_course(dest)
    finally:
        grading_cost.ROOT = previous


def _run(course: Path, *args: str) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, *args], cwd=course, capture_output=True, text=True, env=_env(), timeout=900
    )
    return time.perf_counter() - start, result


def import_seconds(course: Path, module: str) -> float | None:
    """Cumulative import time of ``module`` alone (``python -X importtime``), None if the
    checkout has no such module."""
    path = course.joinpath(*module.split("."))
    if not (path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()):
        return None  # (an editable install would find it in this checkout instead)
    _, result = _run(course, "-X", "importtime", "-c", f"import {module}")
    if result.returncode != 0:
        return None
    for line in reversed(result.stderr.splitlines()):
        parts = [p.strip() for p in line.split("|")]
        if len(parts) == 3 and parts[2] == module:
            return int(parts[1]) / 1e6
    return None


def command_cost(
    source: Path, label: str, class_size: int, modules: tuple[str, ...], workdir: Path
) -> CommandCost:
    """Release a copy of ``source``, submit a class, time regrading one submission."""
    course = _copy(source, workdir / label)
    seconds, result = _run(course, "-m", "grader.course", "release", ASSIGNMENT)
    if result.returncode != 0:
        raise RuntimeError(f"release failed:\n{result.stdout}\n{result.stderr}")
    students = [f"student{i:03d}" for i in range(1, class_size + 1)]
    grading_cost.make_submissions(course, students)
    one = students[0]
    args = ("-m", "grader.course", "autograde", ASSIGNMENT, "--student", one, "--jobs", "1")
    total, result = _run(course, *args, "--regrade")
    found = re.search(rf"^\[1/1\] {one}: graded, [\d.]+/[\d.]+ points \(([\d.]+) s\)$",
                      result.stdout, re.M)  # fmt: skip
    if result.returncode != 0 or found is None:
        raise RuntimeError(f"autograde failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    imports = {}
    for module in modules:
        taken = import_seconds(course, module)
        if taken is not None:
            imports[module] = taken
    return CommandCost(label, class_size, total, float(found.group(1)), imports)


def measure(
    class_size: int,
    before: Path | None = None,
    smoke: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[CommandCost]:
    """This checkout's cost (and, with ``before``, that checkout's first)."""
    modules = SMOKE_MODULES if smoke else MODULES
    sources = ([("before", before)] if before is not None else []) + [("now", ROOT)]
    found = []
    with tempfile.TemporaryDirectory(prefix="bench-command-") as tmp:
        for label, source in sources:
            if progress is not None:
                progress(f"command cost ({label}): regrading 1 of {class_size} submissions")
            found.append(command_cost(source, label, class_size, modules, Path(tmp)))
            shutil.rmtree(Path(tmp) / label, ignore_errors=True)
    return found


def table(results: list[CommandCost]) -> list[str]:
    """The markdown section: one row per checkout, then the import time of each module."""
    labels = [r.label for r in results]
    rows = []
    for r in results:
        goal = "met" if r.own <= GOAL_SECONDS else "NOT met"
        rows.append(
            f"| {r.label} | {r.class_size} | {r.total:.1f} | {r.grading:.1f} | {r.own:.1f} "
            f"| {goal} |"
        )
    modules = [m for m in MODULES if any(m in r.imports for r in results)]
    imports = []
    for module in modules:
        cells = [f"{r.imports[module]:.2f}" if module in r.imports else "-" for r in results]
        imports.append(f"| `{module}` | " + " | ".join(cells) + " |")
    return [
        f"**A command's own cost** (`course.py autograde {ASSIGNMENT} --student <one> --jobs 1 "
        "--regrade` in a class of submissions, timed from the outside; grading: the seconds it "
        "prints for the submission)",
        "",
        "| checkout | class | command: s | grading: s | beyond the grading: s "
        f"| goal (<= {GOAL_SECONDS:g} s) |",
        "| --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
        "Import time of each module alone (`python -X importtime`, cumulative, s):",
        "",
        "| module | " + " | ".join(labels) + " |",
        "| --- | " + " | ".join("---" for _ in labels) + " |",
        *imports,
    ]


def section(smoke: bool, progress: Callable[[str], None] | None = None) -> list[str]:
    """The section of bench/run.py: a class of 1 (smoke) or 30."""
    return table(measure(1 if smoke else 30, smoke=smoke, progress=progress))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--class-size", type=int, default=30)
    parser.add_argument("--before", type=Path, default=None, help="another checkout to measure")
    parser.add_argument("--smoke", action="store_true", help="two modules only")
    args = parser.parse_args(argv)
    if args.class_size < 1:
        parser.error("--class-size takes a number of at least 1")

    def progress(what: str) -> None:
        print(what, file=sys.stderr, flush=True)

    print("\n".join(table(measure(args.class_size, args.before, args.smoke, progress))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
