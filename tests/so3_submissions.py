"""Wrong answers to so3-exp-log that several grading test modules submit: {answer cell: code}
texts, each a mistake a student makes. Cells not named keep the source solution."""

# the textbook logarithm: divides by sin(tau), wrong near and at pi
TEXTBOOK_LOG = """\
def log_so3(R):
    R = np.asarray(R, dtype=float)
    tau = np.arccos((np.trace(R) - 1) / 2)
    if tau == 0:
        return np.zeros(3)
    W = (R - R.T) / (2 * np.sin(tau))
    return tau * np.array([W[2, 1], W[0, 2], W[1, 0]])
"""
# hat with the signs swapped: every value is wrong (beyond any tolerance)
HAT_TRANSPOSED = """\
def hat(w):
    x, y, z = w
    return np.array([[0, z, -y], [-z, 0, x], [y, -x, 0]])
"""
# exp_so3 divides by the angle: NaN at w = 0 (numpy warns, does not raise)
EXP_ZERO_DIVISION = """\
def exp_so3(w):
    w = np.asarray(w, dtype=float)
    tau = np.linalg.norm(w)
    W = hat(w / tau)
    return np.eye(3) + np.sin(tau) * W + (1 - np.cos(tau)) * (W @ W)
"""
