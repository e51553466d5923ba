"""Checks of the HTML book.

The pages and derivation notebooks are those of `_toc.yml` (read by tests/book_toc.py): no test
lists them, and a page of `book/` or a notebook of `notebooks/derivations/` missing from
`_toc.yml` (or an entry without its file) fails a test. Static checks read the sources
(`_config.yml`, `_toc.yml`, the pages). The browser test
serves the built book (`_build/html`, made by `make book`; another build with
``SO3_BOOK_HTML=<folder>/_build/html``) on 127.0.0.1, opens every page in headless Chromium once
(two tabs at a time) and checks what a reader would see: typeset math, loaded images, working
internal links, no console error, nothing fetched from outside the local server, no solution
code anywhere, no display formula wider than the text column at a desktop width, and, the same
load resized, no text wider than a phone's screen (Reader.visit). On the load of a page with an
interactive figure, each figure is checked too (check_figure: it draws, turns, zooms, its slider
changes it, its static image is there); tests/test_book_figures.py checks the figures' numbers
and what their pages load.
"""

from __future__ import annotations

import ast
import asyncio
import contextlib
import functools
import gzip
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable
from html.parser import HTMLParser
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import jupytext
import nbformat
import numpy as np
import PIL.Image
import pytest
import yaml
from playwright.async_api import BrowserContext, Locator, Page, Request, Response, async_playwright
from sphinx.util.matching import Matcher

from tests.book_toc import DERIVATION_FOLDER, PAGE_FOLDER, read_toc, toc_problems

ROOT = Path(__file__).resolve().parents[1]
HTML = Path(os.environ.get("SO3_BOOK_HTML") or ROOT / "_build" / "html").resolve()
BOOK = ROOT / "book"
ARTIFACTS = ROOT / "tests" / "artifacts"
DESKTOP = {"width": 1280, "height": 900}  # every display formula fits the text column
PHONE = {"width": 420, "height": 900}  # no text wider than the screen; a display may scroll
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # nothing leaves the local server: every other host goes to a proxy that is not there (the
    # test records such requests and fails on them). Playwright's request routing would do it
    # too, but it turns the HTTP cache off, so each page fetched and compiled MathJax, plotly.js
    # and the theme again (three quarters of the test's time).
    "--proxy-server=http://127.0.0.1:9",
    "--proxy-bypass-list=127.0.0.1",
]
FORBIDDEN_MARKERS = ["BEGIN SOLUTION", "BEGIN HIDDEN TESTS"]
MIN_SOLUTION_LINE = 25  # non-space characters for a solution line to count as nontrivial

# The pages and derivation notebooks are those of _toc.yml (tests/book_toc.py); every test
# below that is about pages takes each of them. What is said here of particular pages is
# optional data: a page without an entry is still tested by every other test.
TOC = read_toc(ROOT)
PAGES = TOC.pages  # book/<page>.md
DERIVATIONS = TOC.derivations  # notebooks/derivations/<name>.md
# The kinds of sphinx-proof blocks a page must use for its structured results.
PROOFS = {
    "so3": ["lemma", "proof"],
    "rodrigues": ["theorem", "proof"],
    "logarithm": ["proposition", "proof"],
    "se3": ["definition", "lemma", "proof"],
    "se3-exponential": ["theorem", "proof"],
    "so3-jacobians": ["definition", "theorem", "proof"],
    "se3-logarithm": ["proposition", "proof"],
    "se2": ["proposition", "proof"],
    "calculus": ["definition", "theorem", "proposition", "proof"],
}


# --------------------------------------------------------------------------- static checks


def assignments() -> dict[str, str]:
    """{folder name: notebook name} of the assignments: the folders ``notebooks/<a>/`` with a
    ``catalogue.toml`` (whose ``notebook`` names the exercise notebook)."""
    found = {}
    for catalogue in sorted((ROOT / "notebooks").glob("*/catalogue.toml")):
        found[catalogue.parent.name] = tomllib.loads(catalogue.read_text())["notebook"]
    return found


