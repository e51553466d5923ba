"""Answers of se3-exp-log with one realistic mistake each, and the graded cells each mistake
must cost (worked out from the mistake, see the comments). Shared by the grading tests of the
assignment; not a test module."""

from __future__ import annotations

# -- V left out in both directions: exp translation = v, log translation = p. The round trip
# log(exp(xi)) = xi still holds. Along the axis V v = v, so the pure screw keeps its point; every
# other translation (tiny angles included: V - I = [w]x/2 + ... is 5e-6 |v| at 1e-5) fails.
EXP_SE3_WITHOUT_V = """
def exp_se3(xi):
    xi = np.asarray(xi, dtype=float)
    T = np.eye(4)
    T[:3, :3] = exp_so3(xi[3:])
    T[:3, 3] = xi[:3]
    return T
"""
LOG_SE3_WITHOUT_V = """
def log_se3(T):
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], log_so3(T[:3, :3])])
"""

# -- the twist ordered (w, v), consistently in the four SE(3) functions: the round trip holds,
# every SE(3) cell fails (a generic twist has v != w; the rotation comes from v, nonzero in
# every test, and the translations land in the rotation part).
SWAPPED = {
    "hat_se3_answer": """
def hat_se3(xi):
    xi = np.asarray(xi, dtype=float)
    X = np.zeros((4, 4))
    X[:3, :3] = hat(xi[:3])
    X[:3, 3] = xi[3:]
    return X
""",
    "vee_se3_answer": """
def vee_se3(X):
    X = np.asarray(X, dtype=float)
    return np.concatenate([vee(X[:3, :3]), X[:3, 3]])
""",
    "exp_se3_answer": """
def exp_se3(xi):
    xi = np.asarray(xi, dtype=float)
    w, v = xi[:3], xi[3:]
    tau = np.linalg.norm(w)
    b = 0.5 * np.sinc(tau / (2.0 * np.pi)) ** 2
    c = 1.0 / 6.0 - tau**2 / 120.0 if tau < 1e-2 else (tau - np.sin(tau)) / tau**3
    W = hat(w)
    T = np.eye(4)
    T[:3, :3] = exp_so3(w)
    T[:3, 3] = v + b * (W @ v) + c * (W @ (W @ v))
    return T
""",
    "log_se3_answer": """
def log_se3(T):
    T = np.asarray(T, dtype=float)
    w = log_so3(T[:3, :3])
    tau = np.linalg.norm(w)
    h = 0.5 * tau
    d = 1.0 / 12.0 + tau**2 / 720.0 if tau < 1e-2 else (1.0 - h / np.tan(h)) / tau**2
    W = hat(w)
    p = T[:3, 3]
    return np.concatenate([w, p - 0.5 * (W @ p) + d * (W @ (W @ p))])
""",
}

# -- V by its closed form only: 0/0 = NaN at w = 0 and 1e-300, all digits lost at 1e-8 (where
# 1 - cos tau rounds to 0). Only the translation at tiny angles fails; the rotation block
# comes from exp_so3 and stays right.
EXP_SE3_NO_SERIES = """
def exp_se3(xi):
    xi = np.asarray(xi, dtype=float)
    v, w = xi[:3], xi[3:]
    tau = np.linalg.norm(w)
    W = hat(w)
    V = np.eye(3) + (1 - np.cos(tau)) / tau**2 * W + (tau - np.sin(tau)) / tau**3 * (W @ W)
    T = np.eye(4)
    T[:3, :3] = exp_so3(w)
    T[:3, 3] = V @ v
    return T
"""

# -- "up to sign" at tau = pi: the twist is made canonical by negating all of it, (-v, -w), when
# the first entry of w is negative. The second twist at pi is (v + w x p, -w), not (-v, -w):
# the half turn about (-1, 2, 2)/3 (its log_so3 axis has a negative first entry) and the
# random axes with one fail at pi. Below 1e-12 from pi nothing changes.
LOG_SE3_UP_TO_SIGN = """
def log_se3_right(T):
    T = np.asarray(T, dtype=float)
    w = log_so3(T[:3, :3])
    tau = np.linalg.norm(w)
    h = 0.5 * tau
    d = 1.0 / 12.0 + tau**2 / 720.0 if tau < 1e-2 else (1.0 - h / np.tan(h)) / tau**2
    W = hat(w)
    p = T[:3, 3]
    return np.concatenate([p - 0.5 * (W @ p) + d * (W @ (W @ p)), w])


def log_se3(T):
    xi = log_se3_right(T)
    if np.pi - np.linalg.norm(xi[3:]) < 1e-12 and xi[3] < 0:
        return -xi  # "at pi the twist is defined up to sign"
    return xi
"""

# -- a right answer that returns the other twist at tau = pi, (v + w x p, -w): full marks.
LOG_SE3_OTHER_TWIST_AT_PI = (
    LOG_SE3_UP_TO_SIGN.split("\n\ndef log_se3(T):")[0]
    + """

def log_se3(T):
    xi = log_se3_right(T)
    v, w = xi[:3], xi[3:]
    if np.pi - np.linalg.norm(w) < 1e-12:  # the second twist: (v + w x p, -w)
        return np.concatenate([v + np.cross(w, np.asarray(T, dtype=float)[:3, 3]), -w])
    return xi
"""
)

