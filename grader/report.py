"""The class report of an assignment after grading (instructors only).

``python -m grader.course report [assignment]`` (``make report``, also run by ``make grades``)
writes ``grader/reports/class-<assignment>.html`` and ``.json``. Everything comes from recorded
data: the scores from the gradebook (nbgrader's ``Gradebook``), the status of each submission
from the course folders, and the verdicts and findings from the records autograde wrote
(``grader/reports/records/<assignment>/<student>/<notebook>.json``); no message is parsed.

The figures:

- ``totals``: how many submissions were graded, ungraded (could not be graded) and missing (a
  student of the gradebook without a submission), mean and median of the graded totals and a
  histogram of them (``scores``: the total of each graded student);
- per graded question (grade id with points): ``max_score``, ``mean``, ``full`` (students with
  full marks), ``zero`` (students with 0), ``discrimination`` and ``failures``;
- ``discrimination`` is the item-rest point-biserial correlation: over the graded submissions,
  the Pearson correlation of the question's score with the rest of the total (the total minus
  this question's score), so the question is not correlated with itself. Near 1: the students
  who do well overall get it, the others do not; near 0 or negative: it does not follow the
  rest of the assignment. None when either has no spread (everybody got the same);
- ``failures``: the failed verdicts of a question grouped by the kind of failure the grader
  recorded (``failure`` of a verdict: "error above tolerance", "NaN or infinity",
  "raised ZeroDivisionError", "timed out", "results rejected", "wrong verdict", ...; a value
  the catalogue recognises as a known wrong answer is "known mistake: <its name>", with
  ``diagnosis`` its name), each group with its number of students, one representative message
  (the public message of the first student by name) and the book chapter of the hint;
- per function, the pass rate (share of graded students with full marks) of each regime;
- ``review``: the submissions that need a human look (could not be graded, problems of the
  files, tampering, rejected results, suspicious code, faults), with the reasons;
- ``late``: per graded student with a due date, ``raw_score``, ``penalty``, ``final_score`` and
  how late (``grader/deadlines.py``); the page lists those with a penalty or a warning;
- ``similar``: the pairs of similar answer cells, ``{students, assignment, score, cells}``
  (``grader/similarity.py``), a lead for a person to read, never a grade.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from grader import similarity
from grader.verdicts import Status, Verdict

NO_VERDICT = "no verdict recorded"
KNOWN_MISTAKE = "known mistake"  # the kind of a failure the catalogue recognised (its name after)
# Where the built book is, seen from grader/reports/ (SO3_BOOK_URL: where students read it).
BOOK_FROM_REPORTS = "../../_build/html"


@dataclass
class Question:
    """A graded cell of the assignment: its grade id, points and what the catalogue says."""

    grade_id: str
    max_score: float
    function: str = ""
    regime: str = ""
    book: str | None = None
    book_page: str | None = None


@dataclass
class Student:
    """One student of the gradebook and what was recorded for the assignment (the ledger's
    entry: the verdicts and faults of a graded submission, the findings of its files)."""

    student_id: str
    status: Status
    scores: dict[str, float] = field(default_factory=dict)
    verdicts: dict[str, Verdict] = field(default_factory=dict)
    faults: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    tampering: list[str] = field(default_factory=list)
    suspicious: list[str] = field(default_factory=list)
    reason: str | None = None  # why it is not graded


@dataclass
class ClassData:
    """What the report reads: the questions, and every student of the gradebook."""

    assignment: str
    questions: list[Question]
    students: list[Student]
    similar: list[dict] = field(default_factory=list)  # grader/similarity.py's pairs
    late: dict[str, dict] = field(default_factory=dict)  # student -> grader/deadlines.py's


def book_url(page: str | None, base: str | None = None) -> str | None:
    """The address of a book page of the repository (book/so3.md) in the built book."""
    if not page:
        return None
    base = base if base is not None else os.environ.get("SO3_BOOK_URL", BOOK_FROM_REPORTS)
    stem = page.rsplit(".", 1)[0]
    return f"{base.rstrip('/')}/{stem}.html"


def discrimination(item: Sequence[float], totals: Sequence[float]) -> float | None:
    """Item-rest point-biserial correlation: Pearson's r of the item's scores with the totals
    minus the item's scores; None with fewer than two students or no spread in either."""
    if len(item) != len(totals) or len(item) < 2:
        return None
    rest = [t - x for x, t in zip(item, totals, strict=True)]
    n = len(item)
    mean_x, mean_r = sum(item) / n, sum(rest) / n
    sxx = sum((x - mean_x) ** 2 for x in item)
    srr = sum((r - mean_r) ** 2 for r in rest)
    if sxx <= 0 or srr <= 0:
        return None
    sxr = sum((x - mean_x) * (r - mean_r) for x, r in zip(item, rest, strict=True))
    return sxr / math.sqrt(sxx * srr)


