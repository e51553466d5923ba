"""Sphinx extension of the course book: a notebook taken from the execution cache keeps its
outputs in the files the build writes.

With ``execute_notebooks: cache``, myst-nb 1.4.0 renders a page from the cache's outputs, but
on a cache hit its cache client merges them into a *copy* of the notebook
(``jupyter_cache``'s ``merge_match_into_notebook`` deep-copies), while the parser then writes
the *original*, unexecuted notebook to ``_build/jupyter_execute/`` and the reader's ``.ipynb``
download. So a rebuild after an edit of a notebook's prose alone (its code unchanged, hence a
cache hit) offered a notebook without outputs. This puts the merged cells and metadata back into
the notebook object the parser holds, so the files written are the executed notebook. A fresh
build (a cache miss) executes that object in place and is not changed.

A notebook without a code cell (a page of prose) has nothing to execute: it is not looked up in
the cache and no kernel is started for it (the Makefile leaves such pages out of the cache's
execution too).
"""

from __future__ import annotations

from typing import Any

from myst_nb.core.execute.cache import NotebookClientCache

_start_client = NotebookClientCache.start_client


def has_code(notebook: Any) -> bool:
    """Whether ``notebook`` has a code cell (something a kernel would execute)."""
    return any(cell.get("cell_type") == "code" for cell in notebook.cells)


def _start_client_in_place(self: NotebookClientCache) -> None:
    """``NotebookClientCache.start_client``, then the merged notebook's cells and metadata
    copied into the notebook the client was given (which the parser writes out); nothing for a
    notebook without a code cell."""
    given = self._notebook
    if not has_code(given):
        return
    _start_client(self)
    merged = self._notebook
    if merged is not given:
        given.cells = merged.cells
        given.metadata = merged.metadata
        self._notebook = given


def setup(app: Any) -> dict[str, Any]:
    if getattr(NotebookClientCache.start_client, "__name__", "") != "_start_client_in_place":
        NotebookClientCache.start_client = _start_client_in_place
    return {"parallel_read_safe": True, "parallel_write_safe": True}