# -- a right logarithm that insists on the bottom row (0, 0, 0, 1) exactly: scipy.linalg.expm
# leaves rounding errors there, so it refuses 6 of the 12 expm-made inputs of the two generic
# cells (ValueError) and loses both; every other cell's transforms come from exp_se3, whose
# bottom row is exact, and pass.
LOG_SE3_EXACT_BOTTOM_ROW = (
    LOG_SE3_UP_TO_SIGN.split("\n\ndef log_se3(T):")[0]
    + """

def log_se3(T):
    if not np.array_equal(np.asarray(T, dtype=float)[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError("T is not a homogeneous transform")
    return log_se3_right(T)
"""
)

# -- arctan(sin / cos) for the angle: off by pi beyond |theta| = pi/2, 0 instead of pi at the
# half turn; the transforms made from 4 and 10 rad wrap to |theta| > pi/2. Small angles pass.
LOG_SE2_ARCTAN = """
def log_se2(T):
    T = np.asarray(T, dtype=float)
    theta = np.arctan(T[1, 0] / T[0, 0])
    h = 0.5 * theta
    f = 1.0 - theta**2 / 12.0 if abs(theta) < 1e-4 else h / np.tan(h)
    px, py = T[0, 2], T[1, 2]
    return np.array([f * px + h * py, f * py - h * px, theta])
"""

# -- atan2 of the entry (1, 0) without the fix: a half turn whose entry is -0.0 gives -pi,
# outside (-pi, pi] (and V^-1 of -pi negates the translation). Only the half turns fail.
LOG_SE2_MINUS_PI = LOG_SE2_ARCTAN.replace(
    "np.arctan(T[1, 0] / T[0, 0])", "np.arctan2(T[1, 0], T[0, 0])"
)

# -- the translation rotated the wrong way: V(-theta) v instead of V(theta) v. The error is
# 2 (1 - cos theta)/theta |v| (theta |v| at small angles): fails every translation cell; it
# vanishes only at theta = 0 and 2 pi. The rotation block is right.
EXP_SE2_WRONG_SIGN = """
def exp_se2(xi):
    vx, vy, theta = np.asarray(xi, dtype=float)
    a = np.sinc(theta / np.pi)
    b = 0.5 * theta * np.sinc(theta / (2.0 * np.pi)) ** 2
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, a * vx + b * vy], [s, c, -b * vx + a * vy], [0.0, 0.0, 1.0]])
"""

SE3_CELLS = ("hat_se3", "vee_se3", "exp_se3", "log_se3")

# student: (answer cells replaced, the grade ids that must score 0; every other cell scores full)
MISTAKES: dict[str, tuple[dict[str, str], set[str]]] = {
    "without_v": (
        {"exp_se3_answer": EXP_SE3_WITHOUT_V, "log_se3_answer": LOG_SE3_WITHOUT_V},
        {
            "exp_se3_generic_translation",
            "exp_se3_perpendicular_translation",
            "exp_se3_tiny_translation",
            "exp_se3_large_translation",
            "log_se3_generic_translation",
            "log_se3_perpendicular_translation",
            "log_se3_tiny_translation",
            "log_se3_near_pi_translation",
            "log_se3_at_pi",
            "log_se3_beyond_pi_translation",
        },
    ),
    "twist_swapped": (
        SWAPPED,
        {
            "hat_se3_generic",
            "hat_se3_special",
            "vee_se3_generic",
            "vee_se3_rounding",
            "exp_se3_generic_rotation",
            "exp_se3_generic_translation",
            "exp_se3_perpendicular_translation",
            "exp_se3_screw_translation",
            "exp_se3_tiny_rotation",
            "exp_se3_tiny_translation",
            "exp_se3_large_rotation",
            "exp_se3_large_translation",
            "log_se3_generic_rotation",
            "log_se3_generic_translation",
            "log_se3_perpendicular_translation",
            "log_se3_tiny_rotation",
            "log_se3_tiny_translation",
            "log_se3_near_pi_rotation",
            "log_se3_near_pi_translation",
            "log_se3_at_pi",
            "log_se3_beyond_pi_rotation",
            "log_se3_beyond_pi_translation",
        },
    ),
    "v_without_series": ({"exp_se3_answer": EXP_SE3_NO_SERIES}, {"exp_se3_tiny_translation"}),
    "up_to_sign_at_pi": ({"log_se3_answer": LOG_SE3_UP_TO_SIGN}, {"log_se3_at_pi"}),
    "other_twist_at_pi": ({"log_se3_answer": LOG_SE3_OTHER_TWIST_AT_PI}, set()),
    "exact_bottom_row": (
        {"log_se3_answer": LOG_SE3_EXACT_BOTTOM_ROW},
        {"log_se3_generic_rotation", "log_se3_generic_translation"},
    ),
    "arctan_log_se2": (
        {"log_se2_answer": LOG_SE2_ARCTAN},
        {"log_se2_wide", "log_se2_at_pi", "log_se2_large"},
    ),
    "minus_pi_log_se2": ({"log_se2_answer": LOG_SE2_MINUS_PI}, {"log_se2_at_pi"}),
    "exp_se2_wrong_sign": (
        {"exp_se2_answer": EXP_SE2_WRONG_SIGN},
        {"exp_se2_generic_translation", "exp_se2_tiny_translation", "exp_se2_large_translation"},
    ),
}