def reference_functions() -> list[str]:
    """The public functions of the reference module (``solutions/*.py``): what the exercises
    ask for, and what no page may implement."""
    names = set()
    for path in sorted((ROOT / "solutions").glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
                names.add(node.name)
    return sorted(names)


def page_source(page: str) -> str:
    path = BOOK / f"{page}.md"
    assert path.is_file(), f"_toc.yml lists {PAGE_FOLDER}/{page}, but there is no {page}.md"
    return path.read_text()


def test_toc_lists_every_page_and_derivation_notebook_and_nothing_else() -> None:
    """Every entry of _toc.yml has its file in book/ or notebooks/derivations/, and every page
    or derivation notebook there is in _toc.yml (the build would leave it out silently)."""
    assert TOC.file_format == "jb-book", TOC.file_format
    assert TOC.root_page.startswith(f"{PAGE_FOLDER}/"), TOC.root_page
    assert len(PAGES) >= 10 and len(DERIVATIONS) >= 5, TOC.docnames  # the parser found them
    problems = toc_problems(ROOT)
    assert not problems, "\n".join(problems)
    exercises = [*assignments(), *assignments().values()]
    assert len(exercises) >= 4, exercises
    leaked = [d for d in TOC.docnames if any(e in d for e in exercises)]
    assert not leaked, f"an exercise is in _toc.yml: {leaked}"


def test_a_toc_entry_without_its_file_and_a_page_without_an_entry_are_reported(
    tmp_path: Path,
) -> None:
    """toc_problems (the test above) names both kinds of disagreement, and nothing else."""
    for folder in (PAGE_FOLDER, DERIVATION_FOLDER):
        (tmp_path / folder).mkdir(parents=True)
    for name in ("intro", "listed", "unlisted", "README"):
        (tmp_path / PAGE_FOLDER / f"{name}.md").write_text(f"# {name}\n")
    (tmp_path / DERIVATION_FOLDER / "01-proof.md").write_text("# 01\n")
    (tmp_path / DERIVATION_FOLDER / "02-lost.md").write_text("# 02\n")
    (tmp_path / "_toc.yml").write_text(
        "format: jb-book\nroot: book/intro\nchapters:\n"
        "  - file: book/listed\n    sections:\n"
        "      - file: notebooks/derivations/01-proof\n"
        "      - file: notebooks/derivations/03-missing\n"
        "  - file: book/missing\n"
        "  - file: notebooks/elsewhere\n"
    )
    toc = read_toc(tmp_path)
    assert toc.pages == ["intro", "listed", "missing"]
    assert toc.derivations == ["01-proof", "03-missing"]
    assert sorted(toc_problems(tmp_path)) == sorted(
        [
            "_toc.yml lists notebooks/derivations/03-missing, but there is no "
            "notebooks/derivations/03-missing.md",
            "_toc.yml lists book/missing, but there is no book/missing.md",
            "_toc.yml lists notebooks/elsewhere, which is neither a page (book/<name>) nor a "
            "derivation notebook (notebooks/derivations/<name>)",
            "book/unlisted.md is not in _toc.yml: add a line `- file: book/unlisted` "
            "(the book leaves out files it does not list)",
            "notebooks/derivations/02-lost.md is not in _toc.yml: add a line "
            "`- file: notebooks/derivations/02-lost` (the book leaves out files it does not list)",
        ]
    )


def test_config_is_strict_cached_and_offline() -> None:
    config = yaml.safe_load((ROOT / "_config.yml").read_text())
    assert config["only_build_toc_files"] is True
    assert config["execute"]["execute_notebooks"] == "cache"
    assert config["execute"]["allow_errors"] is False
    assert config["execute"]["timeout"] > 0
    excluded = config["exclude_patterns"]
    for folder in ["grader", "solutions", ".venv", "tests", "bench"]:
        assert folder in excluded, f"{folder} is not excluded from the book"
    # every file of every assignment, as Sphinx matches exclude_patterns
    matcher = Matcher(excluded)
    assert len(assignments()) >= 2, assignments()
    for name in assignments():
        folder = ROOT / "notebooks" / name
        files = [p.relative_to(ROOT).as_posix() for p in folder.rglob("*") if p.is_file()]
        kept = [f for f in files if not matcher(f)]
        assert files and not kept, (
            f"notebooks/{name} is not excluded from the book: add notebooks/{name} and "
            f"notebooks/{name}/** to exclude_patterns in _config.yml ({kept[:3]} would be read)"
        )
    assert "sphinx-mathjax-offline" in config["sphinx"]["extra_extensions"]
    assert "sphinx_proof" in config["sphinx"]["extra_extensions"]
    assert config["repository"]["url"].startswith("https://")
    buttons = config["launch_buttons"]
    assert buttons["binderhub_url"] and buttons["jupyterhub_url"] and buttons["colab_url"]


def test_the_title_names_what_the_book_teaches() -> None:
    """The book teaches rigid-body motion (SE(3), SE(2)), not only rotations: its title in
    _config.yml, the heading of its first page and that of the README say so, alike."""
    title = yaml.safe_load((ROOT / "_config.yml").read_text())["title"]
    assert "rigid-body motion" in title, title

    def first_heading(text: str) -> str:
        return next(line[2:].strip() for line in text.splitlines() if line[:2] == "# ")

    assert first_heading((ROOT / f"{TOC.root_page}.md").read_text()) == title
    assert first_heading((ROOT / "README.md").read_text()) == title


@pytest.mark.parametrize("page", PAGES)
def test_page_source_is_a_mystnb_notebook_without_graded_code(page: str) -> None:
    text = page_source(page)
    front = yaml.safe_load(text.split("---\n")[1])
    assert front["file_format"] == "mystnb", f"{page}.md is not a MyST-NB notebook"
    assert front["kernelspec"]["name"] == "python3"
    lines = text.splitlines()
    in_math = False
    for i, line in enumerate(lines):
        if not line.strip().startswith("$$"):
            continue
        if not in_math:
            assert i > 0 and lines[i - 1].strip() == "", (
                f"{page}.md:{i + 1}: no blank line before $$"
            )
        one_line = line.strip() != "$$" and line.strip().endswith("$$") and not in_math
        if not one_line:
            in_math = not in_math
    assert not in_math, f"{page}.md: unclosed $$ block"
    graded = reference_functions()
    for name in ["hat", "vee", "exp_so3", "log_so3", "exp_se3", "log_se3", "exp_se2", "log_se2"]:
        assert name in graded, f"{name} is not a function of solutions/"
    for name in graded:
        assert not re.search(rf"def\s+{name}\s*\(", text), f"{page}.md defines {name}"
    assert "import solutions" not in text and "from solutions" not in text


def test_structured_results_use_sphinx_proof() -> None:
    unknown = sorted(set(PROOFS) - set(PAGES))
    assert not unknown, f"PROOFS names pages that are not in _toc.yml: {unknown}"
    for page, kinds in PROOFS.items():
        text = page_source(page)
        for kind in kinds:
            assert "```{prf:" + kind in text, f"{page}.md has no prf:{kind}"


# --------------------------------------------------------------------------- browser test


def solution_lines() -> list[str]:
    """Nontrivial code lines of solutions/*.py (docstrings and comments left out)."""
    found: list[str] = []
    for path in sorted((ROOT / "solutions").glob("*.py")):
        source = path.read_text()
        skip: set[int] = set()
        for node in ast.walk(ast.parse(source)):
            # docstrings and other bare string statements are prose, not code
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
                skip.update(range(node.lineno, node.end_lineno + 1))
        for number, line in enumerate(source.splitlines(), start=1):
            code = line.split("#")[0].strip() if "#" in line else line.strip()
            if number in skip or code.startswith(("import ", "from ", '"', "'")):
                continue
            if len(re.sub(r"\s", "", code)) >= MIN_SOLUTION_LINE:
                found.append(code)
    return found


def squash(text: str) -> str:
    return re.sub(r"\s+", "", text)


class IdCollector(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for key, value in attrs:
            if key in ("id", "name") and value:
                self.ids.add(value)


@functools.cache
def ids_of(path: Path) -> frozenset[str]:
    collector = IdCollector()
    collector.feed(path.read_text(errors="replace"))
    return frozenset(collector.ids)


class QuietHandler(SimpleHTTPRequestHandler):
    """The built book, served without a log and cacheable (the browser test takes each asset
    once from the server, then from the browser's cache)."""

    def log_message(self, format: str, *args: object) -> None:
        pass

    def end_headers(self) -> None:
        self.send_header("Cache-Control", "max-age=3600")
        super().end_headers()


@pytest.fixture(scope="module")
def server() -> str:
    require_build()
    handler = functools.partial(QuietHandler, directory=str(HTML))
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


def built_pages() -> list[Path]:
    skip = {"_static", "_sources", "_images", "reports", "_downloads"}
    return sorted(
        p for p in HTML.rglob("*.html") if not skip.intersection(p.relative_to(HTML).parts)
    )


def require_build() -> None:
    if not (HTML / "index.html").is_file():
        pytest.fail("_build/html does not exist: run make book (make test builds it first)")


@pytest.mark.parametrize("docname", TOC.docnames)
def test_every_toc_entry_was_built(docname: str) -> None:
    require_build()
    assert (HTML / f"{docname}.html").is_file(), f"{docname}.html was not built: rebuild the book"


def test_build_contains_no_exercise_and_serves_mathjax() -> None:
    require_build()
    names = [*assignments(), *assignments().values()]
    assert len(names) >= 4, names
    leaked = [p for p in HTML.rglob("*") if any(name in p.name for name in names)]
    assert not leaked, f"an exercise is in the built book: {leaked}"
    assert (HTML / "_static" / "mathjax" / "tex-chtml.js").is_file()
    fonts = list((HTML / "_static" / "mathjax" / "output" / "chtml" / "fonts").rglob("*.woff"))
    assert fonts, "MathJax fonts are not served locally"


@pytest.mark.parametrize("name", DERIVATIONS)
def test_derivation_notebook_ran_clean_in_the_build(name: str) -> None:
    """The book build executed the derivation notebook from its current text, every cell ran,
    no cell failed, and the reader can download it as an .ipynb (with its outputs).

    The build is the one execution of the true notebooks per run (make test builds the book
    first); the build itself fails on an error (execute.allow_errors is false)."""
    require_build()
    source = jupytext.read(ROOT / DERIVATION_FOLDER / f"{name}.md", fmt="md:myst")
    executed_path = HTML.parent / "jupyter_execute" / DERIVATION_FOLDER / f"{name}.ipynb"
    assert executed_path.is_file(), f"the build did not execute {name}: rebuild the book"
    executed = nbformat.read(executed_path, as_version=4)
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert [c.source for c in code] == [c.source for c in source.cells if c.cell_type == "code"], (
        f"the build executed an older {name}: rebuild the book"
    )
    assert code and all(c.execution_count is not None for c in code), "a cell did not run"
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert errors == [], f"{name} failed in the build"
    download = HTML / "_sources" / DERIVATION_FOLDER / f"{name}.ipynb"
    assert download.is_file(), f"no .ipynb download of {name}"
    offered = nbformat.read(download, as_version=4)
    assert [c.source for c in offered.cells if c.cell_type == "code"] == [c.source for c in code]
    page = (HTML / DERIVATION_FOLDER / f"{name}.html").read_text()
    assert f"_sources/{DERIVATION_FOLDER}/{name}.ipynb" in page, "the page offers no .ipynb"


def test_every_built_file_is_free_of_solutions() -> None:
    require_build()
    lines = [squash(line) for line in solution_lines()]
    for path in HTML.rglob("*"):
        if path.suffix not in {".html", ".md", ".ipynb", ".txt", ".js", ".py"}:
            continue
        if "_static" in path.relative_to(HTML).parts:
            continue
        text = path.read_text(errors="replace")
        for marker in FORBIDDEN_MARKERS:
            assert marker not in text, f"{path.relative_to(HTML)} contains {marker!r}"
        flat = squash(text)
        for line in lines:
            assert line not in flat, f"{path.relative_to(HTML)} contains solution code {line!r}"


# The checks of a page at the desktop width, in one call once it has loaded: MathJax done (right
# after the load event MathJax, a deferred script, has started; its startup promise is the first
# typesetting of the page) and its math typeset, the images (lazy ones loaded now) decoded, the
# text a reader sees, which of `markers` the live HTML holds, the targets of its links, and each
# display formula wider than its box in the text column (once MathJax's fonts, which it requests
# as it typesets, are in).
PAGE_JS = """
async (markers) => {
  const started = () => window.MathJax && MathJax.startup && MathJax.startup.promise;
  const until = performance.now() + 60000;
  while (document.querySelector('.math') && !started() && performance.now() < until) {
    await new Promise(done => setTimeout(done, 50));
  }
  if (started()) await MathJax.startup.promise;
  const math = Array.from(document.querySelectorAll('.math'));
  const found = {
    version: window.MathJax ? MathJax.version : null,
    math: math.length,
    containers: document.querySelectorAll('mjx-container').length,
    untypeset: math.filter(el => !el.querySelector('mjx-container')).length,
    merrors: document.querySelectorAll('mjx-merror').length,
  };
  const imgs = Array.from(document.images);
  imgs.forEach(img => { img.loading = 'eager'; });
  await Promise.all(imgs.map(img => img.decode().catch(() => null)));
  found.images = imgs.map(img => ({src: img.src, ok: img.complete && img.naturalWidth > 0}));
  found.text = document.body.innerText;
  const html = document.documentElement.outerHTML;
  found.markers = markers.filter(marker => html.includes(marker));
  found.hrefs = Array.from(document.querySelectorAll('a[href]'), a => a.href);
  found.wide = [];
  if (window.MathJax && MathJax.startup && MathJax.startup.document) {
    await document.fonts.ready;
    const tex = new Map();
    for (const item of MathJax.startup.document.math) {
      if (item.display) tex.set(item.typesetRoot, item.math);
    }
    // each display formula (its own box: the mjx-container, beside the equation number)
    found.wide = Array.from(document.querySelectorAll('mjx-container[display="true"]'))
      .map(box => {
        const inner = box.querySelector(':scope > mjx-math') || box;
        const width = Math.max(box.scrollWidth, inner.getBoundingClientRect().width);
        const source = (tex.get(box) || box.textContent).trim().replace(/\\s+/g, ' ');
        return {width: Math.round(width), box: box.clientWidth, tex: source.slice(0, 80)};
      })
      .filter(d => d.width > d.box + 1);
  }
  return found;
}
"""

# At a phone's width: the page does not scroll sideways, no text (an element with text of its
# own, an image or a table) reaches past the screen unless it is inside a box that scrolls and
# lies on the screen (a code block, a wide table), and each display formula wider than its box
# scrolls in that box (the theme's `div.math` cuts off what overflows it).
NARROW_JS = """
async () => {
  // the new width's layout, once the theme's transitions (the sidebar sliding away) are over
  await new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)));
  await Promise.all(document.getAnimations().map(a => a.finished.catch(() => null)));
  await document.fonts.ready;
  const vw = document.documentElement.clientWidth;
  const problems = [];
  const root = document.documentElement;
  if (root.scrollWidth > vw + 1) problems.push(`the page is ${root.scrollWidth}px wide`);
  const scrolls = el => ['auto', 'scroll'].includes(getComputedStyle(el).overflowX);
  const scrollBox = el => {
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      if (scrolls(a)) return a;
    }
    return null;
  };
  const onScreen = r => r.left >= -1 && r.right <= vw + 1;
  const hasText = el => Array.from(el.childNodes).some(
    n => n.nodeType === Node.TEXT_NODE && n.textContent.trim());
  for (const el of document.body.querySelectorAll('*')) {
    if (el.closest('mjx-container')) continue;
    if (!(hasText(el) || ['IMG', 'TABLE'].includes(el.tagName))) continue;
    if (!el.checkVisibility({visibilityProperty: true, opacityProperty: true})) continue;
    const r = el.getBoundingClientRect();
    if (r.width === 0 || onScreen(r)) continue;
    const box = scrollBox(el);
    if (box && onScreen(box.getBoundingClientRect())) continue;
    const text = (el.textContent || el.getAttribute('src') || '').trim().slice(0, 60);
    problems.push(`<${el.tagName.toLowerCase()}> ${JSON.stringify(text)} spans ` +
                  `${Math.round(r.left)}..${Math.round(r.right)}px`);
  }
  for (const box of document.querySelectorAll('mjx-container[display="true"]')) {
    if (box.scrollWidth > box.clientWidth + 1 && !scrolls(box)) {
      problems.push(`a display formula is cut off: ${box.textContent.trim().slice(0, 60)}`);
    }
  }
  return problems;
}
"""


TABS = 2  # pages open at a time, each in its own tab (its own renderer process: two cores)
TIMEOUT_MS = 180_000  # for a page to load or a figure to be drawn, on a busy machine
FIGURE_MARKER = 'class="figure3d"'  # the HTML of a page with an interactive figure holds it
FIGURE_ARTIFACTS = ARTIFACTS / "figures"  # a screenshot of each figure, kept
PAGE_LIMIT = 5_000_000  # bytes: a figure page, and everything it loads (as sent, gzip)
MIN_COLOURS = 50  # in a screenshot of a figure: fewer, and it is blank
WAIT_MS = 30_000  # for a figure to follow the mouse or its slider (the checks then tell)


class QuietNetwork:
    """The requests of a tab, to wait until none is open nor was for a while.

    Playwright's "networkidle" load state comes from Chromium's lifecycle events, and with
    request routing (which the test used then) it now and then failed to arrive after a page
    whose requests all finished (it timed out on about one run in two on a busy machine)."""

    def __init__(self, page: Page, quiet: float = 0.5) -> None:
        self.pending: dict[object, str] = {}
        self.last = time.monotonic()
        self.quiet = quiet
        page.on("request", self._opened)
        page.on("requestfinished", self._closed)
        page.on("requestfailed", self._closed)

    def _opened(self, request: Request) -> None:
        self.pending[request] = request.url
        self.last = time.monotonic()

    def _closed(self, request: Request) -> None:
        self.pending.pop(request, None)
        self.last = time.monotonic()

    def open(self) -> list[str]:
        return sorted(self.pending.values())

    async def wait(self, page: Page, timeout: float = 60.0) -> bool:
        """True once no request has been open for `quiet` seconds; False after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            await page.wait_for_timeout(10)  # a round trip: Playwright delivers the request events
            if not self.pending and time.monotonic() - self.last >= self.quiet:
                return True
            if time.monotonic() > deadline:
                return False
            await asyncio.sleep(0.09)


@contextlib.asynccontextmanager
async def offline_browser(prefix: str) -> AsyncIterator[tuple[BrowserContext, list[str]]]:
    """Debian's Chromium, headless, on a fresh profile at the desktop size, and the list of
    every URL it requests: nothing leaves the local server (a request to another host fails at
    the proxy of CHROMIUM_ARGS, and is still in the list). No request routing, which would
    switch the browser's cache off and load MathJax and plotly.js again for every page."""
    requests: list[str] = []
    profile = tempfile.mkdtemp(prefix=prefix)
    try:
        async with async_playwright() as p:
            context = await p.chromium.launch_persistent_context(
                profile,
                executable_path=str(CHROMIUM),
                headless=True,
                args=CHROMIUM_ARGS,
                viewport=DESKTOP,
            )
            context.set_default_timeout(TIMEOUT_MS)
            context.on("request", lambda r: requests.append(r.url))
            try:
                yield context, requests
            finally:
                await context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


class FigureParser(HTMLParser):
    """The interactive figures of a page: the id of each ``<figure class="figure3d">``, in order,
    and the text of its ``<script class="figure3d-spec">`` (its plotly JSON, as the page's script
    reads it: a script's text is not unescaped)."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: list[str] = []
        self.specs: dict[str, str] = {}
        self.figure: str | None = None
        self.reading = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        classes = (attributes.get("class") or "").split()
        if tag == "figure" and "figure3d" in classes:
            self.figure = attributes.get("id") or ""
            self.ids.append(self.figure)
        elif tag == "script" and "figure3d-spec" in classes and self.figure is not None:
            self.reading = True
            self.specs[self.figure] = ""

    def handle_data(self, data: str) -> None:
        if self.reading and self.figure is not None:
            self.specs[self.figure] += data

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self.reading = False
        elif tag == "figure":
            self.figure = None


@functools.cache
def parsed_figures(rel: str) -> FigureParser:
    parser = FigureParser()
    parser.feed((HTML / rel).read_text(errors="replace"))
    return parser


def page_figures() -> dict[str, list[str]]:
    """{built page (relative to _build/html): the names of its interactive 3-D figures (their
    ids without ``figure3d-``)} for each page with such a figure, in the build's order."""
    found = {}
    for path in built_pages():
        rel = path.relative_to(HTML).as_posix()
        if FIGURE_MARKER in path.read_text(errors="replace"):
            found[rel] = [fid.removeprefix("figure3d-") for fid in parsed_figures(rel).ids]
    return found


def figure_spec(rel: str, name: str) -> dict:
    """The plotly JSON of figure `name` of page `rel` (data, layout, the slider's frames)."""
    return json.loads(parsed_figures(rel).specs[f"figure3d-{name}"])


@functools.cache
def squashed_solution_lines() -> tuple[str, ...]:
    return tuple(squash(line) for line in solution_lines())


class Reader:
    """One tab of offline_browser, and what it records of its page: console errors and uncaught
    exceptions, responses with an error status (a missing file of the book) and the URLs the
    page requested."""

    def __init__(self, page: Page, server: str) -> None:
        self.server = server
        self.page = page
        self.network = QuietNetwork(page)
        self.failures: list[str] = []
        self.requested: list[str] = []  # by the page last visited
        self.console: list[str] = []
        page.on("response", self._responded)
        page.on("request", lambda r: self.requested.append(r.url))
        page.on("console", lambda m: self.console.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: self.console.append(f"uncaught: {e}"))
        self.solution = squashed_solution_lines()

    @classmethod
    async def open(cls, context: BrowserContext, server: str) -> Reader:
        return cls(await context.new_page(), server)

    def _responded(self, response: Response) -> None:
        if response.status >= 400:
            self.failures.append(f"{response.status} {response.url}")

    async def visit(
        self, rel: str, more: Callable[[], Awaitable[list[str]]] | None = None
    ) -> list[str]:
        """Opens the page at the desktop width and returns what a reader would find wrong:
        math not typeset, an image not loaded, a console error, solution code, a broken
        internal link, a display formula wider than the text column (PAGE_JS); then `more()`
        (checks of the same load, at the desktop width), then the phone layout (NARROW_JS),
        after a resize of the same load. A screenshot of a page with a problem goes to
        tests/artifacts/. Back on a blank page at the desktop width after."""
        page = self.page
        self.console.clear()
        self.requested.clear()
        await page.goto(self.server + rel, wait_until="load")
        problems: list[str] = []
        if rel == "index.html":  # a redirect to the root page
            if not await self.network.wait(page):
                problems.append(f"{rel}: requests still open: {self.network.open()}")
            await page.wait_for_url(re.compile(rf".*/{re.escape(TOC.root_page)}\.html$"))
            await self._leave()
            return problems
        found = await page.evaluate(PAGE_JS, FORBIDDEN_MARKERS)
        has_math = found["math"] > 0
        if has_math and not str(found["version"]).startswith("3."):
            problems.append(f"{rel}: MathJax version {found['version']}")
        if has_math and (found["containers"] == 0 or found["untypeset"]):
            problems.append(f"{rel}: {found['untypeset']} of {found['math']} not typeset")
        if found["merrors"]:
            problems.append(f"{rel}: {found['merrors']} MathJax errors")
        text = found["text"]
        if "Math input error" in text:
            problems.append(f"{rel}: 'Math input error'")
        for image in found["images"]:
            if not image["ok"]:
                problems.append(f"{rel}: image not loaded {image['src']}")
        problems.extend(f"{rel}: contains {marker!r}" for marker in found["markers"])
        flat = squash(text)
        problems.extend(f"{rel}: solution line {s!r}" for s in self.solution if s in flat)
        problems.extend(f"{rel}: {b}" for b in broken_links(found["hrefs"], self.server))
        for wide in found["wide"]:
            problems.append(
                f"{rel}: display {wide['width']}px wide in a {wide['box']}px column "
                f"at {DESKTOP['width']}px: {wide['tex']}"
            )
        if more is not None:
            problems.extend(await more())
        if problems:
            await self._screenshot(rel, "")
        await page.set_viewport_size(PHONE)
        narrow = await page.evaluate(NARROW_JS)
        problems.extend(f"{rel}: at {PHONE['width']}px, {p}" for p in narrow)
        if narrow:
            await self._screenshot(rel, "-phone")
        # what the page still loads (nothing, mostly: the checks above took their time)
        if not await self.network.wait(page):
            problems.append(f"{rel}: requests still open: {self.network.open()}")
        problems.extend(f"{rel}: console error {c}" for c in self.console)
        await self._leave()
        return problems

    async def _screenshot(self, rel: str, suffix: str) -> None:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        await self.page.screenshot(path=str(ARTIFACTS / (rel.replace("/", "__") + suffix + ".png")))

    async def _leave(self) -> None:
        """A blank page, then the desktop width: a page resized back would lay its math out
        (and draw its figures) again, for nothing."""
        await self.page.goto("about:blank")
        await self.page.set_viewport_size(DESKTOP)

    def failed(self) -> list[str]:
        return [f"failed request: {failure}" for failure in self.failures]


async def read_book(
    server: str, pages: list[str], figures: dict[str, list[str]]
) -> tuple[list[str], list[str], list[str]]:
    """Each of `pages` (relative to _build/html) once, TABS at a time in one offline_browser,
    as Reader.visit checks it; on a page of `figures`, each of its figures too (check_figure,
    on the same load) and its weight (page_weight). The pages longest to check go first (the
    figure pages, then by size), so that no tab is left with a long one at the end. Returns the
    pages visited, in the order they were, the problems found and every URL requested."""
    queue = deque(sorted(pages, key=lambda rel: (rel not in figures, -(HTML / rel).stat().st_size)))
    visited: list[str] = []
    problems: list[str] = []

    async def tab(context: BrowserContext) -> None:
        reader = await Reader.open(context, server)
        while queue:
            rel = queue.popleft()
            visited.append(rel)
            names = figures.get(rel, [])

            async def figure_checks(rel: str = rel, names: list[str] = names) -> list[str]:
                return [p for name in names for p in await check_figure(reader.page, rel, name)]

            problems.extend(await reader.visit(rel, figure_checks if names else None))
            if rel in figures:
                problems.extend(page_weight(rel, reader.requested, server))
        problems.extend(reader.failed())

    async with offline_browser("book-chromium-") as (context, requests):
        async with asyncio.TaskGroup() as group:
            for _ in range(TABS):
                group.create_task(tab(context))
    return visited, problems, requests


def test_book_in_headless_chromium(server: str) -> None:
    """Every built page, each once, as Reader.visit checks it, and on the same load each
    interactive figure as check_figure does (the figure pages also within PAGE_LIMIT); nothing
    fetched from outside the book's server, MathJax and its fonts from the book."""
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    pages = [path.relative_to(HTML).as_posix() for path in built_pages()]
    opened = {Path(rel).with_suffix("").as_posix() for rel in pages}
    unbuilt = [docname for docname in TOC.docnames if docname not in opened]
    assert not unbuilt, f"pages of _toc.yml missing from the build: {unbuilt}"
    figures = page_figures()
    assert figures, "no page has an interactive figure (tests/test_book_figures.py lists them)"
    FIGURE_ARTIFACTS.mkdir(parents=True, exist_ok=True)
    visited, problems, requests = asyncio.run(read_book(server, pages, figures))
    assert sorted(visited) == sorted(pages), "a page was left out or opened twice"
    # nothing may leave the local server: such requests are recorded (offline_browser) and fail
    # at the proxy of CHROMIUM_ARGS
    outside = {
        url
        for url in requests
        if urlsplit(url).scheme not in ("data", "blob", "about") and not url.startswith(server)
    }
    problems.extend(f"request outside the book: {url}" for url in sorted(outside))
    mathjax = [u for u in requests if "/_static/mathjax/" in u]
    if not any(u.split("?")[0].endswith("/tex-chtml.js") for u in mathjax):
        problems.append("MathJax was not loaded from the book")
    if not any(".woff" in u for u in mathjax):
        problems.append("MathJax fonts were not loaded from the book")
    assert not problems, "\n".join(problems[:40])


@functools.cache
def gzip_size(path: Path) -> int:
    """The size of `path` as a web server sends it compressed (gzip, level 6)."""
    return len(gzip.compress(path.read_bytes(), 6))


def page_weight(rel: str, urls: list[str], server: str) -> list[str]:
    """The page's HTML and everything it loaded, in bytes gzip-compressed, under PAGE_LIMIT."""
    files = {HTML / unquote(urlsplit(u).path).lstrip("/") for u in urls if u.startswith(server)}
    files = {f for f in files if f.is_file()}
    raw = sum(f.stat().st_size for f in files)
    sent = sum(gzip_size(f) for f in files)
    print(f"{rel}: html {(HTML / rel).stat().st_size} B, loads {raw} B ({sent} B gzip)")
    problems = []
    if (HTML / rel).stat().st_size >= PAGE_LIMIT:
        problems.append(f"{rel}: the page is {(HTML / rel).stat().st_size} bytes")
    if sent >= PAGE_LIMIT:
        problems.append(f"{rel}: loads {sent} bytes compressed ({raw} raw)")
    return problems


def broken_links(hrefs: list[str], server: str) -> list[str]:
    """Internal links whose file or #anchor does not exist in _build/html."""
    broken = []
    for href in hrefs:
        if not href.startswith(server):
            continue  # external: launch buttons, repository, DOIs (not requested)
        parts = urlsplit(href)
        rel = unquote(parts.path).lstrip("/")
        target = HTML / rel
        if rel == "" or target.is_dir():
            target = target / "index.html"
        if not target.is_file():
            broken.append(f"broken link {href}")
            continue
        anchor = unquote(parts.fragment)
        if anchor and target.suffix == ".html" and anchor not in ids_of(target):
            broken.append(f"missing anchor {href}")
    return broken


# --------------------------------------------------------------------------- interactive figures
# (book/_ext/figure3d.py) on the load of their page: each draws (a WebGL canvas with content, no
# console error), turns when dragged and zooms when scrolled (the camera changes), its slider
# changes the drawn data to the frame of its step, its static image (for print and readers
# without JavaScript) is there. A screenshot of each: tests/artifacts/figures/<figure>.png. The
# numbers of the figures, their pages' weight rule and plotly.js: tests/test_book_figures.py.

# the state of a figure: the fields asked for (the drawn data are large)
FIGURE_STATE_JS = """
([id, fields]) => {
  const figure = document.getElementById(id);
  const gd = figure.querySelector('.figure3d-plot');
  const slider = gd._fullLayout.sliders[0];
  const state = {
    canvas: () => {
      const canvas = gd.querySelector('canvas');
      return canvas ? [canvas.width, canvas.height] : null;
    },
    eye: () => {
      const eye = gd._fullLayout.scene._scene.getCamera().eye;  // the live camera
      return [eye.x, eye.y, eye.z];
    },
    active: () => slider.active,
    steps: () => slider.steps.length,
    data: () => gd.data.map(
      t => [Array.from(t.x || []), Array.from(t.y || []), Array.from(t.z || [])]),
  };
  return Object.fromEntries(fields.map(f => [f, state[f]()]));
}
"""

# Waits (up to `ms`) until the live camera differs from `eye` (its distance from the origin, if
# `radial`) and was the same on two frames running; returns nothing (the test reads the camera).
CAMERA_MOVED_JS = """
async ([id, eye, radial, ms]) => {
  const gd = document.getElementById(id).querySelector('.figure3d-plot');
  const now = () => {
    const e = gd._fullLayout.scene._scene.getCamera().eye;
    return [e.x, e.y, e.z];
  };
  const norm = v => Math.hypot(...v);
  const moved = v => radial ? Math.abs(norm(v) - norm(eye)) > 1e-3 * norm(eye)
                            : v.some((x, i) => Math.abs(x - eye[i]) > 1e-3);
  const until = performance.now() + ms;
  let last = null;
  while (performance.now() < until) {
    await new Promise(done => requestAnimationFrame(done));
    const seen = now();
    if (moved(seen) && last && seen.every((x, i) => x === last[i])) return;
    last = seen;
  }
}
"""

# Waits (up to `ms`) until the slider is off step `start` and the drawn traces are those of the
# frame of its step (plotly's copy of the spec's frames), on two frames running.
SLIDER_MOVED_JS = """
async ([id, start, ms]) => {
  const gd = document.getElementById(id).querySelector('.figure3d-plot');
  const same = (a, b) => a.length === b.length && a.every(
    (x, i) => x === b[i] || (x == null && b[i] == null) || Math.abs(x - b[i]) < 1e-9);
  const shown = () => {
    const active = gd._fullLayout.sliders[0].active;
    const frame = gd._transitionData._frames[active];
    return active !== start && Boolean(frame) && frame.traces.every(
      (index, k) => ['x', 'y', 'z'].every(
        c => same(Array.from(gd.data[index][c] || []), frame.data[k][c] || [])));
  };
  const until = performance.now() + ms;
  let before = false;
  while (performance.now() < until) {
    await new Promise(done => requestAnimationFrame(done));
    const now = shown();
    if (now && before) return;
    before = now;
  }
}
"""

STATIC_JS = """
(id) => {
  const figure = document.getElementById(id);
  const img = figure.querySelector('img.figure3d-static');
  const plot = figure.querySelector('.figure3d-plot');
  return {alt: img.alt, loaded: img.complete && img.naturalWidth > 0,
          img: getComputedStyle(img).display, plot: getComputedStyle(plot).display,
          caption: figure.querySelector('figcaption').textContent,
          label: plot.getAttribute('aria-label')};
}
"""


def xyz(trace: dict) -> np.ndarray:
    """The points of a trace, (n, 3); null (a gap) as NaN."""
    return np.array([trace[c] for c in "xyz"], dtype=float).T


def distinct_colours(png: bytes) -> int:
    """The number of distinct RGB colours of a PNG image."""
    rgb = np.asarray(PIL.Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.uint32)
    return len(np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2]))


