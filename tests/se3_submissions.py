"""Answers of se3-exp-log with one realistic mistake each, and the graded cells each mistake
must cost (worked out from the mistake: see its `why`). The data is
notebooks/se3-exp-log/mistakes.toml; this module gives it the shape the grading tests use. Not
a test module."""

from __future__ import annotations

from tests.assignments import NOTEBOOKS, mistakes

SE3_CELLS = ("hat_se3", "vee_se3", "exp_se3", "log_se3")

# student: (answer cells replaced, the grade ids that must score 0; every other cell scores full)
MISTAKES: dict[str, tuple[dict[str, str], set[str]]] = {
    m.name: (dict(m.answers), set(m.loses)) for m in mistakes(NOTEBOOKS / "se3-exp-log")
}
