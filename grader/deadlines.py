"""Due dates, the late policy and extensions: data the instructor edits, applied by ``grades``.

``grader/deadlines.toml`` (example: ``grader/deadlines.example.toml``) holds a due date per
assignment, the late policy and per-student extensions. nbgrader's own mechanisms carry them:
``grades`` writes each due date into the gradebook (``Assignment.duedate``), each extension
(``Gradebook.grant_extension``) and the submission time (``SubmittedAssignment.timestamp``);
nbgrader's ``total_seconds_late`` then gives the lateness, and the penalty is computed by a
``LateSubmissionPlugin`` (``LatePolicy``, below) and stored as nbgrader stores it
(``SubmittedNotebook.late_submission_penalty``), so nbgrader's CSV export and formgrader show
``raw_score``, ``late_submission_penalty`` and ``score``.

Beyond nbgrader: its ``AssignLatePenalties`` runs while grading, with the due date of that moment,
and its plugin knows only "none" and "zero"; here the penalty is applied by ``grades`` every time
(an extension granted after grading, or a corrected due date, needs no regrading), with points off
per started step, a cap and a cut-off, and a submission copied in by hand (no ``timestamp.txt``)
is timed by its files, with a warning.

The policy: a submission ``t`` seconds after its due date (extension included) is ``steps =
ceil(t / step)`` steps late, ``step`` an hour or a day; its penalty is ``min(steps *
points_per_step, cap)`` points, at most its raw score; later than ``cutoff_hours`` after the due
date it scores 0 (penalty = raw score). The newest submission counts (nbgrader's ``collect``
keeps only the newest), late by its own time.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

from nbgrader.plugins import LateSubmissionPlugin
from traitlets import Enum, Float

FILE = "deadlines.toml"
TIMESTAMP = "timestamp.txt"
STEPS = {"hour": 3600.0, "day": 86400.0}
RESUBMISSION = ("latest",)
_POLICY_KEYS = {"step", "points_per_step", "cap", "cutoff_hours", "resubmission"}


class DeadlineError(ValueError):
    """A malformed deadlines file, or a submission time that cannot be read (the message
    names the file, the entry or the student)."""


@dataclass(frozen=True)
class Policy:
    """Points off per started step late, at most ``cap``; 0 points after ``cutoff_hours``."""

    step: str = "hour"
    points_per_step: float = 0.0
    cap: float | None = None
    cutoff_hours: float | None = None
    resubmission: str = "latest"

    def penalty(self, score: float, seconds_late: float) -> float:
        """The points off a raw ``score`` submitted ``seconds_late`` after its due date:
        ``min(ceil(seconds_late / step) * points_per_step, cap, score)``; ``score`` past the
        cut-off; 0 on time."""
        if seconds_late <= 0:
            return 0.0
        if self.cut_off(seconds_late):
            return max(score, 0.0)
        off = self.steps(seconds_late) * self.points_per_step
        if self.cap is not None:
            off = min(off, self.cap)
        return max(0.0, min(off, score))

    def steps(self, seconds_late: float) -> int:
        """Started steps late: ``ceil(seconds_late / step)``."""
        return math.ceil(seconds_late / STEPS[self.step]) if seconds_late > 0 else 0

    def cut_off(self, seconds_late: float) -> bool:
        return self.cutoff_hours is not None and seconds_late > self.cutoff_hours * 3600.0

    def words(self) -> str:
        """The policy in a sentence."""
        text = f"{self.points_per_step:g} point(s) off per started {self.step} late"
        if self.cap is not None:
            text += f", at most {self.cap:g}"
        if self.cutoff_hours is not None:
            text += f"; 0 points when more than {self.cutoff_hours:g} hours late"
        return text


class LatePolicy(LateSubmissionPlugin):
    """nbgrader's late-submission plugin interface with the course's policy (usable as
    ``AssignLatePenalties.plugin_class`` too)."""

    step = Enum(list(STEPS), default_value="hour", help="a step of lateness").tag(config=True)
    points_per_step = Float(0.0, help="points off per started step late").tag(config=True)
    cap = Float(None, allow_none=True, help="at most this many points off").tag(config=True)
    cutoff_hours = Float(None, allow_none=True, help="0 points when later").tag(config=True)

    @classmethod
    def of(cls, policy: Policy) -> LatePolicy:
        return cls(
            step=policy.step,
            points_per_step=policy.points_per_step,
            cap=policy.cap,
            cutoff_hours=policy.cutoff_hours,
        )

    def late_submission_penalty(
        self, student_id: str, score: float, total_seconds_late: float
    ) -> float | None:
        """``Policy.penalty`` of the configured policy (None on time, as nbgrader expects)."""
        if total_seconds_late <= 0:
            return None
        policy = Policy(self.step, self.points_per_step, self.cap, self.cutoff_hours)
        return policy.penalty(score, total_seconds_late)


@dataclass
class Deadlines:
    """The course's due dates (UTC), policies and extensions."""

    due: dict[str, datetime] = field(default_factory=dict)
    policy: Policy = field(default_factory=Policy)
    policies: dict[str, Policy] = field(default_factory=dict)  # per assignment, if its own
    extensions: dict[tuple[str, str], timedelta] = field(default_factory=dict)

    def policy_of(self, assignment: str) -> Policy:
        return self.policies.get(assignment, self.policy)

    def due_of(self, assignment: str, student: str) -> datetime | None:
        """The student's due date of ``assignment`` (UTC), its extension included."""
        due = self.due.get(assignment)
        if due is None:
            return None
        return due + self.extensions.get((assignment, student), timedelta())


