"""Wrong answers to so3-exp-log that several grading test modules submit: {answer cell: code}
texts, each a mistake a student makes. Cells not named keep the source solution. The texts,
and the cells each must lose, are data: notebooks/so3-exp-log/mistakes.toml."""

from __future__ import annotations

from tests.assignments import NOTEBOOKS, mistakes

_ANSWERS = {m.name: m.answers for m in mistakes(NOTEBOOKS / "so3-exp-log")}

# the textbook logarithm: divides by sin(tau), wrong near and at pi
TEXTBOOK_LOG: str = _ANSWERS["textbook_log"]["log_so3_answer"]
# hat with the signs swapped: every value is wrong (beyond any tolerance)
HAT_TRANSPOSED: str = _ANSWERS["hat_transposed"]["hat_answer"]
# exp_so3 divides by the angle: NaN at w = 0 (numpy warns, does not raise)
EXP_ZERO_DIVISION: str = _ANSWERS["exp_zero_division"]["exp_so3_answer"]
