"""The grading record of a submitted notebook: what grading found, as data (instructors only).

One JSON file per submitted notebook, ``<records>/<assignment>/<student>/<notebook>.json``
(``record_path``; ``<records>`` is ``grader/reports/records/``), written by the preprocessor
``CompareResults`` (``grader/preprocessors.py``) at the end of grading:

- ``cells``: the verdict of every graded cell, by grade id (``verdicts.Verdict``), the one copy
  of each verdict (the autograded notebook holds only the messages);
- ``faults``: the faults of the run (kind, cell index, cell name, text): kernel death,
  time-outs, cut output, errors outside the tests, rejected results, shortcuts, the bounds of
  the sandbox the kernel reached;
- ``grader_outputs``: the error outputs the grader itself wrote (cell index, name, text), which
  the feedback keeps as they are (``FeedbackOutputs``) while it hides the student's own.

The feedback, the CSV files' ``review`` column and the class report read these records, through
the ledger (``grader/ledger.py``) or the feedback preprocessors. Only the standard library.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from grader.verdicts import Verdict


@dataclass
class Record:
    """The grading record of one submitted notebook."""

    verdicts: dict[str, Verdict] = field(default_factory=dict)
    faults: list[dict] = field(default_factory=list)
    grader_outputs: list[tuple[int, str, str]] = field(default_factory=list)

    def fault(self, kind: str, index: int, cell: str, text: str) -> None:
        self.faults.append({"kind": kind, "index": index, "cell": cell, "text": text})

    def to_dict(self) -> dict:
        return {
            "cells": {grade_id: v.to_dict() for grade_id, v in self.verdicts.items()},
            "faults": self.faults,
            "grader_outputs": [list(output) for output in self.grader_outputs],
        }

    @classmethod
    def from_dict(cls, data: dict) -> Record:
        return cls(
            verdicts={g: Verdict.from_dict(v) for g, v in data.get("cells", {}).items()},
            faults=list(data.get("faults", [])),
            grader_outputs=[tuple(output) for output in data.get("grader_outputs", [])],
        )


def record_path(directory: str | Path, assignment: str, student: str, notebook: str) -> Path:
    """Where the grading record of one submitted notebook is written (JSON)."""
    return Path(directory) / assignment / student / f"{notebook}.json"


def read_record(path: Path) -> Record | None:
    """A grading record (see record_path), or None if there is none or it is not one."""
    try:
        data = json.loads(Path(path).read_text())
        return Record.from_dict(data) if isinstance(data, dict) else None
    except (OSError, ValueError, TypeError):
        return None


def write_record(path: Path, record: Record) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record.to_dict(), indent=1) + "\n")


def record_of_resources(directory: str | Path, resources: dict) -> Record | None:
    """The grading record of the notebook nbgrader is processing (its ``resources``), or None."""
    info = resources.get("nbgrader", {})
    return read_record(
        record_path(
            directory, info.get("assignment", ""), info.get("student", ""), info.get("notebook", "")
        )
    )