def _utc(value: object, where: str) -> datetime:
    if not isinstance(value, datetime):
        raise DeadlineError(
            f"{where}: a date and time with its offset, e.g. 2027-03-01T23:59:00+01:00"
        )
    if value.tzinfo is None:
        raise DeadlineError(f"{where}: {value} has no UTC offset (write e.g. +01:00 or Z)")
    return value.astimezone(UTC)


def _policy(data: dict, where: str, base: Policy | None = None) -> Policy:
    unknown = sorted(set(data) - _POLICY_KEYS)
    if unknown:
        raise DeadlineError(f"{where}: unknown keys {unknown} (known: {sorted(_POLICY_KEYS)})")
    base = base or Policy()
    values = {
        "step": data.get("step", base.step),
        "points_per_step": data.get("points_per_step", base.points_per_step),
        "cap": data.get("cap", base.cap),
        "cutoff_hours": data.get("cutoff_hours", base.cutoff_hours),
        "resubmission": data.get("resubmission", base.resubmission),
    }
    if values["step"] not in STEPS:
        raise DeadlineError(f"{where}: step must be one of {sorted(STEPS)}, not {values['step']!r}")
    if values["resubmission"] not in RESUBMISSION:
        raise DeadlineError(
            f"{where}: resubmission must be one of {list(RESUBMISSION)} (nbgrader's collect "
            f"keeps the newest submission), not {values['resubmission']!r}"
        )
    for key in ("points_per_step", "cap", "cutoff_hours"):
        value = values[key]
        if value is None and key != "points_per_step":
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
            raise DeadlineError(f"{where}: {key} must be a number of at least 0, not {value!r}")
        values[key] = float(value)
    return Policy(**values)


