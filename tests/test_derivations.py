"""The symbolic derivation notebooks in notebooks/derivations/.

Each notebook is executed top to bottom in a fresh ``python3`` kernel (cwd = the notebook
folder); every claim in it ends in an ``assert``, so a false claim is a failed cell. The
mutation tests show that this is so: they change one asserted claim into a false one and
check that execution then stops with an ``AssertionError`` in exactly that cell.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks" / "derivations"
NOTEBOOKS = [
    "01-hat-map-and-lemma.ipynb",
    "02-w-power-pattern.ipynb",
    "03-rodrigues-from-series.ipynb",
    "04-exp-is-a-rotation.ipynb",
    "05-logarithm.ipynb",
    "06-small-angle-series.ipynb",
]
CELL_TIMEOUT = 60  # seconds, per cell
NOTEBOOK_TIMEOUT = 60  # seconds, per notebook (pytest-timeout): each must run in under a minute

# One false claim per notebook: (cell id, text in that cell, replacement, what it claims).
MUTATIONS = {
    "01-hat-map-and-lemma.ipynb": (
        "lemma-square",
        "a * a.T - a_norm2 * sp.eye(3)",
        "a * a.T + a_norm2 * sp.eye(3)",
        "Lemma with the wrong sign: [a]x^2 = a a^T + |a|^2 I",
    ),
    "02-w-power-pattern.ipynb": (
        "pattern",
        "(-1) ** (k + 1) * W**2",
        "(-1) ** k * W**2",
        "wrong sign of the even powers: W^(2k) = (-1)^k W^2",
    ),
    "03-rodrigues-from-series.ipynb": (
        "taylor",
        "sp.series(sp.sin(tau), tau, 0, N + 1)",
        "sp.series(sp.sinh(tau), tau, 0, N + 1)",
        "the W coefficient is the Taylor polynomial of sinh (agrees up to tau^2 only)",
    ),
    "04-exp-is-a-rotation.ipynb": (
        "expanded-forms",
        "w2 * w3 * v + w1 * s, 1 - v",
        "w2 * w3 * v + w3 * s, 1 - v",
        "the misprinted entry (3,2) of the first expanded form, read with omega_3",
    ),
    "05-logarithm.ipynb": (
        "trace-skew",
        "R - R.T - 2 * s * W",
        "R - R.T - s * W",
        "skew part without the factor 2: R - R^T = s_tau W",
    ),
    "06-small-angle-series.ipynb": (
        "series",
        "sp.Rational(7, 720)",
        "sp.Rational(7, 360)",
        "wrong tau^4 coefficient of tau / (2 sin tau)",
    ),
}


def read_notebook(name: str) -> nbformat.NotebookNode:
    """The committed notebook ``name``, validated against the nbformat schema."""
    nb = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
    nbformat.validate(nb)
    return nb


def execute(nb: nbformat.NotebookNode) -> float:
    """Run ``nb`` in place in a fresh python3 kernel; return the wall time in seconds."""
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    start = time.perf_counter()
    client.execute()
    return time.perf_counter() - start


def cell_by_id(nb: nbformat.NotebookNode, cell_id: str) -> nbformat.NotebookNode:
    """The one cell of ``nb`` whose id is ``cell_id``."""
    cells = [cell for cell in nb.cells if cell.get("id") == cell_id]
    assert len(cells) == 1, f"expected one cell with id {cell_id!r}, found {len(cells)}"
    return cells[0]


def test_folder_holds_exactly_the_six_notebooks() -> None:
    assert sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb")) == NOTEBOOKS
    assert sorted(MUTATIONS) == NOTEBOOKS


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_committed_clean(name: str) -> None:
    nb = read_notebook(name)
    assert nb.metadata.kernelspec.name == "python3"
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [], f"cell {cell.id} has outputs"
            assert cell.execution_count is None, f"cell {cell.id} has an execution count"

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

    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for node in ast.walk(ast.parse(cell.source)):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            assert all(m.split(".")[0] != "solutions" for m in modules), cell.id
        assert "solutions" not in cell.source and "sys.path" not in cell.source, cell.id


def test_notebooks_equal_what_the_generator_writes() -> None:
    spec = importlib.util.spec_from_file_location(
        "build_notebooks", NOTEBOOK_DIR / "build_notebooks.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    generated = module.build_notebooks()
    assert sorted(generated) == NOTEBOOKS
    for name, nb in generated.items():
        committed = json.loads((NOTEBOOK_DIR / name).read_text(encoding="utf-8"))
        assert json.loads(nbformat.writes(nb)) == committed, (
            f"{name} differs from build_notebooks.py; rerun the script"
        )


@pytest.mark.timeout(NOTEBOOK_TIMEOUT)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_executes(name: str, record_property: pytest.RecordProperty) -> None:
    nb = read_notebook(name)
    seconds = execute(nb)  # raises CellExecutionError on any error or failed assertion
    record_property("execution_seconds", round(seconds, 2))
    print(f"{name}: executed in {seconds:.1f} s")
    code_cells = [cell for cell in nb.cells if cell.cell_type == "code"]
    assert code_cells and all(cell.execution_count is not None for cell in code_cells)
    errors = [o for cell in code_cells for o in cell.outputs if o.output_type == "error"]
    assert errors == []


@pytest.mark.timeout(NOTEBOOK_TIMEOUT)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_false_claim_fails_execution(name: str) -> None:
    cell_id, old, new, _claim = MUTATIONS[name]
    nb = read_notebook(name)
    cell = cell_by_id(nb, cell_id)
    assert cell.source.count(old) == 1, f"{old!r} must occur once in cell {cell_id!r}"
    cell.source = cell.source.replace(old, new)

    with pytest.raises(CellExecutionError) as failure:
        execute(nb)
    assert failure.value.ename == "AssertionError"
    failed = [c.id for c in nb.cells if any(o.output_type == "error" for o in c.get("outputs", []))]
    assert failed == [cell_id]
