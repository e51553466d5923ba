"""The symbolic derivation notebooks in notebooks/derivations/ (MyST Markdown notebooks).

The notebooks are the derivation entries of ``_toc.yml`` (tests/book_toc.py); each is checked
for its form. The book build executes each notebook top to bottom in a fresh ``python3`` kernel
(cwd = the notebook folder); every claim in it ends in an ``assert``, so a false claim is a failed
cell. The mutation tests show that this is so: for each notebook with an entry in ``MUTATIONS``,
they change one asserted claim into a false one and check that execution then stops with an
``AssertionError`` in exactly that cell, every cell before it having run clean. They run the
cells up to the false claim in one ``python3`` kernel per test process (cwd = the notebook
folder), its namespace emptied (``%reset -f``) before each notebook: the imports are paid once.
"""

from __future__ import annotations

import ast
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jupytext
import nbformat
import pytest
from jupyter_client.blocking import BlockingKernelClient
from jupyter_client.manager import KernelManager

from tests.book_toc import DERIVATION_FOLDER, read_toc, source_files

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / DERIVATION_FOLDER
# The notebooks are those of _toc.yml (tests/book_toc.py), in its order: every test below takes
# each of them, and a notebook file missing from _toc.yml fails the first test.
NOTEBOOKS = [f"{name}.md" for name in read_toc(ROOT).derivations]
CELL_TIMEOUT = 60  # seconds, per cell
NOTEBOOK_TIMEOUT = 120  # seconds, per notebook (pytest-timeout), wide for a loaded machine

# A false claim of a notebook: (cell tag, text in that cell, replacement, what it claims). This
# is data of the notebook, optional: a notebook without one is still checked by the other tests
# (and by tests/test_book.py, which checks its execution by the book build).
MUTATIONS = {
    "01-hat-map-and-lemma.md": (
        "lemma-square",
        "a * a.T - a_norm2 * sp.eye(3)",
        "a * a.T + a_norm2 * sp.eye(3)",
        "Lemma with the wrong sign: [a]x^2 = a a^T + |a|^2 I",
    ),
    "02-w-power-pattern.md": (
        "pattern",
        "(-1) ** (k + 1) * W**2",
        "(-1) ** k * W**2",
        "wrong sign of the even powers: W^(2k) = (-1)^k W^2",
    ),
    "03-rodrigues-from-series.md": (
        "taylor",
        "sp.series(sp.sin(tau), tau, 0, 25)",
        "sp.series(sp.sinh(tau), tau, 0, 25)",
        "the W coefficient is the Taylor polynomial of sinh (agrees up to tau^2 only)",
    ),
    "04-exp-is-a-rotation.md": (
        "expanded-forms",
        "w2 * w3 * v + w1 * s, 1 - v",
        "w2 * w3 * v + w3 * s, 1 - v",
        "the misprinted entry (3,2) of the first expanded form, read with omega_3",
    ),
    "05-logarithm.md": (
        "trace-skew",
        "R - R.T - 2 * s * W",
        "R - R.T - s * W",
        "skew part without the factor 2: R - R^T = s_tau W",
    ),
    "06-small-angle-series.md": (
        "series",
        "sp.Rational(7, 720)",
        "sp.Rational(7, 360)",
        "wrong tau^4 coefficient of tau / (2 sin tau)",
    ),
    "07-twist-exponential.md": (
        "twist-powers",
        "Xi4 + tau2 * Xi2",
        "Xi4 - tau2 * Xi2",
        "wrong sign of the fourth power: xi^4 = +tau^2 xi^2",
    ),
    "08-se3-logarithm.md": (
        "angle-pi",
        "v + w_pi.cross(p) - R_pi * v",
        "-v - R_pi * v",
        "at tau = pi the second twist is (-v, -w)",
    ),
    "09-jacobians-adjoint.md": (
        "jl-r-jr",
        "V_of(+1) - R * V_of(-1)",
        "V_of(+1) - R.T * V_of(-1)",
        "J_l = R^T J_r instead of R J_r",
    ),
    "10-se2.md": (
        "se2-log",
        "[[half, theta / 2], [-theta / 2, half]]",
        "[[half, -theta / 2], [theta / 2, half]]",
        "the off-diagonal entries of V_2^-1 with the wrong sign",
    ),
    "11-se3-calculus.md": (
        "adjoint-product",
        "skew(K * q + d * p)",
        "skew(K * q - d * p)",
        "Ad_{T1 T2} built with the translation R1 p2 - p1",
    ),
}


def read_notebook(name: str) -> nbformat.NotebookNode:
    """The committed MyST notebook ``name`` as a notebook, validated against the nbformat schema."""
    path = NOTEBOOK_DIR / name
    assert path.is_file(), f"_toc.yml lists {DERIVATION_FOLDER}/{path.stem}, but there is no {name}"
    nb = jupytext.read(path, fmt="md:myst")
    nbformat.validate(nb)
    return nb


