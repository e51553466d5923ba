"""Similar submissions of an assignment: a lead for a person to read, never a grade.

Only the students' answer cells are compared (the code they wrote), and the released skeleton of
those cells (the ``def`` lines, docstrings, ``# YOUR CODE HERE``) is boilerplate that never
counts. The comparison is copydetect's (``copydetect.CodeFingerprint``, ``compare_files``): the
code is tokenized by Pygments and every name becomes ``V`` (variables, attributes), ``F``
(functions) or ``O`` (classes), strings ``S``, comments and white space are dropped; the k-grams
of what is left are hashed and winnowed (Schleimer, Wilkerson and Aiken, *Winnowing: local
algorithms for document fingerprinting*, SIGMOD 2003), and two documents share the fingerprints
of the code they share, wherever it is. So renamed variables, changed comments and blank lines,
reordered functions and a helper inlined (the rest of the code still matches) do not hide a copy.

Why copydetect: it is made for exactly this (student code, boilerplate removal, the matching
parts located in the original text), small (NumPy and Pygments, both here already), kept
(releases since 2020), and written in Python, so it runs in this process on two cores; MOSS
is a web service (it would send the students' code away) and JPlag needs a Java runtime.

For each pair of students: ``score`` = the larger of the two shares of each student's
fingerprinted code that matches the other's (copydetect's two similarities, each the matched
tokens over that document's tokens after the boilerplate is removed). Pairs at or above
``THRESHOLD`` with at least ``MIN_MATCHED`` matched tokens are reported, with the cells that
match and the matching character ranges of each side.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

# k-gram length and winnowing window in filtered characters (copydetect's defaults are 25 and
# 30 - 25 + 1 = 6): any match of at least K + WINDOW - 1 = 30 characters is found.
K = 25
WINDOW = 6
# A pair is reported when at least this share of one student's own code matches the other's...
THRESHOLD = 0.8
# ...and the match is at least this many filtered characters (short canonical code such as
# one hat matrix is the same for everybody who gets it right).
MIN_MATCHED = 120
SEPARATOR = "\n\n"


@dataclass(frozen=True)
class Answers:
    """One student's answer cells: cell id -> the code in it."""

    student: str
    cells: dict[str, str]


@dataclass
class CellMatch:
    """One answer cell that matches: the code of each side and the matched (start, stop)
    character ranges in it."""

    cell: str
    code: tuple[str, str]
    marked: tuple[list[tuple[int, int]], list[tuple[int, int]]]

    def to_dict(self) -> dict:
        return {
            "cell": self.cell,
            "code": list(self.code),
            "marked": [[list(r) for r in side] for side in self.marked],
        }


@dataclass
class Pair:
    """Two students whose answers are similar, and where."""

    students: tuple[str, str]
    assignment: str
    score: float
    cells: list[CellMatch] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "students": list(self.students),
            "assignment": self.assignment,
            "score": round(self.score, 3),
            "cells": [c.to_dict() for c in self.cells],
        }


@dataclass
class _Document:
    answers: Answers
    text: str
    spans: list[tuple[str, int, int]]  # (cell id, start, stop) in text
    print: object  # copydetect.CodeFingerprint


def _document(answers: Answers, order: list[str]) -> tuple[str, list[tuple[str, int, int]]]:
    """The answer cells in the skeleton's order, one text, and where each cell is in it."""
    parts, spans, at = [], [], 0
    cells = [c for c in order if c in answers.cells]
    cells += sorted(c for c in answers.cells if c not in order)
    for cell in cells:
        code = answers.cells[cell]
        parts.append(code)
        spans.append((cell, at, at + len(code)))
        at += len(code) + len(SEPARATOR)
    return SEPARATOR.join(parts), spans


def stable_hash(kgram: str) -> int:
    """A k-gram's 64-bit hash that is the same in every process (BLAKE2b of its UTF-8)."""
    digest = hashlib.blake2b(kgram.encode("utf-8", "surrogatepass"), digest_size=8).digest()
    return int.from_bytes(digest, "little", signed=True)


def _fingerprint(text: str, window: int, boilerplate: np.ndarray | None = None):
    """copydetect's fingerprint of ``text`` without the ``boilerplate`` hashes.

    copydetect hashes its k-grams with Python's ``hash``, which differs from one process to the
    next (string hashing is salted, PYTHONHASHSEED): winnowing then keeps other k-grams, and the
    same class got other scores and matches on each run. Its module finds ``stable_hash``
    under that name instead, so a report is the same on every run.

    The boilerplate is removed here, not by copydetect: it drops boilerplate with
    ``np.intersect1d(..., assume_unique=True)`` over winnowed hashes that repeat when a
    cell repeats code, and then keeps some of them (copydetect 0.5.0)."""
    from copydetect import CodeFingerprint, utils
    from copydetect.utils import get_token_coverage

    utils.hash = stable_hash  # hashed_kgrams calls hash(string[offset:offset + k])

    found = CodeFingerprint("answers.py", K, window, language="python", fp=io.StringIO(text))
    if boilerplate is not None and len(boilerplate):
        drop = set(boilerplate.tolist())
        found.hashes = found.hashes - drop
        found.hash_idx = {h: i for h, i in found.hash_idx.items() if h not in drop}
        found.token_coverage = get_token_coverage(found.hash_idx, K, len(found.filtered_code))
    return found