async def check_figure(page: Page, rel: str, name: str) -> list[str]:
    """What is wrong with figure `name` of the page open in `page` (at the desktop width)."""
    fid = f"figure3d-{name}"
    where = f"{rel}#{fid}"
    await page.wait_for_selector(f"#{fid}.figure3d-drawn")
    plot = page.locator(f"#{fid} .figure3d-plot")
    await plot.scroll_into_view_if_needed()
    problems = []
    before = await page.evaluate(FIGURE_STATE_JS, [fid, ["canvas", "eye", "active", "steps"]])
    if not before["canvas"] or min(before["canvas"]) < 100:
        problems.append(f"{where}: no canvas drawn ({before['canvas']})")
    colours = await drawn_colours(page, plot, FIGURE_ARTIFACTS / f"{name}.png")
    if colours < MIN_COLOURS:
        problems.append(f"{where}: the figure is blank ({colours} colours)")
    static = await page.evaluate(STATIC_JS, fid)
    if not (static["loaded"] and static["alt"] and static["alt"] == static["label"]):
        problems.append(f"{where}: static image or alt text missing: {static}")
    if static["img"] != "none" or static["plot"] == "none" or len(static["caption"]) < 40:
        problems.append(f"{where}: on screen, the plot shows and the static image does not")

    # drag to turn: the camera moves
    box = await plot.bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] * 0.45
    await page.mouse.move(cx, cy)
    await page.mouse.down()
    await page.mouse.move(cx + 150, cy + 40)  # one step: each redraws the scene, in software
    await page.mouse.up()
    await page.evaluate(CAMERA_MOVED_JS, [fid, before["eye"], False, WAIT_MS])
    turned = await page.evaluate(FIGURE_STATE_JS, [fid, ["eye"]])
    if np.allclose(turned["eye"], before["eye"], atol=1e-3):
        problems.append(f"{where}: dragging did not turn the figure (eye {turned['eye']})")
    # scroll to zoom: the camera's distance changes
    await page.mouse.wheel(0, -400)
    await page.evaluate(CAMERA_MOVED_JS, [fid, turned["eye"], True, WAIT_MS])
    zoomed = await page.evaluate(FIGURE_STATE_JS, [fid, ["eye", "data"]])
    if np.isclose(np.linalg.norm(zoomed["eye"]), np.linalg.norm(turned["eye"]), rtol=1e-3):
        problems.append(f"{where}: scrolling did not zoom (eye {zoomed['eye']})")

    # the slider: a click on its rail moves it to another step, and the drawn data change to
    # those of the step's frame in the page's figure JSON
    rail = await page.locator(f"#{fid} .slider-rail-rect").bounding_box()
    target = 0.9 if before["active"] < before["steps"] / 2 else 0.1
    await page.mouse.click(rail["x"] + target * rail["width"], rail["y"] + rail["height"] / 2)
    await page.evaluate(SLIDER_MOVED_JS, [fid, before["active"], WAIT_MS])
    moved = await page.evaluate(FIGURE_STATE_JS, [fid, ["active", "data"]])
    if moved["active"] == before["active"]:
        problems.append(f"{where}: the slider did not move (step {moved['active']})")
    elif moved["data"] == zoomed["data"]:
        problems.append(f"{where}: the slider moved but the figure's data did not change")
    else:
        step = figure_spec(rel, name)["frames"][moved["active"]]
        for index, trace in zip(step["traces"], step["data"], strict=True):
            shown = np.array(moved["data"][index], dtype=float)
            if not np.allclose(shown, xyz(trace).T, equal_nan=True):
                problems.append(f"{where}: trace {index} is not the slider's frame")

    # printed: the static image instead of the canvas
    await page.emulate_media(media="print")
    printed = await page.evaluate(STATIC_JS, fid)
    await page.emulate_media(media="screen")
    if printed["img"] == "none" or printed["plot"] != "none":
        problems.append(f"{where}: printed, the static image does not replace the plot")
    await page.mouse.move(0, 0)  # off the figure: no hover label left on the page
    return problems