def _reasons(student: Student) -> list[str]:
    """Why a human should look at a submission (empty: no reason)."""
    reasons = []
    if student.status == Status.UNGRADED:
        reasons.append(f"could not be graded: {student.reason or 'see the autograde report'}")
    reasons += [f"problem: {p}" for p in student.problems]
    reasons += [f"tampering: {t}" for t in student.tampering]
    for grade_id, verdict in sorted(student.verdicts.items()):
        if verdict.status == Status.REJECTED:
            reasons.append(f"results rejected: {grade_id}")
    reasons += [f"suspicious: {s}" for s in student.suspicious]
    reasons += [f"fault: {f.get('text', '')}" for f in student.faults]
    return reasons


def build(data: ClassData, book_base: str | None = None) -> dict:
    """The report's figures, as the JSON file holds them."""
    graded = [s for s in data.students if s.status == Status.GRADED]
    totals = [sum(s.scores.get(q.grade_id, 0.0) for q in data.questions) for s in graded]
    questions = []
    for q in data.questions:
        scores = [s.scores.get(q.grade_id, 0.0) for s in graded]
        groups: dict[str, list[tuple[str, dict]]] = {}
        for s in graded:
            if scores and s.scores.get(q.grade_id, 0.0) >= q.max_score:
                continue
            found = s.verdicts.get(q.grade_id)
            if found is not None and found.status == Status.PASSED:
                continue
            kind = str(found.failure or found.status) if found else NO_VERDICT
            if found is not None and found.diagnosis:  # a known wrong answer: its own group
                kind = f"{KNOWN_MISTAKE}: {found.diagnosis}"
            groups.setdefault(kind, []).append((s.student_id, found))
        failures = []
        for kind, members in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
            members.sort(key=lambda m: m[0])
            first = members[0][1]
            message = (first.public_message or first.message or "") if first else ""
            failures.append(
                {
                    "kind": kind,
                    "diagnosis": (first.diagnosis if first else None),
                    "message": message,
                    "students": len(members),
                    "student_ids": [m[0] for m in members],
                }
            )
        full = sum(1 for x in scores if x >= q.max_score)
        questions.append(
            {
                "grade_id": q.grade_id,
                "function": q.function,
                "regime": q.regime,
                "max_score": q.max_score,
                "mean": statistics.fmean(scores) if scores else None,
                "full": full,
                "zero": sum(1 for x in scores if x == 0),
                "pass_rate": full / len(scores) if scores else None,
                "discrimination": discrimination(scores, totals),
                "book": q.book,
                "book_url": book_url(q.book_page, book_base),
                "failures": failures,
            }
        )
    functions: dict[str, list[dict]] = {}
    for q in questions:
        functions.setdefault(q["function"], []).append(
            {"grade_id": q["grade_id"], "regime": q["regime"], "pass_rate": q["pass_rate"]}
        )
    review = [
        {"student": s.student_id, "status": str(s.status), "reasons": reasons}
        for s in data.students
        if (reasons := _reasons(s))
    ]
    kinds = (Status.GRADED, Status.UNGRADED, Status.MISSING)
    counts = {str(k): sum(1 for s in data.students if s.status == k) for k in kinds}
    return {
        "assignment": data.assignment,
        "totals": {
            "max_score": sum(q.max_score for q in data.questions),
            "students": len(data.students),
            **counts,
            "mean": statistics.fmean(totals) if totals else None,
            "median": statistics.median(totals) if totals else None,
            "scores": {s.student_id: t for s, t in zip(graded, totals, strict=True)},
        },
        "discrimination_index": "item-rest point-biserial correlation",
        "questions": questions,
        "functions": functions,
        "review": review,
        "similar": data.similar,
        "late": data.late,
    }


# -- the page ------------------------------------------------------------------------------


