"""Run a console script of the book build (``jcache``, ``jupyter-book``) the way ``make book``
wants it: ``python book/_ext/book_tool.py .venv/bin/jcache project ... execute ...``.

Two changes to the process, none to what it builds:

- The name ``rfc3987_syntax`` is taken before anything imports jsonschema (through nbformat's
  validator), as grader/__init__.py does: jsonschema would otherwise compile that package's
  grammars at import (seconds per process) for two string formats that nothing here checks.
- ``multiprocessing``'s ``Pool.map`` hands its items out one at a time. jupyter-cache's
  local-parallel executor maps its notebooks over a pool of one process per core with the
  default chunks (a quarter of a worker's share, four notebooks here), so a worker could be left
  running a chunk of long notebooks alone at the end; one at a time, in the Makefile's order
  (the longest first), the two workers finish together.
"""

from __future__ import annotations

import multiprocessing.pool
import runpy
import sys
from collections.abc import Callable, Iterable
from typing import Any

sys.modules.setdefault("rfc3987_syntax", None)  # type: ignore[arg-type]

_map = multiprocessing.pool.Pool.map


def _map_one_at_a_time(
    self: multiprocessing.pool.Pool,
    func: Callable[[Any], Any],
    iterable: Iterable[Any],
    chunksize: int | None = None,
) -> list[Any]:
    """``Pool.map`` with chunks of one item, whatever ``chunksize`` the caller asked for."""
    return _map(self, func, iterable, 1)


multiprocessing.pool.Pool.map = _map_one_at_a_time  # type: ignore[method-assign]

if __name__ == "__main__":
    sys.argv.pop(0)  # this file; the console script and its arguments remain
    runpy.run_path(sys.argv[0], run_name="__main__")
