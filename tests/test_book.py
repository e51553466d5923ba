"""Checks of the HTML book.

The pages and derivation notebooks are those of `_toc.yml` (read by tests/book_toc.py): no test
lists them, and a page of `book/` or a notebook of `notebooks/derivations/` missing from
`_toc.yml` (or an entry without its file) fails a test. Static checks read the sources
(`_config.yml`, `_toc.yml`, the pages). The browser test
serves the built book (`_build/html`, made by `make book`; another build with
``SO3_BOOK_HTML=<folder>/_build/html``) on 127.0.0.1, opens every page in headless Chromium once
and checks what a reader would see: typeset math, loaded images, working internal links, no
console error, nothing fetched from outside the local server, no solution code anywhere, no
display formula wider than the text column at a desktop width, and, the same load resized, no
text wider than a phone's screen (Reader.visit). The pages with an interactive figure get these
checks in tests/test_book_figures.py, on the load that checks their figures.
"""

from __future__ import annotations

import ast
import contextlib
import functools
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
from collections.abc import Callable
from html.parser import HTMLParser
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import jupytext
import nbformat
import pytest
import yaml
from playwright.sync_api import sync_playwright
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


MATH_CHECK_JS = """
async () => {
  // right after the load event: MathJax (a deferred script) has started; its startup promise
  // is the first typesetting of the page
  const started = () => window.MathJax && MathJax.startup && MathJax.startup.promise;
  const until = performance.now() + 20000;
  while (document.querySelector('.math') && !started() && performance.now() < until) {
    await new Promise(done => setTimeout(done, 50));
  }
  if (started()) await MathJax.startup.promise;
  const math = Array.from(document.querySelectorAll('.math'));
  const untypeset = math.filter(el => !el.querySelector('mjx-container')).length;
  return {
    version: window.MathJax ? MathJax.version : null,
    math: math.length,
    containers: document.querySelectorAll('mjx-container').length,
    untypeset: untypeset,
    merrors: document.querySelectorAll('mjx-merror').length,
  };
}
"""

WIDE_DISPLAYS_JS = """
async () => {
  if (!(window.MathJax && MathJax.startup && MathJax.startup.document)) return [];
  await MathJax.startup.promise;
  await document.fonts.ready;  // MathJax's fonts, which it requests as it typesets
  const tex = new Map();
  for (const item of MathJax.startup.document.math) {
    if (item.display) tex.set(item.typesetRoot, item.math);
  }
  // each display formula (its own box: the mjx-container, beside the equation number)
  return Array.from(document.querySelectorAll('mjx-container[display="true"]'))
    .map(box => {
      const math = box.querySelector(':scope > mjx-math') || box;
      const width = Math.max(box.scrollWidth, math.getBoundingClientRect().width);
      const source = (tex.get(box) || box.textContent).trim().replace(/\\s+/g, ' ');
      return {width: Math.round(width), box: box.clientWidth, tex: source.slice(0, 80)};
    })
    .filter(d => d.width > d.box + 1);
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

IMAGES_JS = """
async () => {
  const imgs = Array.from(document.images);
  imgs.forEach(img => { img.loading = 'eager'; });
  await Promise.all(imgs.map(img => img.decode().catch(() => null)));
  return imgs.map(img => ({src: img.src, ok: img.complete && img.naturalWidth > 0}));
}
"""


class QuietNetwork:
    """The requests of a browser context, to wait until none is open nor was for a while.

    Playwright's "networkidle" load state comes from Chromium's lifecycle events, and with
    request routing (which the test used then) it now and then failed to arrive after a page
    whose requests all finished (it timed out on about one run in two on a busy machine)."""

    def __init__(self, context: object, quiet: float = 0.5) -> None:
        self.pending: dict[object, str] = {}
        self.last = time.monotonic()
        self.quiet = quiet
        context.on("request", self._opened)
        context.on("requestfinished", self._closed)
        context.on("requestfailed", self._closed)

    def _opened(self, request: object) -> None:
        self.pending[request] = request.url
        self.last = time.monotonic()

    def _closed(self, request: object) -> None:
        self.pending.pop(request, None)
        self.last = time.monotonic()

    def open(self) -> list[str]:
        return sorted(self.pending.values())

    def wait(self, page: object, timeout: float = 30.0) -> bool:
        """True once no request has been open for `quiet` seconds; False after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            page.wait_for_timeout(10)  # a round trip: Playwright delivers the request events
            if not self.pending and time.monotonic() - self.last >= self.quiet:
                return True
            if time.monotonic() > deadline:
                return False
            page.wait_for_timeout(90)


