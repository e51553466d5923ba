"""The pages of the book, read from ``_toc.yml`` with the parser Jupyter Book itself uses
(sphinx-external-toc): the tests take the book's pages and derivation notebooks from here and
list none of them.

A table-of-contents entry ``book/<name>`` is a page, ``book/<name>.md``; an entry
``notebooks/derivations/<name>`` is a derivation notebook, ``notebooks/derivations/<name>.md``.
Both are MyST Markdown notebooks. ``toc_problems`` says what does not agree between the table
of contents and the two folders.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sphinx_external_toc.parsing import parse_toc_yaml

ROOT = Path(__file__).resolve().parents[1]
PAGE_FOLDER = "book"
DERIVATION_FOLDER = "notebooks/derivations"
SUFFIX = ".md"
NOT_PAGES = {"README.md"}  # the folders' own documentation, not part of the book


@dataclass(frozen=True)
class Toc:
    """The table of contents of the book under ``root``: its entries in reading order."""

    root: Path
    file_format: str  # "jb-book": parts of chapters, with sections
    docnames: tuple[str, ...]  # "book/intro", "notebooks/derivations/05-logarithm", ...

    @property
    def root_page(self) -> str:
        """The docname of the first page (the book's ``index.html`` redirects to it)."""
        return self.docnames[0]

    def in_folder(self, folder: str) -> list[str]:
        """The names (no folder, no suffix) of the entries directly inside ``folder``."""
        return [d.rpartition("/")[2] for d in self.docnames if d.rpartition("/")[0] == folder]

    @property
    def pages(self) -> list[str]:
        """The book's pages: ``book/<name>.md``, in the order of the table of contents."""
        return self.in_folder(PAGE_FOLDER)

    @property
    def derivations(self) -> list[str]:
        """The derivation notebooks: ``notebooks/derivations/<name>.md``, in toc order."""
        return self.in_folder(DERIVATION_FOLDER)


def read_toc(root: Path = ROOT) -> Toc:
    """The entries of ``root/_toc.yml``: the root page, then each entry's sections, depth first."""
    site_map = parse_toc_yaml(root / "_toc.yml")
    ordered: list[str] = []

    def visit(docname: str) -> None:
        name = docname.removesuffix(SUFFIX)
        if name in ordered:
            return
        ordered.append(name)
        for subtree in site_map[docname].subtrees:
            for item in subtree.items:
                if isinstance(item, str):  # a document (globs and URLs are not pages)
                    visit(item)

    visit(site_map.root.docname)
    return Toc(root, site_map.file_format, tuple(ordered))


def source_files(root: Path, folder: str) -> list[str]:
    """The names (no suffix) of the MyST files of ``root/folder`` that would be book pages."""
    return sorted(p.stem for p in (root / folder).glob(f"*{SUFFIX}") if p.name not in NOT_PAGES)


def toc_problems(root: Path = ROOT) -> list[str]:
    """One line per disagreement between ``_toc.yml`` and the page folders of ``root``."""
    toc = read_toc(root)
    problems = []
    folders = (PAGE_FOLDER, DERIVATION_FOLDER)
    for docname in toc.docnames:
        if docname.rpartition("/")[0] not in folders:
            problems.append(
                f"_toc.yml lists {docname}, which is neither a page ({PAGE_FOLDER}/<name>) "
                f"nor a derivation notebook ({DERIVATION_FOLDER}/<name>)"
            )
        elif not (root / f"{docname}{SUFFIX}").is_file():
            problems.append(f"_toc.yml lists {docname}, but there is no {docname}{SUFFIX}")
    for folder in folders:
        listed = set(toc.in_folder(folder))
        for name in source_files(root, folder):
            if name not in listed:
                problems.append(
                    f"{folder}/{name}{SUFFIX} is not in _toc.yml: add a line "
                    f"`- file: {folder}/{name}` (the book leaves out files it does not list)"
                )
    return problems