def _svg(figure) -> str:
    """A matplotlib figure as an <img> with an SVG data URI (nothing loaded from anywhere)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="svg", bbox_inches="tight")
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img class="plot" alt="plot" src="data:image/svg+xml;base64,{data}">'


def plots(report: dict) -> dict[str, str]:
    """The histogram of totals and one bar plot of regime pass rates per function, as <img>.

    Figures of their own (``matplotlib.figure.Figure``), drawn by the SVG backend only: no
    pyplot, no GUI or Agg backend, nothing registered to close (the same SVG as pyplot's)."""
    from matplotlib.figure import Figure

    found = {}
    figure = Figure(figsize=(6, 2.6))
    axes = figure.subplots()
    top = report["totals"]["max_score"] or 1
    bins = min(int(top) + 1, 30) if top >= 1 else 10
    axes.hist(list(report["totals"]["scores"].values()), bins=bins, range=(0, top))
    axes.yaxis.get_major_locator().set_params(integer=True)
    axes.set_xlabel("total score")
    axes.set_ylabel("submissions")
    found["totals"] = _svg(figure)
    for function, regimes in report["functions"].items():
        figure = Figure(figsize=(6, 0.45 * len(regimes) + 0.8))
        axes = figure.subplots()
        rates = [100 * (r["pass_rate"] or 0) for r in regimes]
        axes.barh([r["grade_id"] for r in regimes], rates, color="#55a868")
        axes.set_xlim(0, 100)
        axes.invert_yaxis()
        axes.set_xlabel(f"{function}: students with full marks (%)")
        found[function] = _svg(figure)
    return found


def _number(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


STYLE = """
body { font-family: sans-serif; max-width: 60em; margin: 1em auto; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
td.n { text-align: right; }
pre { white-space: pre-wrap; margin: 0; font-size: 0.85em; }
img.plot { max-width: 100%; }
"""


def render(report: dict) -> str:
    """The self-contained HTML page of a report (plots embedded, no script, no link out
    except to the book)."""
    e = html.escape
    t = report["totals"]
    images = plots(report)
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Class report: {e(report['assignment'])}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Class report: {e(report['assignment'])}</h1>",
        '<h2 id="totals">Total scores</h2>',
        f"<p>{t['graded']} graded, {t['ungraded']} ungraded (could not be graded), "
        f"{t['missing']} missing, of {t['students']} students. "
        f"Mean {_number(t['mean'])}, median {_number(t['median'])} "
        f"of {t['max_score']:g} points.</p>",
        images["totals"],
        '<h2 id="questions">Questions</h2>',
        "<p>Discrimination: the item-rest point-biserial correlation, Pearson's r over the "
        "graded submissions between a question's score and the rest of the total (the total "
        "minus that question). Near 1: the students who do well overall get it; near 0 or "
        "negative: it does not follow the rest; – when nobody or everybody got it.</p>",
        "<table><tr><th>grade id</th><th>max</th><th>mean</th><th>full</th><th>zero</th>"
        "<th>discrimination</th></tr>",
    ]
    for q in report["questions"]:
        out.append(
            f'<tr><td><a href="#{e(q["grade_id"])}">{e(q["grade_id"])}</a></td>'
            f'<td class="n">{q["max_score"]:g}</td><td class="n">{_number(q["mean"])}</td>'
            f'<td class="n">{q["full"]}</td><td class="n">{q["zero"]}</td>'
            f'<td class="n">{_number(q["discrimination"])}</td></tr>'
        )
    out.append("</table>")
    out.append('<h2 id="functions">Pass rates per function and regime</h2>')
    for function in report["functions"]:
        out += [f"<h3>{e(function)}</h3>", images[function]]
    out.append('<h2 id="failures">Failures by kind</h2>')
    for q in report["questions"]:
        out.append(f'<h3 id="{e(q["grade_id"])}">{e(q["grade_id"])}: {e(q["function"])}, '
                   f'{e(q["regime"])}</h3>')  # fmt: skip
        if not q["failures"]:
            out.append("<p>No failures.</p>")
            continue
        book = ""
        if q["book_url"]:
            book = f' <a href="{e(q["book_url"])}">{e(q["book"] or "the book")}</a>'
        out.append("<table><tr><th>kind</th><th>students</th><th>a message</th></tr>")
        for group in q["failures"]:
            out.append(
                f"<tr><td>{e(q['regime'])}: {e(group['kind'])}</td>"
                f'<td class="n">{group["students"]}</td>'
                f"<td><pre>{e(group['message'])}</pre>{book}</td></tr>"
            )
        out.append("</table>")
    out.append('<h2 id="review">Submissions to look at</h2>')
    if not report["review"]:
        out.append("<p>None.</p>")
    else:
        out.append("<table><tr><th>student</th><th>status</th><th>why</th></tr>")
        for item in report["review"]:
            reasons = "<br>".join(e(r) for r in item["reasons"])
            out.append(
                f"<tr><td>{e(item['student'])}</td><td>{e(item['status'])}</td>"
                f"<td>{reasons}</td></tr>"
            )
        out.append("</table>")
    out.append(_late_section(report.get("late", {})))
    out.append(similarity.render(report.get("similar", [])))
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _late_section(late: dict[str, dict]) -> str:
    """The late submissions: raw score, penalty, final score and how late (grader/deadlines.py)."""
    e = html.escape
    rows = {s: x for s, x in late.items() if x["penalty"] or x["error"] or x["warning"]}
    out = ['<h2 id="late">Late submissions</h2>']
    if not rows:
        return out[0] + "\n<p>None.</p>"
    out.append("<table><tr><th>student</th><th>raw</th><th>penalty</th><th>final</th>"
               "<th>how late</th></tr>")  # fmt: skip
    for student, x in sorted(rows.items()):
        note = " ".join(e(t) for t in (x["late"], x["warning"] or "") if t)
        out.append(
            f'<tr><td>{e(student)}</td><td class="n">{x["raw_score"]:g}</td>'
            f'<td class="n">{x["penalty"]:g}</td><td class="n">{x["final_score"]:g}</td>'
            f"<td>{note}</td></tr>"
        )
    out.append("</table>")
    return "\n".join(out)


def write(data: ClassData, folder: Path, book_base: str | None = None) -> list[Path]:
    """class-<assignment>.json and .html in ``folder``."""
    report = build(data, book_base)
    folder.mkdir(parents=True, exist_ok=True)
    json_path = folder / f"class-{data.assignment}.json"
    html_path = folder / f"class-{data.assignment}.html"
    json_path.write_text(json.dumps(report, indent=1) + "\n")
    html_path.write_text(render(report))
    return [html_path, json_path]