@contextlib.contextmanager
def offline_browser(prefix: str):
    """Debian's Chromium, headless, on a fresh profile at the desktop size, and the list of
    every URL it requests: nothing leaves the local server (a request to another host fails at
    the proxy of CHROMIUM_ARGS, and is still in the list). No request routing, which would
    switch the browser's cache off and load MathJax and plotly.js again for every page."""
    requests: list[str] = []
    profile = tempfile.mkdtemp(prefix=prefix)
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                profile,
                executable_path=str(CHROMIUM),
                headless=True,
                args=CHROMIUM_ARGS,
                viewport=DESKTOP,
            )
            context.on("request", lambda r: requests.append(r.url))
            yield context, requests
            context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def figure_pages() -> list[str]:
    """The built pages with an interactive 3-D figure (relative to _build/html): opened by
    tests/test_book_figures.py, which makes the checks of Reader.visit on its load of them."""
    return [
        path.relative_to(HTML).as_posix()
        for path in built_pages()
        if 'class="figure3d"' in path.read_text(errors="replace")
    ]


class Reader:
    """One tab of offline_browser, and what it records: console errors and uncaught exceptions
    of the page, and responses with an error status (a missing file of the book)."""

    def __init__(self, context: object, server: str) -> None:
        self.server = server
        self.network = QuietNetwork(context)
        self.failures: list[str] = []
        context.on(
            "response",
            lambda r: self.failures.append(f"{r.status} {r.url}") if r.status >= 400 else None,
        )
        self.page = context.new_page()
        self.console: list[str] = []
        self.page.on(
            "console", lambda m: self.console.append(m.text) if m.type == "error" else None
        )
        self.page.on("pageerror", lambda e: self.console.append(f"uncaught: {e}"))
        self.solution = [squash(line) for line in solution_lines()]

    def visit(self, rel: str, more: Callable[[], list[str]] | None = None) -> list[str]:
        """Opens the page at the desktop width and returns what a reader would find wrong:
        math not typeset, an image not loaded, a console error, solution code, a broken
        internal link, a display formula wider than the text column; then `more()` (checks of
        the same load, at the desktop width), then the phone layout (NARROW_JS), after a
        resize of the same load. A screenshot of a page with a problem goes to
        tests/artifacts/. Back on a blank page at the desktop width after."""
        page = self.page
        self.console.clear()
        page.goto(self.server + rel, wait_until="load")
        problems: list[str] = []
        if rel == "index.html":  # a redirect to the root page
            if not self.network.wait(page):
                problems.append(f"{rel}: requests still open: {self.network.open()}")
            page.wait_for_url(re.compile(rf".*/{re.escape(TOC.root_page)}\.html$"))
            self._leave()
            return problems
        math = page.evaluate(MATH_CHECK_JS)
        has_math = math["math"] > 0
        if has_math and not str(math["version"]).startswith("3."):
            problems.append(f"{rel}: MathJax version {math['version']}")
        if has_math and (math["containers"] == 0 or math["untypeset"]):
            problems.append(f"{rel}: {math['untypeset']} of {math['math']} not typeset")
        if math["merrors"]:
            problems.append(f"{rel}: {math['merrors']} MathJax errors")
        text = page.inner_text("body")
        if "Math input error" in text:
            problems.append(f"{rel}: 'Math input error'")
        for image in page.evaluate(IMAGES_JS):
            if not image["ok"]:
                problems.append(f"{rel}: image not loaded {image['src']}")
        html_now = page.content()
        for marker in FORBIDDEN_MARKERS:
            if marker in html_now:
                problems.append(f"{rel}: contains {marker!r}")
        flat = squash(text)
        problems.extend(f"{rel}: solution line {s!r}" for s in self.solution if s in flat)
        hrefs = page.eval_on_selector_all("a[href]", "els => els.map(a => a.href)")
        problems.extend(f"{rel}: {b}" for b in broken_links(hrefs, self.server))
        for wide in page.evaluate(WIDE_DISPLAYS_JS):
            problems.append(
                f"{rel}: display {wide['width']}px wide in a {wide['box']}px column "
                f"at {DESKTOP['width']}px: {wide['tex']}"
            )
        if more is not None:
            problems.extend(more())
        if problems:
            self._screenshot(rel, "")
        page.set_viewport_size(PHONE)
        narrow = page.evaluate(NARROW_JS)
        problems.extend(f"{rel}: at {PHONE['width']}px, {p}" for p in narrow)
        if narrow:
            self._screenshot(rel, "-phone")
        # what the page still loads (nothing, mostly: the checks above took their time)
        if not self.network.wait(page):
            problems.append(f"{rel}: requests still open: {self.network.open()}")
        problems.extend(f"{rel}: console error {c}" for c in self.console)
        self._leave()
        return problems

    def _screenshot(self, rel: str, suffix: str) -> None:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        self.page.screenshot(path=str(ARTIFACTS / (rel.replace("/", "__") + suffix + ".png")))

    def _leave(self) -> None:
        """A blank page, then the desktop width: a page resized back would lay its math out
        (and draw its figures) again, for nothing."""
        self.page.goto("about:blank")
        self.page.set_viewport_size(DESKTOP)

    def failed(self) -> list[str]:
        return [f"failed request: {failure}" for failure in self.failures]


