"""Cost of the similar-submissions check (``grader/similarity.py``) for a class of n students.

The class is made from an assignment's own code: each student's answer cells are drawn at
random, per cell, from the source notebook's solution and the known mistakes' answers
(``mistakes.toml``), and every bound name is renamed per student, so the code differs in text
but mostly not in tokens: nearly every pair shares fingerprints and goes through copydetect's
full comparison (the costly case, far more alike than a real class). Timed on the clock in
this process, from the answer cells to the list of pairs.
"""

from __future__ import annotations

import copy
import re
import time
import tomllib
from pathlib import Path

import nbformat
import numpy as np

from grader.catalogue import Assignment
from grader.selfcheck import answer_cells
from grader.similarity import Answers, similar

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "so3-exp-log"
GOAL = 60.0  # seconds for a class of 300 on two cores
CLASS = 300


def make_class(n: int, seed: int = 20261221) -> tuple[list[Answers], dict[str, str]]:
    """n students' answer cells and the released skeleton of the assignment."""
    from nbgrader.preprocessors import ClearSolutions

    folder = ROOT / "notebooks" / ASSIGNMENT
    nb = nbformat.read(folder / f"{Assignment.load(folder).notebook}.ipynb", as_version=4)
    released, _ = ClearSolutions().preprocess(copy.deepcopy(nb), {})
    skeleton = {
        c.id: c.source for c in released.cells if c.metadata.get("nbgrader", {}).get("solution")
    }
    choices = {cell: [code] for cell, code in answer_cells(nb).items()}
    for mistake in tomllib.loads((folder / "mistakes.toml").read_text())["mistake"]:
        for cell, code in mistake["answers"].items():
            choices[cell].append(code)
    rng = np.random.default_rng(seed)
    students = []
    for i in range(n):
        cells = {}
        for cell, options in choices.items():
            code = options[rng.integers(len(options))]
            cells[cell] = re.sub(r"\b(tau|W|w|R|a|s|c)\b", lambda m, i=i: f"{m[1]}_{i}", code)
        students.append(Answers(f"student{i:03d}", cells))
    return students, skeleton


def section(n: int, progress=print) -> list[str]:
    """The benchmark's table rows for a class of n."""
    progress(f"similar submissions, {n} students")
    students, skeleton = make_class(n)
    started = time.perf_counter()
    pairs = similar(ASSIGNMENT, students, skeleton)
    seconds = time.perf_counter() - started
    goal = ("met" if seconds < GOAL else "NOT met") if n >= CLASS else "-"
    return [
        f"**Similar submissions** (`grader/similarity.py` on {n} generated submissions of "
        f"{ASSIGNMENT}, nearly all alike: {n * (n - 1) // 2} pairs, {len(pairs)} reported)",
        "",
        f"| students | seconds | goal (< {GOAL:g} s for {CLASS}) |",
        "| --- | --- | --- |",
        f"| {n} | {seconds:.1f} | {goal} |",
    ]


if __name__ == "__main__":
    print("\n".join(section(CLASS)))
