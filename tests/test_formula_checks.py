"""Every display formula of the book names the check that verifies it.

The book promises that each formula it displays is checked, in a derivation notebook or by an
assertion in a code cell. ``tests/formula_checks.yml`` is the catalogue that keeps the promise
checkable: it maps every display formula of the book's pages (the ``book/`` entries of
``_toc.yml``, read by tests/book_toc.py; ``$$ ... $$`` blocks, ``{math}``
directives and amsmath environments, also inside ``{prf:...}`` and other directives) to one or
more named checks, and the tests below fail when a formula has no entry, when an entry matches
no formula (or several), and when a named check does not exist or asserts nothing. They parse
text only; the book build and tests/test_derivations.py run the checks themselves.

A formula is named by its label (``$$ ... $$ (eq-name)``, ``:label:`` of ``{math}``), or, if it
has none, by ``formula``: a piece of its LaTeX that occurs in exactly one display formula of the
page. A check is written as

- ``notebook: <name>#<cell name>``: a code cell of ``notebooks/derivations/<name>.md``,
  named by its first tag;
- ``page: <page>#<tag>``: a code cell of ``book/<page>.md`` carrying the tag ``<tag>``;
- ``test: tests/<file>.py::<function>``: a test function;

and the notebook or page cell must contain an ``assert``.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import jupytext
import yaml

from tests.book_toc import DERIVATION_FOLDER, PAGE_FOLDER, read_toc

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = ROOT / "tests" / "formula_checks.yml"

FENCE = re.compile(r"^\s*(`{3,}|~{3,})\s*(.*?)\s*$")
LABEL_AFTER = re.compile(r"^\s*\(([\w:.-]+)\)\s*$")
MATH_LABEL = re.compile(r"^\s*:label:\s*(\S+)\s*$")
OPTION = re.compile(r"^\s*:[\w-]+:")
BEGIN = re.compile(r"^\s*\\begin\{([\w*]+)\}")
TAGS = re.compile(r"^\s*:tags:\s*\[(.*)\]\s*$")


@dataclass(frozen=True)
class Formula:
    """One display formula of a page: where it starts, its label (or None) and its LaTeX."""

    page: str
    line: int
    label: str | None
    tex: str

    def where(self) -> str:
        return f"book/{self.page}:{self.line} ({self.label or 'no label'})"


def display_formulas(page: str, text: str) -> list[Formula]:
    """Every display formula of the MyST page ``text``, code blocks and code cells left out."""
    lines = text.splitlines()
    found: list[Formula] = []
    stack: list[tuple[str, str]] = []  # open fences: (fence, "code" | "math" | "directive")
    math: dict = {}
    i = 0
    while i < len(lines):
        line = lines[i]
        fence = FENCE.match(line)
        inner = stack[-1][1] if stack else None
        if fence:
            marks, info = fence.groups()
            if inner in ("code", "math"):
                if info == "" and marks.startswith(stack[-1][0]):
                    stack.pop()
                    if inner == "math":
                        found.append(Formula(page, math["line"], math["label"], math["tex"]))
                elif inner == "math":
                    math["tex"] += line + "\n"
            elif info == "" and stack:
                stack.pop()  # closes a directive
            elif info.startswith("{math}"):
                stack.append((marks, "math"))
                math = {"line": i + 1, "label": None, "tex": ""}
            elif info.startswith("{code-cell}") or not info.startswith("{"):
                stack.append((marks, "code"))
            else:
                stack.append((marks, "directive"))  # {prf:...}, {note}, ...: parse inside
            i += 1
            continue
        if inner == "code":
            i += 1
            continue
        if inner == "math":
            label = MATH_LABEL.match(line)
            if label:
                math["label"] = label.group(1)
            elif not OPTION.match(line):
                math["tex"] += line + "\n"
            i += 1
            continue
        stripped = line.strip()
        if stripped.startswith("$$"):
            rest = stripped[2:]
            if "$$" in rest:  # $$ ... $$ on one line
                tex, _, tail = rest.partition("$$")
                label = LABEL_AFTER.match(tail)
                found.append(Formula(page, i + 1, label.group(1) if label else None, tex))
                i += 1
                continue
            start, tex = i, rest + "\n"
            i += 1
            while i < len(lines) and not lines[i].strip().startswith("$$"):
                tex += lines[i] + "\n"
                i += 1
            tail = lines[i].strip()[2:] if i < len(lines) else ""
            label = LABEL_AFTER.match(tail)
            found.append(Formula(page, start + 1, label.group(1) if label else None, tex))
            i += 1
            continue
        if "$$" in line:  # display math in the middle of a line
            for tex in re.findall(r"\$\$(.+?)\$\$", line):
                found.append(Formula(page, i + 1, None, tex))
            i += 1
            continue
        begin = BEGIN.match(line)
        if begin:  # an amsmath environment outside $$
            end, start, tex = f"\\end{{{begin.group(1)}}}", i, ""
            while i < len(lines):
                tex += lines[i] + "\n"
                i += 1
                if end in tex:
                    break
            found.append(Formula(page, start + 1, None, tex))
            continue
        i += 1
    return found


def book_pages() -> dict[str, str]:
    """{file name: text} of the book's pages, those of _toc.yml (an entry without its file is
    reported by tests/test_book.py and left out here)."""
    pages = {}
    for page in read_toc(ROOT).pages:
        path = ROOT / PAGE_FOLDER / f"{page}.md"
        if path.is_file():
            pages[path.name] = path.read_text()
    return pages


def load_catalogue() -> dict[str, list[dict]]:
    catalogue = yaml.safe_load(CATALOGUE.read_text())
    assert isinstance(catalogue, dict), "formula_checks.yml must map page names to lists"
    return catalogue


def page_cell_tags(text: str) -> dict[str, list[str]]:
    """{tag: [source of each code cell with that tag]} for a MyST page."""
    cells: dict[str, list[str]] = {}
    for block in re.findall(r"^```\{code-cell\}[^\n]*\n(.*?)^```\s*$", text, re.M | re.S):
        tags: list[str] = []
        for line in block.splitlines():
            match = TAGS.match(line)
            if match:
                tags = [t.strip().strip("'\"") for t in match.group(1).split(",")]
        for tag in tags:
            cells.setdefault(tag, []).append(block)
    return cells


def notebook_cells(name: str, root: Path = ROOT) -> dict[str, str]:
    """{cell name (first tag): source} of the code cells of a derivation notebook."""
    path = root / DERIVATION_FOLDER / f"{name}.md"
    if not path.is_file():
        return {}
    nb = jupytext.read(path, fmt="md:myst")
    return {
        cell.metadata["tags"][0]: cell.source
        for cell in nb.cells
        if cell.cell_type == "code" and cell.metadata.get("tags")
    }


def has_assert(source: str) -> bool:
    return any(isinstance(node, ast.Assert) for node in ast.walk(ast.parse(source)))


def check_problem(check: str, root: Path = ROOT) -> str | None:
    """None if the named check exists and asserts something, else what is wrong with it (the
    pages, notebooks and tests are those of the repository at ``root``)."""
    kind, _, target = check.partition(":")
    target = target.strip()
    if kind == "notebook":
        name, _, cell_id = target.partition("#")
        cells = notebook_cells(name, root)
        if not cells:
            return f"no derivation notebook {name}.md"
        if cell_id not in cells:
            return f"no code cell named {cell_id!r} in {name}.md"
        return None if has_assert(cells[cell_id]) else f"cell {cell_id!r} asserts nothing"
    if kind == "page":
        page, _, tag = target.partition("#")
        path = root / PAGE_FOLDER / f"{page}.md"
        if not path.is_file():
            return f"no page book/{page}.md"
        blocks = page_cell_tags(path.read_text()).get(tag)
        if blocks is None:
            return f"no code cell tagged {tag!r} in book/{page}.md"
        if len(blocks) > 1:
            return f"{len(blocks)} code cells tagged {tag!r} in book/{page}.md"
        source = "\n".join(
            line for line in blocks[0].splitlines() if not line.lstrip().startswith(":")
        )
        return None if has_assert(source) else f"the cell tagged {tag!r} asserts nothing"
    if kind == "test":
        file, _, function = target.partition("::")
        path = root / file
        if not path.is_file() or not function.startswith("test"):
            return f"no test file {file} or not a test name {function!r}"
        tree = ast.parse(path.read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        return None if function in names else f"no function {function} in {file}"
    return f"unknown kind of check {kind!r} (notebook, page or test)"


def entry_matches(entry: dict, formula: Formula) -> bool:
    if "label" in entry:
        return formula.label == entry["label"]
    return str(entry["formula"]) in formula.tex


def unchecked_formulas(pages: dict[str, str], catalogue: dict[str, list[dict]]) -> list[str]:
    """One line per display formula with no catalogue entry, or with an entry naming no check."""
    problems = []
    for page, text in pages.items():
        entries = catalogue.get(page) or []
        for formula in display_formulas(page, text):
            matching = [e for e in entries if entry_matches(e, formula)]
            if not matching:
                snippet = " ".join(formula.tex.split())[:70]
                problems.append(f"{formula.where()} has no named check: {snippet}")
            elif len(matching) > 1:
                problems.append(f"{formula.where()} has {len(matching)} catalogue entries")
            elif not matching[0].get("checks"):
                problems.append(f"{formula.where()}: its entry names no check")
    return problems


def test_the_parser_finds_every_kind_of_display_formula() -> None:
    text = "\n".join(
        [
            "Text with $inline$ math.",
            "",
            "$$",
            "a = b",
            "$$ (eq-one)",
            "",
            "$$ c = d $$",
            "",
            "```{prf:lemma}",
            ":label: lemma-x",
            "",
            "$$",
            "e = f",
            "$$",
            "```",
            "",
            "```{math}",
            ":label: eq-two",
            "g = h",
            "```",
            "",
            "```{code-cell} ipython3",
            'print("$$ not math $$")',
            "```",
            "",
            "\\begin{align}",
            "i &= j",
            "\\end{align}",
        ]
    )
    found = display_formulas("x.md", text)
    assert [(f.label, " ".join(f.tex.split())) for f in found] == [
        ("eq-one", "a = b"),
        (None, "c = d"),
        (None, "e = f"),
        ("eq-two", "g = h"),
        (None, "\\begin{align} i &= j \\end{align}"),
    ]
    assert [f.line for f in found] == [3, 7, 12, 17, 26]


def test_every_display_formula_names_a_check() -> None:
    pages = book_pages()
    catalogue = load_catalogue()
    assert sum(len(display_formulas(p, t)) for p, t in pages.items()) > 30
    problems = unchecked_formulas(pages, catalogue)
    assert not problems, "add these to tests/formula_checks.yml:\n" + "\n".join(problems)


def test_a_formula_without_an_entry_is_reported() -> None:
    pages = book_pages()
    catalogue = load_catalogue()
    page = next(page for page in pages if catalogue.get(page))  # one whose formulas all have one
    extra = pages[page] + "\n\n$$\n[a]_\\times = -[a]_\\times^\\top + 0\n$$\n"
    assert unchecked_formulas({page: pages[page]}, catalogue) == []
    problems = unchecked_formulas({page: extra}, catalogue)
    assert len(problems) == 1 and "has no named check" in problems[0], problems


def test_every_catalogue_entry_matches_one_formula() -> None:
    pages = book_pages()
    problems = []
    for page, entries in load_catalogue().items():
        if page not in pages:
            problems.append(f"{page}: not a page of the book (a book/ entry of _toc.yml)")
            continue
        formulas = display_formulas(page, pages[page])
        for entry in entries:
            keys = {"label", "formula"} & set(entry)
            if len(keys) != 1 or not set(entry) <= {"label", "formula", "checks"}:
                problems.append(f"{page}: entry {entry} needs exactly one of label, formula")
                continue
            count = sum(entry_matches(entry, f) for f in formulas)
            if count != 1:
                problems.append(
                    f"{page}: {entry.get('label') or entry.get('formula')!r} "
                    f"matches {count} display formulas"
                )
    assert not problems, "\n".join(problems)


def test_every_named_check_exists_and_asserts() -> None:
    problems = []
    for page, entries in load_catalogue().items():
        for entry in entries:
            checks = entry.get("checks") or []
            assert isinstance(checks, list), f"{page}: checks of {entry} must be a list"
            for check in checks:
                problem = check_problem(str(check))
                if problem:
                    problems.append(
                        f"{page}, {entry.get('label') or entry.get('formula')}: {check}: {problem}"
                    )
    assert not problems, "\n".join(problems)


CHECKED_PAGE = """\
# A page

