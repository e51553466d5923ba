"""The repository keeps the promises of its layout: pinned dependencies, one README per
folder, notebooks without outputs, and a CI entry point that runs the README's test command."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]


def tracked_files(pattern: str) -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", pattern], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    return [ROOT / line for line in out.splitlines() if line]


def test_top_level_layout() -> None:
    for name in ["book", "notebooks", "solutions", "grader", "tests", ".ci"]:
        assert (ROOT / name).is_dir(), f"missing folder {name}/"
    for name in [
        "_config.yml",
        "_toc.yml",
        "requirements.txt",
        "README.md",
        "Makefile",
        "pyproject.toml",
        ".ci/run",
    ]:
        assert (ROOT / name).is_file(), f"missing file {name}"


@pytest.mark.parametrize("folder", ["book", "notebooks", "solutions", "grader"])
def test_each_folder_has_a_readme_saying_who_sees_it(folder: str) -> None:
    readme = ROOT / folder / "README.md"
    assert readme.is_file(), f"{folder}/README.md is missing"
    text = readme.read_text().lower()
    assert any(word in text for word in ("student", "instructor")), (
        f"{folder}/README.md does not say who reads it (student / instructor)"
    )


def test_every_requirement_is_pinned() -> None:
    lines = [
        line.split("#")[0].strip() for line in (ROOT / "requirements.txt").read_text().splitlines()
    ]
    reqs = [line for line in lines if line]
    assert reqs, "requirements.txt lists nothing"
    for req in reqs:
        assert re.fullmatch(r"[A-Za-z0-9_.\-\[\],]+==[A-Za-z0-9_.\-+]+", req), (
            f"not pinned with ==: {req!r}"
        )
    names = {req.split("==")[0].lower().replace("_", "-") for req in reqs}
    for needed in ["jupyter-book", "nbgrader", "numpy", "sympy", "matplotlib", "pytest"]:
        assert needed in names, f"{needed} is not in requirements.txt"
    assert "jupyter-book==1.0.4.post1" in [r.lower() for r in reqs]


def test_committed_notebooks_carry_no_outputs() -> None:
    notebooks = tracked_files("*.ipynb")
    assert notebooks, "no notebook is committed"
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs, f"{path.relative_to(ROOT)} has outputs"
                assert cell.execution_count is None, f"{path.relative_to(ROOT)} has counts"


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci/run").read_text()
    readme = (ROOT / "README.md").read_text()
    assert re.search(r"^\s*make test\s*$", ci, re.M), ".ci/run does not run `make test`"
    assert "make test" in readme and "make book" in readme
    assert "set -e" in ci, ".ci/run must fail when make test fails"


def test_the_course_id_names_the_course_not_an_assignment(monkeypatch) -> None:
    """nbgrader's course id (the course's folder in the exchange, its gradebook's course) is a
    setting, SO3_COURSE_ID, whose default is no assignment's name."""
    from grader.catalogue import assignment_folders
    from grader.course import load_config

    monkeypatch.delenv("SO3_COURSE_ID", raising=False)
    default = load_config().CourseDirectory.course_id
    assignments = {folder.name for folder in assignment_folders(ROOT / "notebooks")}
    assert assignments and default not in assignments, (default, assignments)
    monkeypatch.setenv("SO3_COURSE_ID", "robotics-101")
    assert load_config().CourseDirectory.course_id == "robotics-101"
