"""Reference solutions of the exercise ``so3-exp-log`` (instructors only; see README.md)."""

from solutions.so3 import (
    EXP_SERIES_MAX_ANGLE_SQ,
    LOG_SERIES_MAX_SIN_SQ,
    LOG_SYMMETRIC_MAX_COS,
    ORTHOGONALITY_TOL,
    SKEW_TOL,
    UNIT_AXIS_TOL,
    exp_so3,
    exp_so3_axis_angle,
    hat,
    log_so3,
    log_so3_axis_angle,
    vee,
)

__all__ = [
    "EXP_SERIES_MAX_ANGLE_SQ",
    "LOG_SERIES_MAX_SIN_SQ",
    "LOG_SYMMETRIC_MAX_COS",
    "ORTHOGONALITY_TOL",
    "SKEW_TOL",
    "UNIT_AXIS_TOL",
    "exp_so3",
    "exp_so3_axis_angle",
    "hat",
    "log_so3",
    "log_so3_axis_angle",
    "vee",
]