async def drawn_colours(page: Page, plot: Locator, path: Path, timeout: float = 30.0) -> int:
    """The distinct colours of a screenshot of the plot (saved to `path`), taken again until
    there are MIN_COLOURS or `timeout` seconds have passed (the scene's first frames)."""
    deadline = time.monotonic() + timeout
    while True:
        colours = distinct_colours(await plot.screenshot(path=str(path)))
        if colours >= MIN_COLOURS or time.monotonic() > deadline:
            return colours
        await page.wait_for_timeout(200)


CACHED_PAGE = """\
---
jupytext:
  text_representation: {{format_name: myst}}
kernelspec: {{name: python3, display_name: Python 3}}
---
# A page

{prose}

```{{code-cell}} ipython3
print(6 * 7)
```
"""


# The builds of the test below, in one Python (Sphinx and myst-nb imported once, not once a build,
# and jsonschema's grammars left out as grader/__init__.py does: most of a build's time). From
# stdin (JSON), each build's conf.py and page: written, built, its executed notebook copied to
# <notebook>.<n>. myst-nb's cache client is put back as imported before each build: the extension
# patches it for the process, and a build without the extension must see myst-nb alone, as a
# process of its own would.
SPHINX_BUILDS = """
import json, shutil, sys
sys.modules.setdefault("rfc3987_syntax", None)
from myst_nb.core.execute.cache import NotebookClientCache
from sphinx.cmd.build import build_main
source, out, executed = sys.argv[1:4]
start_client = NotebookClientCache.start_client
for n, (conf, page) in enumerate(json.load(sys.stdin)):
    open(f"{source}/conf.py", "w").write(conf)
    open(f"{source}/index.md", "w").write(page)
    NotebookClientCache.start_client = start_client
    if build_main(["-q", "-b", "html", source, out]):
        sys.exit(f"build {n} failed")
    shutil.copy(executed, f"{executed}.{n}")
"""