def load(path: Path) -> Deadlines:
    """The deadlines of ``path`` (no file: no due date, nothing is late)."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        return Deadlines()
    except tomllib.TOMLDecodeError as error:
        raise DeadlineError(f"{path}: {error}") from None
    unknown = sorted(set(data) - {"policy", "assignments", "extensions"})
    if unknown:
        raise DeadlineError(f"{path}: unknown keys {unknown}")
    found = Deadlines(policy=_policy(data.get("policy", {}), f"{path}: [policy]"))
    for name, entry in data.get("assignments", {}).items():
        where = f"{path}: [assignments.{name}]"
        if not isinstance(entry, dict) or "due" not in entry:
            raise DeadlineError(f"{where}: needs due = <date and time>")
        found.due[name] = _utc(entry["due"], f"{where} due")
        own = {k: v for k, v in entry.items() if k != "due"}
        if own:
            found.policies[name] = _policy(own, where, found.policy)
    for i, entry in enumerate(data.get("extensions", [])):
        where = f"{path}: extension {i + 1}"
        missing = [k for k in ("student", "assignment") if k not in entry]
        if missing:
            raise DeadlineError(f"{where}: missing {missing}")
        if entry["assignment"] not in found.due:
            raise DeadlineError(f"{where}: {entry['assignment']!r} has no due date")
        unknown = sorted(set(entry) - {"student", "assignment", "hours", "days", "why"})
        if unknown or not ({"hours", "days"} & set(entry)):
            raise DeadlineError(f"{where}: give hours and/or days (unknown keys: {unknown})")
        hours = entry.get("hours", 0) + 24 * entry.get("days", 0)
        if not isinstance(hours, int | float) or hours <= 0:
            raise DeadlineError(f"{where}: the extension must be positive")
        found.extensions[(entry["assignment"], str(entry["student"]))] = timedelta(hours=hours)
    return found


@dataclass
class Late:
    """When a student's submission counts as submitted, and what its lateness costs."""

    student: str
    due: datetime | None = None  # with the extension (UTC)
    extension: timedelta | None = None
    submitted_at: datetime | None = None  # UTC
    source: str = "exchange"  # or "file time" (copied in by hand)
    seconds_late: float = 0.0
    steps: int = 0
    cut_off: bool = False
    penalty: float = 0.0
    warning: str | None = None
    error: str | None = None

    @property
    def late(self) -> bool:
        return self.seconds_late > 0

    def words(self) -> str:
        """How late, in words: ``on time``, ``3 h 12 min late (4 started hours)``..."""
        if self.error:
            return self.error
        if self.due is None:
            return "no due date"
        if not self.late:
            return "on time"
        minutes = int(self.seconds_late // 60)
        days, rest = divmod(minutes, 24 * 60)
        hours, minutes = divmod(rest, 60)
        parts = [f"{days} d"] * bool(days) + [f"{hours} h"] * bool(hours) + [f"{minutes} min"]
        text = " ".join(parts) + " late"
        if self.cut_off:
            return text + ", past the cut-off: 0 points"
        return text

    def to_dict(self) -> dict:
        return {
            "due": self.due.isoformat() if self.due else None,
            "extension_hours": self.extension.total_seconds() / 3600 if self.extension else 0,
            "submitted_at": self.submitted_at.isoformat() if self.submitted_at else None,
            "source": self.source,
            "seconds_late": self.seconds_late,
            "late": self.words(),
            "penalty": self.penalty,
            "warning": self.warning,
            "error": self.error,
        }


def submission_time(folder: Path, student: str) -> tuple[datetime, str, str | None]:
    """(the time a submission counts as submitted (UTC), where it comes from, a warning):
    nbgrader's ``timestamp.txt`` from the exchange, else the newest of its files' times with a
    warning. DeadlineError naming the student if the timestamp cannot be read."""
    from nbgrader.utils import parse_utc

    stamp = folder / TIMESTAMP
    if stamp.is_file():
        text = stamp.read_text().strip()
        try:
            return parse_utc(text).replace(tzinfo=UTC), "exchange", None
        except (ValueError, OverflowError, AttributeError):
            raise DeadlineError(
                f"{student}: the submission time in {stamp} cannot be read ({text[:60]!r}); "
                f"fix it (nbgrader writes e.g. '2027-03-01 22:59:00.000000 UTC') or delete it"
            ) from None
    files = [p for p in folder.rglob("*") if p.is_file()]
    if not files:
        raise DeadlineError(f"{student}: no submitted file in {folder} to take the time from")
    newest = max(p.stat().st_mtime for p in files)
    when = datetime.fromtimestamp(newest, UTC)
    warning = (
        f"{student}: no {TIMESTAMP} (copied in by hand?): the files' time "
        f"{when:%Y-%m-%d %H:%M} UTC is taken as the submission time"
    )
    return when, "file time", warning


def lateness(
    deadlines: Deadlines, assignment: str, student: str, folder: Path, score: float
) -> Late:
    """The lateness of a student's submission in ``folder`` and its penalty on ``score``."""
    due = deadlines.due_of(assignment, student)
    late = Late(student, due=due, extension=deadlines.extensions.get((assignment, student)))
    if due is None:
        return late
    try:
        late.submitted_at, late.source, late.warning = submission_time(folder, student)
    except DeadlineError as error:
        late.error = str(error)
        return late
    policy = deadlines.policy_of(assignment)
    late.seconds_late = max(0.0, (late.submitted_at - due).total_seconds())
    late.steps = policy.steps(late.seconds_late)
    late.cut_off = policy.cut_off(late.seconds_late)
    plugin = LatePolicy.of(policy)
    late.penalty = plugin.late_submission_penalty(student, score, late.seconds_late) or 0.0
    return late


def _naive(when: datetime) -> datetime:
    """UTC without a zone, as nbgrader's gradebook stores times."""
    return when.astimezone(UTC).replace(tzinfo=None)


def to_gradebook(gb, assignment: str, due: datetime | None, lates: dict[str, Late]) -> None:
    """nbgrader's fields in the gradebook: the due date, each extension, submission time and
    penalty (spread over the notebooks in order, none above a notebook's score)."""
    from nbgrader.api import MissingEntry

    gb.update_or_create_assignment(assignment, duedate=_naive(due) if due else None)
    for student, late in lates.items():
        try:
            submission = gb.find_submission(assignment, student)
        except MissingEntry:
            continue
        submission.extension = late.extension
        if late.submitted_at is not None:
            submission.timestamp = _naive(late.submitted_at)
        left = late.penalty
        for notebook in submission.notebooks:
            part = min(left, notebook.score or 0.0)
            notebook.late_submission_penalty = part if part > 0 else None
            left -= part
    gb.db.commit()
