"""The statuses of the course and the verdict of a graded cell, as types (instructors only).

``Status`` is every status the grader writes: the verdict of a graded cell (passed, failed,
rejected, error) and the state of a submission (graded, ungraded, missing). It is a ``str``
enum, so the files written (records, CSV, reports) hold the same strings as ever.

``Verdict`` is what the grader found for one graded cell, stored once, in the grading record of
the submitted notebook (``records.record_path``); the feedback, the report, the CSV files'
``review`` column and the ledger read it from there. Nothing here imports nbgrader or nbformat.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import StrEnum
from typing import Any


class Status(StrEnum):
    """A verdict's status, or a submission's."""

    PASSED = "passed"  # every input right
    FAILED = "failed"  # judged, and wrong
    REJECTED = "rejected"  # what the cell sent could not be judged (0 points, a fault)
    ERROR = "error"  # the cell raised in the kernel (0 points)
    GRADED = "graded"  # the files submitted now were graded to the end, the gradebook has it
    UNGRADED = "ungraded"  # submitted, not graded (could not be, or submitted again since)
    MISSING = "missing"  # a student of the gradebook without a submission


VERDICT_STATUSES = (Status.PASSED, Status.FAILED, Status.REJECTED, Status.ERROR)
SUBMISSION_STATUSES = (Status.GRADED, Status.UNGRADED, Status.MISSING)


@dataclass(frozen=True)
class Verdict:
    """The verdict of one graded cell: the test's identity, the status and what the comparison
    found (``grading.outcome``: the worst input, the error and what was allowed, how many inputs
    failed, the kind of failure, the messages, the findings)."""

    grade_id: str
    function: str
    regime: str
    status: Status
    kind: str = "values"
    max_points: float = 0
    message: str | None = None
    public_message: str | None = None  # the message without the student's exception text
    error: float | None = None
    allowed: float | None = None
    worst_input: list | None = None
    failing: int = 0
    failure: str | None = None  # the kind of failure, for the class report
    diagnosis: str | None = None  # the known wrong answer it is (the catalogue's name), if any
    diagnosis_message: str | None = None  # what the catalogue says of that wrong answer
    total: int = 0
    findings: list[dict] = field(default_factory=list)
    hint: str = ""
    book: str | None = None
    book_page: str | None = None

    @property
    def passed(self) -> bool:
        return self.status == Status.PASSED

    def to_dict(self) -> dict[str, Any]:
        """The verdict as the grading record stores it (JSON)."""
        found = asdict(self)
        found["status"] = str(self.status)
        return found

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Verdict:
        """A verdict from its record (keys it does not know are ignored)."""
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in known}
        values["status"] = Status(values.get("status", Status.ERROR))
        values.setdefault("grade_id", "")
        values.setdefault("function", "")
        values.setdefault("regime", "")
        return cls(**values)

    def __getitem__(self, key: str) -> Any:
        """A field by name, as in the record (``verdict["status"]``)."""
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default: Any = None) -> Any:
        return getattr(self, key) if key in self.__dataclass_fields__ else default