@pytest.fixture(scope="module")
def kernel() -> Iterator[BlockingKernelClient]:
    """A python3 kernel in the notebook folder, for the mutation tests of this process."""
    manager = KernelManager(kernel_name="python3")
    # OpenBLAS on one thread, as in the book build (Makefile): small products wake no thread pool
    manager.start_kernel(cwd=str(NOTEBOOK_DIR), env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    client = manager.client()
    client.start_channels()
    try:
        client.wait_for_ready(timeout=CELL_TIMEOUT)
        yield client
    finally:
        client.stop_channels()
        manager.shutdown_kernel(now=True)


def run_cell(kernel: BlockingKernelClient, source: str) -> dict[str, Any]:
    """Execute ``source`` in ``kernel``; the content of its reply (``status``, ``ename``, ...)."""
    reply = kernel.execute_interactive(
        source, timeout=CELL_TIMEOUT, allow_stdin=False, output_hook=lambda _msg: None
    )
    return reply["content"]


def cell_tag(cell: nbformat.NotebookNode) -> str | None:
    """The name of a code cell: its first tag (the formula catalogue and MUTATIONS use it)."""
    tags = cell.metadata.get("tags", [])
    return tags[0] if tags else None


def cell_by_tag(nb: nbformat.NotebookNode, tag: str) -> nbformat.NotebookNode:
    """The one code cell of ``nb`` named ``tag``."""
    cells = [cell for cell in nb.cells if cell.cell_type == "code" and cell_tag(cell) == tag]
    assert len(cells) == 1, f"expected one code cell named {tag!r}, found {len(cells)}"
    return cells[0]


def test_folder_holds_exactly_the_notebooks_of_the_toc() -> None:
    assert len(NOTEBOOKS) >= 5, NOTEBOOKS  # _toc.yml was read
    in_folder = [f"{name}.md" for name in source_files(ROOT, DERIVATION_FOLDER)]
    unlisted = sorted(set(in_folder) - set(NOTEBOOKS))
    assert not unlisted, f"not in _toc.yml (the book leaves them out): {unlisted}"
    missing = sorted(set(NOTEBOOKS) - set(in_folder))
    assert not missing, f"in _toc.yml, but not in {DERIVATION_FOLDER}/: {missing}"
    assert list(NOTEBOOK_DIR.glob("*.ipynb")) == [], "the notebooks are kept as MyST Markdown"
    stale = sorted(set(MUTATIONS) - set(NOTEBOOKS))
    assert not stale, f"MUTATIONS names notebooks that are not in _toc.yml: {stale}"
    assert MUTATIONS, "no notebook has a false claim to test"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_well_formed(name: str) -> None:
    nb = read_notebook(name)
    assert nb.metadata.kernelspec.name == "python3"
    assert nb.metadata.jupytext.text_representation.format_name == "myst"
    code_cells = [cell for cell in nb.cells if cell.cell_type == "code"]
    names = [cell_tag(cell) for cell in code_cells]
    assert None not in names, "every code cell is named by its first tag"
    assert len(set(names)) == len(names), f"code cell names repeat: {names}"

    first = nb.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# ")
    titles = [
        line
        for cell in nb.cells
        if cell.cell_type == "markdown"
        for line in cell.source.splitlines()
        if line.startswith("# ")
    ]
    assert titles == [first.source.splitlines()[0]], f"expected a single '# Title', got {titles}"

    for cell in code_cells:
        for node in ast.walk(ast.parse(cell.source)):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            assert all(m.split(".")[0] != "solutions" for m in modules), cell_tag(cell)
        assert "solutions" not in cell.source and "sys.path" not in cell.source, cell_tag(cell)


@pytest.mark.timeout(NOTEBOOK_TIMEOUT)
@pytest.mark.parametrize("name", [name for name in NOTEBOOKS if name in MUTATIONS])
def test_false_claim_fails_execution(name: str, kernel: BlockingKernelClient) -> None:
    """The notebook runs clean up to the false claim, and stops there with AssertionError.

    The true notebooks themselves are executed once per run, by the book build (`make book`,
    which fails on any error); tests/test_book.py checks the executed copies.
    """
    tag, old, new, _claim = MUTATIONS[name]
    nb = read_notebook(name)
    cell = cell_by_tag(nb, tag)
    assert cell.source.count(old) == 1, f"{old!r} must occur once in cell {tag!r}"
    cell.source = cell.source.replace(old, new)
    code = [c for c in nb.cells if c.cell_type == "code"]
    before = code[: code.index(cell)]  # the cells after the false claim never run

    assert run_cell(kernel, "%reset -f")["status"] == "ok"  # the previous notebook's names go
    for earlier in before:
        reply = run_cell(kernel, earlier.source)
        assert reply["status"] == "ok", (cell_tag(earlier), reply.get("ename"), reply.get("evalue"))
    reply = run_cell(kernel, cell.source)
    assert reply["status"] == "error", f"the false claim in {tag!r} passed"
    assert reply["ename"] == "AssertionError", (reply["ename"], reply["evalue"])
