"""The class report's figures on a small made-up class, computed by hand (no grading)."""

from __future__ import annotations

import pytest

from grader.report import discrimination


def test_discrimination_by_hand() -> None:
    # three students, one question of 1 point; totals 3, 1, 2; rests 2, 1, 2
    item, totals = [1, 0, 0], [3, 1, 2]
    # mean item 1/3, mean rest 5/3; deviations (2/3, -1/3, -1/3), (1/3, -2/3, 1/3)
    # sxr = 2/9 + 2/9 - 1/9 = 1/3; sxx = 6/9; srr = 6/9; r = (1/3) / (6/9) = 0.5
    assert discrimination(item, totals) == pytest.approx(0.5)
    assert discrimination([1, 1, 1], [3, 1, 2]) is None
    assert discrimination([1], [1]) is None