def boilerplate_hashes(skeleton: dict[str, str]) -> np.ndarray:
    """Every k-gram hash of the released answer cells (window 1: all of them, as copydetect
    takes its boilerplate)."""
    hashes: set = set()
    whole, _ = _document(Answers("", skeleton), list(skeleton))  # and across the cells' joins
    for code in [*skeleton.values(), whole]:
        hashes |= _fingerprint(code, 1).hashes
    return np.array(sorted(hashes))


def _cells(doc: _Document, slices: np.ndarray) -> dict[str, list[tuple[int, int]]]:
    """The matched character ranges of a document, split by cell (offsets within the cell)."""
    found: dict[str, list[tuple[int, int]]] = {}
    for start, stop in zip(slices[0], slices[1], strict=True):
        for cell, begin, end in doc.spans:
            low, high = max(int(start), begin), min(int(stop), end)
            if low < high:
                found.setdefault(cell, []).append((low - begin, high - begin))
    return found


def similar(
    assignment: str,
    submissions: list[Answers],
    skeleton: dict[str, str],
    threshold: float = THRESHOLD,
    min_matched: int = MIN_MATCHED,
) -> list[Pair]:
    """The pairs of ``submissions`` whose answer cells are similar (score >= ``threshold``,
    at least ``min_matched`` matched filtered characters), most similar first; ``skeleton``
    (cell id -> released code) is boilerplate."""
    from copydetect import compare_files

    if not 0 < threshold <= 1:
        raise ValueError(f"the similarity threshold must be in (0, 1], got {threshold!r}")
    boilerplate = boilerplate_hashes(skeleton)
    order = list(skeleton)
    docs = []
    for answers in submissions:
        text, spans = _document(answers, order)
        found = _fingerprint(text, WINDOW, boilerplate)
        if found.hashes:
            docs.append(_Document(answers, text, spans, found))
    pairs = []
    for a, b in combinations(docs, 2):
        if a.print.hashes.isdisjoint(b.print.hashes):
            continue  # nothing in common (a cheap test before copydetect's exact one)
        matched, shares, slices = compare_files(a.print, b.print)
        score = float(max(shares))
        if matched < min_matched or score < threshold:
            continue
        left, right = _cells(a, slices[0]), _cells(b, slices[1])
        cells = [
            CellMatch(
                cell,
                (a.answers.cells[cell], b.answers.cells.get(cell, "")),
                (left.get(cell, []), right.get(cell, [])),
            )
            for cell in [c for c, _, _ in a.spans]
            if cell in left or cell in right
        ]
        for cell in right:
            if cell not in a.answers.cells:
                cells.append(CellMatch(cell, ("", b.answers.cells[cell]), ([], right[cell])))
        students = (a.answers.student, b.answers.student)
        pairs.append(Pair(students, assignment, score, cells))
    pairs.sort(key=lambda p: (-p.score, p.students))
    return pairs


def _marked(code: str, ranges: list[list[int]]) -> str:
    """The code as HTML with the matching ranges in <mark>."""
    import html

    out, at = [], 0
    for start, stop in sorted(ranges):
        start = max(start, at)
        if start >= stop:
            continue
        out += [html.escape(code[at:start]), f"<mark>{html.escape(code[start:stop])}</mark>"]
        at = stop
    out.append(html.escape(code[at:]))
    return "".join(out)


def render(pairs: list[dict], threshold: float = THRESHOLD) -> str:
    """The class report's section on similar submissions (pairs as ``Pair.to_dict`` gives)."""
    import html

    e = html.escape
    out = [
        '<h2 id="similar">Similar submissions</h2>',
        "<p>A lead for a person to read, never a grade: pairs of students whose answer cells "
        f"share at least {threshold:.0%} of one side's code (names, comments and blank lines "
        "ignored, the released skeleton not counted; copydetect's winnowing). Code written "
        "apart can match where there is one natural way to write it; the marked parts are what "
        "matched.</p>",
    ]
    if not pairs:
        out.append("<p>None above the threshold.</p>")
        return "\n".join(out)
    for pair in pairs:
        a, b = pair["students"]
        out.append(f"<h3>{e(a)} and {e(b)}: {pair['score']:.0%}</h3>")
        out.append(f"<table><tr><th>cell</th><th>{e(a)}</th><th>{e(b)}</th></tr>")
        for cell in pair["cells"]:
            left, right = (_marked(c, m) for c, m in zip(cell["code"], cell["marked"], strict=True))
            out.append(
                f"<tr><td>{e(cell['cell'])}</td><td><pre>{left}</pre></td>"
                f"<td><pre>{right}</pre></td></tr>"
            )
        out.append("</table>")
    return "\n".join(out)