```{code-cell} ipython3
:tags: [check-sum]
assert 1 + 1 == 2
```

```{code-cell} ipython3
:tags: [remove-input]
print("a figure")
```
"""
CHECKED_NOTEBOOK = """\
# A derivation

```{code-cell} ipython3
:tags: [imports]
import math
```

```{code-cell} ipython3
:tags: [identity]
assert math.cos(0) == 1
```
"""


def test_a_missing_or_empty_check_is_reported(tmp_path: Path) -> None:
    """Each kind of check is found when it exists and asserts, and reported when it is missing
    or asserts nothing (in a repository made here: a page, a notebook and a test file)."""
    (tmp_path / PAGE_FOLDER).mkdir()
    (tmp_path / PAGE_FOLDER / "page.md").write_text(CHECKED_PAGE)
    (tmp_path / DERIVATION_FOLDER).mkdir(parents=True)
    (tmp_path / DERIVATION_FOLDER / "01-derivation.md").write_text(CHECKED_NOTEBOOK)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_it.py").write_text("def test_it():\n    assert True\n")
    for check in [
        "notebook: 01-derivation#identity",
        "page: page#check-sum",
        "test: tests/test_it.py::test_it",
    ]:
        assert check_problem(check, tmp_path) is None, check
    reported = {
        "notebook: 01-derivation#no-such-cell": "no code cell named 'no-such-cell'",
        "notebook: 99-missing#setup": "no derivation notebook 99-missing.md",
        "notebook: 01-derivation#imports": "cell 'imports' asserts nothing",
        "page: page#no-such-tag": "no code cell tagged 'no-such-tag'",
        "page: missing#check-sum": "no page book/missing.md",
        "page: page#remove-input": "the cell tagged 'remove-input' asserts nothing",
        "test: tests/test_it.py::test_no_such_function": "no function test_no_such_function",
        "test: tests/test_missing.py::test_it": "no test file tests/test_missing.py",
        "sympy: somewhere": "unknown kind of check 'sympy'",
    }
    for check, problem in reported.items():
        found = check_problem(check, tmp_path)
        assert found is not None and problem in found, (check, found)
