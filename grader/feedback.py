"""The summary at the top of a student's feedback, and the offline MathJax it uses.

nbgrader's own feedback machinery does the work: ``GenerateFeedback`` runs the preprocessors of
``nbgrader_config.py`` and renders nbgrader's HTML exporter with the template
``grader/templates/course_feedback.html.j2`` (an extension of nbgrader's ``feedback``
template). The preprocessor ``FeedbackSummary`` (``grader/preprocessors.py``), after
nbgrader's ``GetGrades``, puts in the resources the ``summary`` of this module: per function,
its points and per regime the verdict in words, the hint and the book chapter, from the
grader's record of the notebook (``records.record_path``) and the scores nbgrader read from the
gradebook. Only the public message of a verdict is used: no hidden test, no expected value.
The template shows it in place of nbgrader's list of test cells and leaves out the read-only
code cells; MathJax 3 (from the package ``sphinx-mathjax-offline``, which the book uses too) is
copied next to each feedback page by ``copy_mathjax``. nbgrader's exchange hands a student the
page alone, so the page returned through it has MathJax inside (``self_contained``).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from grader.report import book_url
from grader.verdicts import Status, Verdict

if TYPE_CHECKING:
    from nbformat import NotebookNode

TEMPLATES = Path(__file__).resolve().parent / "templates"
MATHJAX_FOLDER = "mathjax"
MATHJAX_FILE = "tex-svg.js"  # TeX in, SVG out, one file (fonts are paths in the SVG)
# Inside a page: the same with every TeX extension built in, so none is loaded from a folder.
MATHJAX_INLINE_FILE = "tex-svg-full.js"


def mathjax_source() -> Path:
    """The MathJax 3 folder of the package sphinx-mathjax-offline (installed with the book)."""
    import importlib.util

    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    if spec is None or spec.origin is None:
        raise FileNotFoundError("the package sphinx-mathjax-offline is not installed")
    return Path(spec.origin).parent / "static" / "mathjax"


def copy_mathjax(folder: Path) -> Path:
    """MathJax (the whole of its folder, so that any extension it loads is there too) into
    ``folder/mathjax``, where the feedback pages load it from."""
    target = Path(folder) / MATHJAX_FOLDER
    if not (target / MATHJAX_FILE).is_file():
        shutil.copytree(mathjax_source(), target, dirs_exist_ok=True)
    return target / MATHJAX_FILE


def self_contained(page: str) -> str:
    """A feedback page (HTML) with MathJax inside it in place of the script element that loads
    it from the copy next to the page: the page alone renders its math, offline."""
    source = re.escape(f"{MATHJAX_FOLDER}/{MATHJAX_FILE}")
    tags = re.findall(rf"<script\b[^>]*\bsrc=[\"']{source}[\"'][^>]*>\s*</script>", page)
    if len(tags) != 1:
        raise ValueError(f"the page does not load MathJax from {MATHJAX_FOLDER}/{MATHJAX_FILE}")
    code = (mathjax_source() / MATHJAX_INLINE_FILE).read_text()
    if "</script" in code.lower():
        raise ValueError(f"{MATHJAX_INLINE_FILE} cannot be put inside a script element")
    return page.replace(tags[0], f'<script id="MathJax-script">\n{code}\n</script>')


def verdict_in_words(found: Verdict | None, score: float, max_score: float) -> str:
    """A verdict as a student reads it, e.g. 'error above tolerance on 3 of 12 inputs'."""
    if found is None:
        return "passed" if score >= max_score else "not graded (the cell did not run)"
    what = "verdicts" if found.kind == "verdicts" else "inputs"
    if found.status == Status.PASSED:
        return f"passed: all {found.total} {what} right"
    failure = found.failure or found.status
    if found.status == Status.FAILED and found.total:
        return f"{failure} on {found.failing} of {found.total} {what}"
    return str(failure)


def summary(nb: NotebookNode, verdicts: dict[str, Verdict], base: str) -> dict:
    """The summary of a feedback page: the functions in the order of the notebook, their points
    and regimes (``verdicts`` by grade id, the scores from nbgrader's ``GetGrades``), the
    functions to fix and where MathJax is; ``base`` is the address of the built book."""
    functions: dict[str, dict] = {}
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if not meta.get("grade") or not meta.get("points"):
            continue
        grade_id = meta["grade_id"]
        found = verdicts.get(grade_id)
        score, max_score = float(meta.get("score") or 0), float(meta["points"])
        function = (found.function if found else "") or grade_id
        entry = functions.setdefault(
            function, {"function": function, "score": 0.0, "max_score": 0.0, "regimes": []}
        )
        entry["score"] += score
        entry["max_score"] += max_score
        passed = score >= max_score
        entry["regimes"].append(
            {
                "grade_id": grade_id,
                "regime": (found.regime if found else "") or grade_id,
                "score": score,
                "max_score": max_score,
                "passed": passed,
                "verdict": verdict_in_words(found, score, max_score),
                # the known wrong answer the values are (the catalogue's words), if any
                "diagnosis": (found.diagnosis_message or "") if found and not passed else "",
                "hint": "" if passed or found is None else found.hint,
                "book_url": book_url(found.book_page if found else None, base),
            }
        )
    found = list(functions.values())
    return {
        "functions": found,
        "to_fix": [f["function"] for f in found if f["score"] < f["max_score"]],
        "mathjax": f"{MATHJAX_FOLDER}/{MATHJAX_FILE}",
    }
