"""Wall time of the book: a clean build and a cached rebuild, in a temporary copy of its files.

The copy holds what the book is built from (``_config.yml``, ``_toc.yml``, ``book/``,
``notebooks/derivations/``), so the repository's ``_build/`` is never touched. The build command
is the one of ``make book``. Execution times per notebook come from jupyter-cache's records
(``execution_seconds``), which Jupyter Book writes in ``_build/.jupyter_cache``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from jupyter_cache import get_cache

ROOT = Path(__file__).resolve().parents[1]
JUPYTER_BOOK = Path(sys.executable).parent / "jupyter-book"
FLAGS = ("-W", "-n", "--keep-going")  # as in the Makefile (JB_FLAGS)
BOOK_FILES = ("_config.yml", "_toc.yml")
BOOK_FOLDERS = ("book", "notebooks/derivations")
SMOKE_TOC = """\
format: jb-book
root: book/intro
chapters:
  - file: notebooks/derivations/04-exp-is-a-rotation
"""


@dataclass
class BookBuild:
    clean: float  # seconds
    cached: float  # seconds
    clean_ok: bool
    cached_ok: bool
    pages: int  # executed notebooks (cache records)
    executing: float  # sum of execution seconds over the notebooks
    slowest: str  # path of the slowest notebook, relative to the book root
    slowest_seconds: float
    flags: tuple[str, ...]
    smoke: bool


def copy_book(dest: Path, toc: str | None = None) -> Path:
    for name in BOOK_FILES:
        shutil.copy(ROOT / name, dest / name)
    for name in BOOK_FOLDERS:
        shutil.copytree(
            ROOT / name,
            dest / name,
            ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__", "_build"),
        )
    if toc is not None:
        (dest / "_toc.yml").write_text(toc)
    return dest


def _build(book: Path, flags: tuple[str, ...]) -> tuple[float, bool, str]:
    start = time.perf_counter()
    result = subprocess.run(
        [str(JUPYTER_BOOK), "build", str(book), *flags],
        cwd=book,
        capture_output=True,
        text=True,
        timeout=3600,
    )
    seconds = time.perf_counter() - start
    ok = result.returncode == 0 and (book / "_build" / "html" / "index.html").is_file()
    return seconds, ok, result.stdout[-2000:] + result.stderr[-2000:]


def book(smoke: bool = False) -> BookBuild:
    """Clean build, then a rebuild with nothing changed (Sphinx and jupyter-cache caches warm)."""
    flags = () if smoke else FLAGS
    with tempfile.TemporaryDirectory(prefix="bench-book-") as tmp:
        root = copy_book(Path(tmp), SMOKE_TOC if smoke else None)
        clean, clean_ok, log = _build(root, flags)
        if not clean_ok:
            print(f"book build failed:\n{log}", file=sys.stderr)
        cached, cached_ok, log = _build(root, flags)
        if not cached_ok:
            print(f"cached book build failed:\n{log}", file=sys.stderr)
        records = get_cache(str(root / "_build" / ".jupyter_cache")).list_cache_records()
        times = {
            str(Path(r.uri).resolve().relative_to(root.resolve())): float(
                r.data.get("execution_seconds", 0.0)
            )
            for r in records
        }
    slowest = max(times, key=times.get) if times else "(none)"
    return BookBuild(
        clean,
        cached,
        clean_ok,
        cached_ok,
        len(times),
        sum(times.values()),
        slowest,
        times.get(slowest, 0.0),
        flags,
        smoke,
    )
