"""What the book build executes: every page with a code cell, and no kernel for a page without.

``make book`` executes the notebooks into jupyter-cache (the Makefile's ``BOOK_NOTEBOOKS``),
then ``jupyter-book build`` takes them from there; book/_ext/cached_notebooks.py wraps myst-nb's
cache client. A page of prose (no code cell) is still a MyST-NB notebook (tests/test_book.py),
but nothing in it runs, so neither step may start a kernel for it.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import jupytext
import pytest

pytestmark = pytest.mark.slow  # myst-nb's import alone is seconds: not for the fast tier

ROOT = Path(__file__).resolve().parents[1]
PAGE_FOLDERS = ("book", "notebooks/derivations")


def code_cell_count(path: Path) -> int:
    """The number of code cells of the MyST notebook at ``path``."""
    nb = jupytext.read(path, fmt="md:myst")
    return sum(cell.cell_type == "code" for cell in nb.cells)


def pages() -> dict[str, int]:
    """Every book page and derivation notebook (README.md aside), with its code cell count."""
    return {
        str(path.relative_to(ROOT)): code_cell_count(path)
        for folder in PAGE_FOLDERS
        for path in sorted((ROOT / folder).glob("*.md"))
        if path.name != "README.md"
    }


def test_the_cache_executes_exactly_the_pages_with_code(tmp_path: Path) -> None:
    counted = pages()
    prose = sorted(page for page, n in counted.items() if n == 0)
    assert prose, "no page without a code cell: this test shows nothing"
    dry_run = subprocess.run(
        ["make", "-n", "book", f"BOOK_OUT={tmp_path}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    add = re.search(r"jcache notebook .* add --reader myst_nb_md ((?:\\\n|.)*?)(?: >|\n)", dry_run)
    assert add, dry_run
    added = [
        word for word in shlex.split(add.group(1).replace("\\\n", " ")) if word.endswith(".md")
    ]
    assert len(added) == len(set(added)), f"a notebook is added twice: {added}"
    assert sorted(added) == sorted(page for page, n in counted.items() if n > 0)


class CacheCalledError(Exception):
    """Raised by the stand-in for jupyter-cache's ``get_cache``: the client went to the cache."""


@pytest.mark.parametrize("page", ["book/intro.md", "book/se3.md"])
def test_the_build_starts_no_kernel_for_a_page_without_code(
    page: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """myst-nb's cache client, as wrapped by book/_ext/cached_notebooks.py, goes to the cache
    (and so to a kernel on a miss) for a page with code, and does nothing for one without."""
    sys.modules.setdefault("rfc3987_syntax", None)  # type: ignore[arg-type]
    monkeypatch.syspath_prepend(str(ROOT / "book" / "_ext"))
    import cached_notebooks
    from myst_nb.core.config import NbParserConfig
    from myst_nb.core.execute import cache as myst_cache

    def get_cache(*_args: Any, **_kwargs: Any) -> None:
        raise CacheCalledError

    monkeypatch.setattr(myst_cache, "get_cache", get_cache)
    path = ROOT / page
    notebook = jupytext.read(path, fmt="md:myst")
    client = myst_cache.NotebookClientCache(
        notebook, path, NbParserConfig(execution_mode="cache"), logger=None
    )
    start = cached_notebooks._start_client_in_place  # what setup() installs as start_client
    if code_cell_count(path):
        with pytest.raises(CacheCalledError):
            start(client)
    else:
        start(client)
        assert client.exec_metadata is None
        assert client.notebook is notebook