def test_book_in_headless_chromium(server: str) -> None:
    """Every built page, each once, as Reader.visit checks it (the pages with an interactive
    figure: on the load of tests/test_book_figures.py, which makes the same checks); nothing
    fetched from outside 127.0.0.1, MathJax and its fonts from the book."""
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    pages = built_pages()
    opened = {path.relative_to(HTML).with_suffix("").as_posix() for path in pages}
    unbuilt = [docname for docname in TOC.docnames if docname not in opened]
    assert not unbuilt, f"pages of _toc.yml missing from the build: {unbuilt}"
    figures = figure_pages()
    assert figures, "no page has an interactive figure (tests/test_book_figures.py checks them)"
    problems: list[str] = []
    with offline_browser("book-chromium-") as (context, requests):
        # nothing may leave the local server: such requests are recorded (offline_browser) and fail
        # at the proxy of CHROMIUM_ARGS
        reader = Reader(context, server)
        for path in pages:
            rel = path.relative_to(HTML).as_posix()
            if rel not in figures:
                problems.extend(reader.visit(rel))
    outside = [
        url
        for url in requests
        if urlsplit(url).scheme not in ("data", "blob", "about")
        and urlsplit(url).hostname != "127.0.0.1"
    ]
    problems.extend(f"request left 127.0.0.1: {url}" for url in sorted(set(outside)))
    problems.extend(reader.failed())
    mathjax = [u for u in requests if "/_static/mathjax/" in u]
    if not any(u.split("?")[0].endswith("/tex-chtml.js") for u in mathjax):
        problems.append("MathJax was not loaded from the book")
    if not any(".woff" in u for u in mathjax):
        problems.append("MathJax fonts were not loaded from the book")
    assert not problems, "\n".join(problems[:40])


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