def test_a_rebuild_from_the_execution_cache_writes_the_executed_notebook(tmp_path: Path) -> None:
    """A rebuild after an edit of a notebook's prose alone takes its outputs from the cache
    (execute_notebooks: cache); the notebook written for the reader (jupyter_execute/ and the
    .ipynb download) must still carry them. myst-nb 1.4.0 writes the unexecuted notebook then:
    shown here without book/_ext/cached_notebooks.py, fixed with it (if myst-nb fixes it, the
    second assertion fails and the extension can go). Three builds of a one-page project, in
    one Python (SPHINX_BUILDS)."""
    source, out = tmp_path / "src", tmp_path / "out"
    source.mkdir()
    # myst-nb writes the executed notebook beside the HTML folder, as _build/jupyter_execute
    executed = tmp_path / "jupyter_execute" / "index.ipynb"

    def conf(fixed: bool) -> str:
        extensions = ["myst_nb", *(["cached_notebooks"] if fixed else [])]
        return (
            f"import sys\nsys.path.insert(0, {str(BOOK / '_ext')!r})\n"
            f"extensions = {extensions!r}\nnb_execution_mode = 'cache'\n"
            f"nb_execution_cache_path = {str(tmp_path / 'cache')!r}\n"
        )

    builds = [("First words.", True), ("Other words.", False), ("Third words.", True)]
    done = subprocess.run(
        [sys.executable, "-c", SPHINX_BUILDS, str(source), str(out), str(executed)],
        input=json.dumps([[conf(fixed), CACHED_PAGE.format(prose=p)] for p, fixed in builds]),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr

    def outputs(n: int) -> list[str]:
        nb = nbformat.read(f"{executed}.{n}", as_version=4)
        return [o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs]

    assert outputs(0) == ["42\n"]  # executed: a cache miss
    assert outputs(1) == []  # cache hit, the bug
    assert outputs(2) == ["42\n"]  # cache hit, fixed
    assert "42" in (out / "index.html").read_text()
