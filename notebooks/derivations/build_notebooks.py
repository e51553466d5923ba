# ruff: noqa: E501 (the notebooks' LaTeX display lines are long)
"""Write the six derivation notebooks of this folder with nbformat.

Run ``python notebooks/derivations/build_notebooks.py`` from the repository root after
editing a notebook's content here; the notebooks are written without outputs. The test
suite checks that the committed notebooks are exactly what this script writes.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.notebooknode import NotebookNode

HERE = Path(__file__).resolve().parent

KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}


def md(cell_id: str, text: str) -> NotebookNode:
    """A markdown cell with a fixed id (so regenerating gives identical files)."""
    return nbformat.v4.new_markdown_cell(text.strip("\n"), id=cell_id)


def code(cell_id: str, text: str) -> NotebookNode:
    """A code cell with a fixed id and no outputs."""
    return nbformat.v4.new_code_cell(text.strip("\n"), id=cell_id)


# ---------------------------------------------------------------------------------------
# 01 The hat map and the Lemma
# ---------------------------------------------------------------------------------------

NB01 = [
    md(
        "title",
        r"""
# The hat map and the Lemma

For $a \in \mathbb{R}^3$ the *hat map* gives the $3 \times 3$ matrix $[a]_\times$ with
$[a]_\times b = a \times b$ for every $b \in \mathbb{R}^3$. This notebook checks, with SymPy
and for a general (not necessarily unit) vector $a$, the three facts the derivation of
Rodrigues' formula rests on: that matrix really is the cross product, it is skew-symmetric,
and its square and cube obey the Lemma. It then checks how the hat map and the exponential
behave under a change of coordinates by a rotation $Q$, which the logarithm chapter uses. Each claim is closed by an `assert` that fails if
the claim is false, so the notebook runs to the end only if every claim holds.

As in the lecture, components are written with superscripts, $a = (a^1, a^2, a^3)$, so
$(a^1)^2$ is the square of the first component.
""",
    ),
    code("imports", "import sympy as sp"),
    md(
        "hat-definition",
        r"""
## The cross product as a matrix

Writing out $a \times b$ component by component and reading off the coefficients of
$b^1, b^2, b^3$ gives

$$
[a]_\times = \begin{bmatrix} 0 & -a^3 & a^2 \\ a^3 & 0 & -a^1 \\ -a^2 & a^1 & 0 \end{bmatrix}.
$$ (eq-d01-hat)

SymPy confirms $[a]_\times b - a \times b = 0$ for symbolic $a$ and $b$ (SymPy's
`Matrix.cross` is the reference for the cross product).
""",
    ),
    code(
        "cross-product",
        r"""
a1, a2, a3, b1, b2, b3 = sp.symbols("a^1 a^2 a^3 b^1 b^2 b^3", real=True)
a = sp.Matrix([a1, a2, a3])
b = sp.Matrix([b1, b2, b3])
A = sp.Matrix([[0, -a3, a2], [a3, 0, -a1], [-a2, a1, 0]])  # [a]_x

assert sp.expand(A * b - a.cross(b)) == sp.zeros(3, 1)
A
""",
    ),
    md(
        "skew-text",
        r"""
## Skew symmetry

$[a]_\times^\top = -[a]_\times$, so $[a]_\times$ lies in $\mathfrak{so}(3)$, the skew-symmetric
$3 \times 3$ matrices. Equivalently $b^\top [a]_\times b = b \cdot (a \times b) = 0$ for every
$b$, and the diagonal is zero, so $\operatorname{Tr}[a]_\times = 0$. Also
$[a]_\times a = a \times a = 0$: the vector $a$ spans the kernel of $[a]_\times$ (for $a \ne 0$).
""",
    ),
    code(
        "skew",
        r"""
assert A.T + A == sp.zeros(3, 3)
assert sp.expand((b.T * A * b)[0, 0]) == 0
assert A.trace() == 0
assert sp.expand(A * a) == sp.zeros(3, 1)
""",
    ),
    md(
        "lemma-text",
        r"""
## The Lemma

**Lemma.** For every $a \in \mathbb{R}^3$,

$$
[a]_\times^2 = a a^\top - \lVert a \rVert^2 I ,
$$ (eq-d01-lemma-square)

$$
[a]_\times^3 = -\lVert a \rVert^2 [a]_\times .
$$ (eq-d01-lemma-cube)

*Why.* For any $b$, $[a]_\times^2 b = a \times (a \times b) = a (a \cdot b) - b (a \cdot a)$,
which is $(a a^\top - \lVert a \rVert^2 I) b$. Multiplying the first identity on the right by
$[a]_\times$ and using $a^\top [a]_\times = -([a]_\times a)^\top = 0$ gives the second.
SymPy checks both as polynomial identities in $a^1, a^2, a^3$; no unit-length assumption
is made.
""",
    ),
    code(
        "lemma-square",
        r"""
a_norm2 = a1**2 + a2**2 + a3**2  # ||a||^2
lemma_square = A**2 - (a * a.T - a_norm2 * sp.eye(3))
assert sp.expand(lemma_square) == sp.zeros(3, 3)
A**2
""",
    ),
    code(
        "lemma-cube",
        r"""
lemma_cube = A**3 - (-a_norm2 * A)
assert sp.expand(lemma_cube) == sp.zeros(3, 3)
assert sp.expand(a.T * A) == sp.zeros(1, 3)
""",
    ),
    md(
        "unit-consequence",
        r"""
## What the Lemma says for a unit axis

For a unit axis $\omega$ ($\lVert \omega \rVert = 1$) and $W = [\omega]_\times$ the Lemma reads

$$
W^2 = \omega \omega^\top - I, \qquad W^3 = -W .
$$

So $W^2 \ne -I$: since $W^2 \omega = \omega (\omega^\top \omega) - \omega = 0$, the matrix $W^2$
sends the axis to zero, while $-I$ does not.

> **Note (lecture erratum 2).** The lecture states $W^2 = WW = -W^\top W = -I$. That is false:
> $W^\top W = I - \omega\omega^\top$ is the projector onto the plane orthogonal to $\omega$, not
> $I$. What the derivation of Rodrigues' formula needs is only $W^3 = -W$, the unit case of
> the Lemma. The notebook *The pattern of the powers of W* checks this for unit $\omega$.

Here is the same fact for a general $a$: $[a]_\times^\top [a]_\times = \lVert a \rVert^2 I - a a^\top$,
and $[a]_\times^2 a = 0$.
""",
    ),
    code(
        "unit-consequence-check",
        r"""
assert sp.expand(A.T * A - (a_norm2 * sp.eye(3) - a * a.T)) == sp.zeros(3, 3)
assert sp.expand(A**2 * a) == sp.zeros(3, 1)
""",
    ),
    md(
        "conjugation-text",
        r"""
## The hat map under a change of coordinates

**Lemma.** For $Q \in SO(3)$ and $a \in \mathbb{R}^3$, and for every orthogonal $Q$ and square $A$,

$$
Q\,[a]_\times Q^\top = [Qa]_\times, \qquad Q\, e^{A} Q^\top = e^{QAQ^\top} .
$$ (eq-d01-conjugation)

A general rotation is built from a quaternion $q = (q_0, q_1, q_2, q_3) \ne 0$: with
$\lvert q\rvert^2 = q_0^2 + q_1^2 + q_2^2 + q_3^2$,

$$
Q = \frac{1}{\lvert q\rvert^2}\begin{bmatrix}
q_0^2 + q_1^2 - q_2^2 - q_3^2 & 2(q_1q_2 - q_0q_3) & 2(q_1q_3 + q_0q_2) \\
2(q_1q_2 + q_0q_3) & q_0^2 - q_1^2 + q_2^2 - q_3^2 & 2(q_2q_3 - q_0q_1) \\
2(q_1q_3 - q_0q_2) & 2(q_2q_3 + q_0q_1) & q_0^2 - q_1^2 - q_2^2 + q_3^2
\end{bmatrix} .
$$

Every rotation is of this form (the unit quaternions cover SO(3)). SymPy checks first that this
$Q$ is a rotation for all $q \ne 0$ ($Q^\top Q = QQ^\top = I$ and $\det Q = 1$, as identities of
rational functions), then the first identity with $a^1, a^2, a^3$ free, and the step of its
proof, $Q(x \times y) = (Qx) \times (Qy)$ through $\det[Qx\ Qy\ Qz] = \det Q \det[x\ y\ z]$.
The first identity fails for a reflection: with $Q = -I$ the left side is $[a]_\times$ and the
right side $-[a]_\times$.
""",
    ),
    code(
        "quaternion-rotation",
        r"""
q0, q1, q2, q3 = sp.symbols("q_0 q_1 q_2 q_3", real=True)
q_norm2 = q0**2 + q1**2 + q2**2 + q3**2  # |q|^2
M = sp.Matrix(
    [
        [q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
        [2 * (q1 * q2 + q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 - q0 * q1)],
        [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0**2 - q1**2 - q2**2 + q3**2],
    ]
)
Q = M / q_norm2


def hat(x):
    return sp.Matrix([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])


def cancel_matrix(X):
    # every entry as one reduced fraction; zero only if the entry is identically zero
    return X.applyfunc(sp.cancel)


assert cancel_matrix(Q.T * Q - sp.eye(3)) == sp.zeros(3, 3)
assert cancel_matrix(Q * Q.T - sp.eye(3)) == sp.zeros(3, 3)
assert sp.cancel(Q.det() - 1) == 0
""",
    ),
    code(
        "hat-conjugation",
        r"""
hat_conjugation = Q * A * Q.T - hat(Q * a)
assert cancel_matrix(hat_conjugation) == sp.zeros(3, 3)
assert hat(a) == A
reflection = -sp.eye(3)
assert sp.expand(reflection * A * reflection.T - hat(reflection * a)) != sp.zeros(3, 3)

# the step of the proof: Q (x cross y) = (Q x) cross (Q y), via det[Qx Qy Qz] = det Q det[x y z]
x, y, z = (sp.Matrix(sp.symbols(f"{name}^1:4", real=True)) for name in "xyz")
assert cancel_matrix(Q * x.cross(y) - (Q * x).cross(Q * y)) == sp.zeros(3, 1)
triple = sp.Matrix.hstack(Q * x, Q * y, Q * z).det() - Q.det() * sp.Matrix.hstack(x, y, z).det()
assert sp.cancel(triple) == 0
""",
    ),
    md(
        "exp-conjugation-text",
        r"""
The exponential identity follows from $(QAQ^\top)^n = QA^nQ^\top$ term by term in the series.
That holds for $n = 0$ ($QQ^\top = I$, checked above) and, by induction, because of the step
$(QAQ^\top)(QBQ^\top) = Q(AB)Q^\top$ for all square $A$, $B$ (take $B = A^n$). SymPy checks the
step for $3 \times 3$ matrices $A$, $B$ with all 18 entries free and the general $Q$ above.
With $Q = M/\lvert q\rvert^2$ and multiplied by $\lvert q\rvert^8$ it is an identity of
polynomial matrices, $(MAM^\top)(MBM^\top) = \lvert q\rvert^4\, M(AB)M^\top$; it is multiplied out over the polynomial ring
$\mathbb{Q}[q, A, B]$ (SymPy's `DomainMatrix`, much faster than `expand` here). The step needs
$Q^\top Q = I$: with $M$ in place of $M^\top$ in the middle it fails. A third check computes
the powers directly: $(QAQ^\top)^k = QA^kQ^\top$ for $k = 1, 2$ with $A$ general.
""",
    ),
    code(
        "exp-conjugation",
        r"""
from sympy.polys.matrices import DomainMatrix

X = sp.Matrix(3, 3, sp.symbols("x_1:4(1:4)"))  # A, 9 free entries
Y = sp.Matrix(3, 3, sp.symbols("y_1:4(1:4)"))  # B, 9 free entries
ring = sp.QQ[(q0, q1, q2, q3, *X, *Y)]


def over_ring(matrix):
    return DomainMatrix.from_Matrix(matrix).convert_to(ring)


Md, Xd, Yd = over_ring(M), over_ring(X), over_ring(Y)
q_norm2_ring = ring.from_sympy(q_norm2)
step_lhs = (Md * Xd * Md.transpose()) * (Md * Yd * Md.transpose())  # |q|^8 (Q A Q^T)(Q B Q^T)
step_rhs = Md * (Xd * Yd) * Md.transpose() * q_norm2_ring**2  # |q|^8 Q (A B) Q^T
assert (step_lhs - step_rhs).is_zero_matrix
not_orthogonal = (Md * Xd * Md) * (Md * Yd * Md.transpose())  # M^T replaced by M
assert not (not_orthogonal - step_rhs).is_zero_matrix

conjugated = Md * Xd * Md.transpose()  # |q|^4 Q A Q^T
power, conjugated_power = over_ring(sp.eye(3)), over_ring(sp.eye(3))
for k in range(1, 3):  # (M A M^T)^k = |q|^(4k-4) M A^k M^T, i.e. (Q A Q^T)^k = Q A^k Q^T
    power, conjugated_power = power * Xd, conjugated_power * conjugated
    assert (conjugated_power - Md * power * Md.transpose() * q_norm2_ring ** (2 * k - 2)).is_zero_matrix
""",
    ),
    md(
        "axis-rotation-text",
        r"""
## A rotation about any axis, from a rotation about $e_3$

The proof that every rotation is an exponential (the Proposition in the chapter on the
logarithm) uses the Lemma with $a = e_3 = (0, 0, 1)$: if $u = Qe_3$ is the third column of
$Q \in SO(3)$, then

$$
Q \begin{bmatrix} \cos\varphi & -\sin\varphi & 0 \\ \sin\varphi & \cos\varphi & 0 \\ 0 & 0 & 1 \end{bmatrix} Q^\top
= Q \exp([e_3]_\times\varphi)\, Q^\top = \exp([u]_\times \varphi) .
$$ (eq-d01-axis-rotation)

SymPy checks that the block matrix is Rodrigues' formula $I + \sin\varphi\, E + (1 - \cos\varphi) E^2$
for $E = [e_3]_\times$, that $u$ is a unit vector, and that conjugating by the general $Q$ gives
Rodrigues' formula for the axis $u$.
""",
    ),
    code(
        "axis-rotation",
        r"""
phi = sp.Symbol("varphi", real=True)
e3 = sp.Matrix([0, 0, 1])
E = hat(e3)
block = sp.Matrix([[sp.cos(phi), -sp.sin(phi), 0], [sp.sin(phi), sp.cos(phi), 0], [0, 0, 1]])
rodrigues_e3 = sp.eye(3) + sp.sin(phi) * E + (1 - sp.cos(phi)) * E**2
assert sp.simplify(block - rodrigues_e3) == sp.zeros(3, 3)

u = Q * e3
assert sp.cancel((u.T * u)[0, 0] - 1) == 0
U = hat(u)
rodrigues_u = sp.eye(3) + sp.sin(phi) * U + (1 - sp.cos(phi)) * U**2
assert cancel_matrix(Q * block * Q.T - rodrigues_u) == sp.zeros(3, 3)
""",
    ),
]

# ---------------------------------------------------------------------------------------
# 02 The pattern of the powers of W
# ---------------------------------------------------------------------------------------

NB02 = [
    md(
        "title",
        r"""
# The pattern of the powers of W

Let $\omega \in \mathbb{R}^3$ be a unit axis and $W = [\omega]_\times$. The exponential series
$e^{W\tau} = \sum_{n \ge 0} (W\tau)^n / n!$ collapses to Rodrigues' formula because the powers
of $W$ repeat with period four, up to sign:

$$
W^{2k+1} = (-1)^k W, \qquad W^{2k} = (-1)^{k+1} W^2 \qquad (k \ge 1).
$$ (eq-d02-pattern)

This notebook computes $W^n$ for $n = 0, \dots, 12$ with the unit-length constraint applied
exactly, checks the pattern, shows that $W^2 \ne -I$ (the lecture's claim), and checks the rule
for a vector $a$ of any length.
""",
    ),
    code(
        "imports",
        r"""
import sympy as sp
from IPython.display import Markdown, display
""",
    ),
    md(
        "constraint-text",
        r"""
## Applying $\lVert \omega \rVert = 1$ exactly

The entries of every $W^n$ are polynomials in $\omega^1, \omega^2, \omega^3$. To impose
$(\omega^1)^2 + (\omega^2)^2 + (\omega^3)^2 = 1$ exactly, each entry is divided (as a polynomial in
$\omega^3$) by $(\omega^1)^2 + (\omega^2)^2 + (\omega^3)^2 - 1$ and replaced by the remainder; this is
the same as replacing $(\omega^3)^2$ by $1 - (\omega^1)^2 - (\omega^2)^2$ everywhere. Two polynomial
matrices that have the same remainders are equal for every unit $\omega$. The helper
`on_unit_sphere` does this reduction; a claim "$X = Y$ for unit $\omega$" is asserted as
`on_unit_sphere(X - Y)` being the zero matrix.
""",
    ),
    code(
        "setup",
        r"""
w1, w2, w3 = sp.symbols("omega^1 omega^2 omega^3", real=True)
omega = sp.Matrix([w1, w2, w3])
W = sp.Matrix([[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]])  # W = [omega]_x
I3 = sp.eye(3)
ZERO = sp.zeros(3, 3)
unit_constraint = w1**2 + w2**2 + w3**2 - 1


def on_unit_sphere(M):
    # remainder of every entry on division by w1^2 + w2^2 + w3^2 - 1, as polynomials in w3
    return M.applyfunc(lambda entry: sp.rem(sp.expand(entry), unit_constraint, w3))


W
""",
    ),
    md(
        "w2-text",
        r"""
## $W^2$ is not $-I$

The Lemma with $\lVert\omega\rVert = 1$ gives $W^2 = \omega\omega^\top - I$. Hence
$W^2 \omega = 0$: the axis is in the kernel of $W^2$, so $W^2$ has rank two and cannot be
$-I$. Its trace is $-2$, not $-3$. The lecture's step $-W^\top W = -I$ fails because
$W^\top W = I - \omega\omega^\top$.
""",
    ),
    code(
        "w2-not-minus-identity",
        r"""
assert on_unit_sphere(W**2 - (omega * omega.T - I3)) == ZERO
assert on_unit_sphere(W**2 * omega) == sp.zeros(3, 1)
assert on_unit_sphere(W.T * W - (I3 - omega * omega.T)) == ZERO
assert on_unit_sphere(W**2 + I3) != ZERO  # W^2 + I = omega omega^T, not 0
assert sp.rem(sp.expand((W**2).trace()), unit_constraint, w3) == -2
on_unit_sphere(W**2)
""",
    ),
    md(
        "w3-text",
        r"""
## $W^3 = -W$ and the recursion

The unit case of the Lemma is $W^3 = -W$. Multiplying by $W^{m-1}$ gives
$W^{m+2} = -W^m$ for every $m \ge 1$. Starting from $W^1 = W$ and $W^2$, this recursion
produces exactly the pattern above: the odd powers alternate $W, -W, W, \dots$ and the even
powers (from $n = 2$) alternate $W^2, -W^2, W^2, \dots$. Only $W^0 = I$ is outside the pattern.
""",
    ),
    code(
        "w3",
        r"""
assert on_unit_sphere(W**3 + W) == ZERO
""",
    ),
    md(
        "table-text",
        r"""
## The powers $W^0, \dots, W^{12}$

Each power is computed by multiplying the previous (reduced) one by $W$ and reducing again.
The table names the matrix among $I, \pm W, \pm W^2$ that each power equals (for unit
$\omega$); the name is found by comparison, not typed in.
""",
    ),
    code(
        "powers-table",
        r"""
N_MAX = 12
powers = [I3]
for _ in range(N_MAX):
    powers.append(on_unit_sphere(powers[-1] * W))

candidates = {"I": I3, "W": W, "-W": -W, "W^2": W**2, "-W^2": -(W**2)}


def identify(M):
    matches = [name for name, C in candidates.items() if on_unit_sphere(M - C) == ZERO]
    assert len(matches) == 1, matches
    return matches[0]


names = [identify(P) for P in powers]
rows = ["| $n$ | $W^n$ equals |", "|---:|:---|"]
rows += [f"| {n} | ${name}$ |" for n, name in enumerate(names)]
display(Markdown("\n".join(rows)))
""",
    ),
    md(
        "pattern-text",
        r"""
## The pattern, asserted

For $k \ge 1$: $W^{2k+1} = (-1)^k W$ and $W^{2k} = (-1)^{k+1} W^2$. Every power up to
$n = 12$ is checked against these formulas.
""",
    ),
    code(
        "pattern",
        r"""
for k in range(1, N_MAX // 2 + 1):
    assert on_unit_sphere(powers[2 * k] - (-1) ** (k + 1) * W**2) == ZERO, 2 * k
for k in range(1, (N_MAX - 1) // 2 + 1):
    assert on_unit_sphere(powers[2 * k + 1] - (-1) ** k * W) == ZERO, 2 * k + 1
""",
    ),
    md(
        "general-text",
        r"""
## A vector of any length

For $a \in \mathbb{R}^3$ of any length, the Lemma $[a]_\times^3 = -\lVert a \rVert^2 [a]_\times$
gives the recursion $[a]_\times^{m+2} = -\lVert a \rVert^2 [a]_\times^m$ ($m \ge 1$), hence

$$
[a]_\times^{2k+1} = \left(-\lVert a \rVert^2\right)^k [a]_\times, \qquad
[a]_\times^{2k} = \left(-\lVert a \rVert^2\right)^{k-1} [a]_\times^2 \qquad (k \ge 1).
$$ (eq-d02-pattern-general)

With $\lVert a \rVert = 1$ this is the unit rule. These are plain polynomial identities in
$a^1, a^2, a^3$ (no constraint to apply); SymPy checks them up to $n = 13$.
""",
    ),
    code(
        "general-pattern",
        r"""
a1, a2, a3 = sp.symbols("a^1 a^2 a^3", real=True)
A = sp.Matrix([[0, -a3, a2], [a3, 0, -a1], [-a2, a1, 0]])  # [a]_x
a_norm2 = a1**2 + a2**2 + a3**2

A_powers = [I3]
for _ in range(13):
    A_powers.append(sp.expand(A_powers[-1] * A))

for k in range(1, 7):
    assert sp.expand(A_powers[2 * k + 1] - (-a_norm2) ** k * A) == ZERO, 2 * k + 1
    assert sp.expand(A_powers[2 * k] - (-a_norm2) ** (k - 1) * A**2) == ZERO, 2 * k
""",
    ),
]

# ---------------------------------------------------------------------------------------
# 03 Rodrigues' formula from the series
# ---------------------------------------------------------------------------------------

NB03 = [
    md(
        "title",
        r"""
# Rodrigues' formula from the exponential series

For a unit axis $\omega$, $W = [\omega]_\times$ and an angle $\tau$, the matrix exponential is
the series (it starts at $n = 0$, with the identity)

$$
e^{W\tau} = \sum_{n=0}^{\infty} \frac{(W\tau)^n}{n!} .
$$

This notebook reduces the partial sums of this series with the pattern of the powers of $W$,
identifies the coefficients of $I$, $W$ and $W^2$ with the Taylor polynomials of $1$,
$\sin\tau$ and $1 - \cos\tau$, and so obtains Rodrigues' formula

$$
e^{W\tau} = I + s_\tau W + v_\tau W^2, \qquad s_\tau = \sin\tau,\ v_\tau = 1 - \cos\tau .
$$ (eq-d03-rodrigues)

It then derives the version for a vector of any length, and measures numerically how fast
the truncated series converges.
""",
    ),
    code(
        "imports",
        r"""
import math

import matplotlib.pyplot as plt
import numpy as np
import scipy.linalg
import sympy as sp
from IPython.display import display
""",
    ),
    code(
        "setup",
        r"""
w1, w2, w3 = sp.symbols("omega^1 omega^2 omega^3", real=True)
tau = sp.Symbol("tau", real=True)
W = sp.Matrix([[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]])  # W = [omega]_x
I3 = sp.eye(3)
ZERO = sp.zeros(3, 3)
unit_constraint = w1**2 + w2**2 + w3**2 - 1


def on_unit_sphere(M):
    # remainder of every entry on division by w1^2 + w2^2 + w3^2 - 1, as polynomials in w3
    return M.applyfunc(lambda entry: sp.rem(sp.expand(entry), unit_constraint, w3))
""",
    ),
    md(
        "reduction-text",
        r"""
## Every power of $W$ is a combination of $I$, $W$, $W^2$

For unit $\omega$ the Lemma gives $W^3 = -W$ (asserted below, with the constraint
$\lVert\omega\rVert = 1$ applied exactly as in the previous notebook). Hence multiplying
$\alpha I + \beta W + \gamma W^2$ by $W$ gives $\alpha W + \beta W^2 + \gamma W^3
= (\alpha - \gamma) W + \beta W^2$: in coefficients,

$$
(\alpha, \beta, \gamma) \;\mapsto\; (0,\ \alpha - \gamma,\ \beta).
$$

Starting from $W^0 = I \leftrightarrow (1, 0, 0)$ this map generates
$W^{2k+1} = (-1)^k W$ and $W^{2k} = (-1)^{k+1} W^2$.
""",
    ),
    code(
        "reduction",
        r"""
assert on_unit_sphere(W**3 + W) == ZERO

alpha, beta, gamma = sp.symbols("alpha beta gamma")
product = (alpha * I3 + beta * W + gamma * W**2) * W
assert on_unit_sphere(product - ((alpha - gamma) * W + beta * W**2)) == ZERO


def times_w(coefficients):
    # coefficients (alpha, beta, gamma) of alpha I + beta W + gamma W^2, multiplied by W
    alpha, beta, gamma = coefficients
    return (0, alpha - gamma, beta)
""",
    ),
    md(
        "partial-sum-text",
        r"""
## The partial sums

Write the partial sum as
$S_N = \sum_{n=0}^{N} \frac{(W\tau)^n}{n!} = p_N(\tau) I + q_N(\tau) W + r_N(\tau) W^2$.
The function below accumulates $p_N, q_N, r_N$ from the coefficient map. As a check that the
bookkeeping is right, the result is compared with the partial sum computed by plain matrix
multiplication for $N = 10$.
""",
    ),
    code(
        "partial-sums",
        r"""
def partial_sum_coefficients(N):
    # (p_N, q_N, r_N) with sum_{n<=N} (W tau)^n / n! = p_N I + q_N W + r_N W^2
    p = q = r = sp.Integer(0)
    coefficients = (1, 0, 0)  # W^0 = I
    for n in range(N + 1):
        term = tau**n / sp.factorial(n)
        p += coefficients[0] * term
        q += coefficients[1] * term
        r += coefficients[2] * term
        coefficients = times_w(coefficients)
    return sp.expand(p), sp.expand(q), sp.expand(r)


p10, q10, r10 = partial_sum_coefficients(10)
S10 = sum(((W * tau) ** n / sp.factorial(n) for n in range(11)), ZERO)
assert on_unit_sphere(S10 - (p10 * I3 + q10 * W + r10 * W**2)) == ZERO

p7, q7, r7 = partial_sum_coefficients(7)
display(sp.Eq(sp.Symbol("q_7"), q7), sp.Eq(sp.Symbol("r_7"), r7))
""",
    ),
    md(
        "taylor-text",
        r"""
## The coefficients are the Taylor polynomials of $1$, $\sin\tau$, $1 - \cos\tau$

$q_N$ collects the odd powers with alternating signs, $\tau - \tau^3/3! + \tau^5/5! - \cdots$,
and $r_N$ the even powers from $\tau^2$, $\tau^2/2! - \tau^4/4! + \tau^6/6! - \cdots$.
SymPy's `series` gives the Taylor polynomials of $\sin\tau$ and $1 - \cos\tau$ of degree $N$;
they agree with $q_N$ and $r_N$ exactly for every $N$ up to 24, and $p_N = 1$.
""",
    ),
    code(
        "taylor",
        r"""
for N in range(0, 25):
    p, q, r = partial_sum_coefficients(N)
    assert p == 1, N
    assert sp.expand(q - sp.series(sp.sin(tau), tau, 0, N + 1).removeO()) == 0, N
    assert sp.expand(r - sp.series(1 - sp.cos(tau), tau, 0, N + 1).removeO()) == 0, N
""",
    ),
    md(
        "closed-form-text",
        r"""
## The closed form

The series of $\sin\tau$ and $\cos\tau$ converge for every $\tau$, so letting $N \to \infty$:

$$
e^{W\tau} = I + \sin\tau \, W + (1 - \cos\tau)\, W^2 = I + s_\tau W + v_\tau W^2 .
$$

> **Note (lecture errata 1 and 3).** The lecture's first definition of $e^{At}$ starts the sum at
> $n = 1$, which drops $I$; and its expanded series lost the exponents of $[\omega]_\times$ (it
> reads $[\omega]_\times \tau^2/2!$ where $[\omega]_\times^2 \tau^2/2!$ is meant). The sums above start
> at $n = 0$ and use the true powers.

An independent check: $R(\tau) = I + s_\tau W + v_\tau W^2$ satisfies the differential equation
that defines $e^{W\tau}$, namely $R'(\tau) = W R(\tau)$ with $R(0) = I$; by uniqueness of the
solution, $R(\tau) = e^{W\tau}$.
""",
    ),
    code(
        "ode-check",
        r"""
R = I3 + sp.sin(tau) * W + (1 - sp.cos(tau)) * W**2
assert on_unit_sphere(R.diff(tau) - W * R) == ZERO
assert R.subs(tau, 0) == I3
""",
    ),
    md(
        "general-text",
        r"""
## A vector of any length

Now let $a \in \mathbb{R}^3$ be any nonzero vector (the lecture's aside uses a non-unit
"$\omega$" here; in this course $\omega$ is always a unit axis), $A = [a]_\times$,
$\nu = \lVert a \rVert$, and $t$ a real parameter (a time; the angle turned is $\nu t$).
The Lemma gives
$A^3 = -\nu^2 A$, so multiplication by $A$ acts on coefficients as
$(\alpha, \beta, \gamma) \mapsto (0, \alpha - \nu^2\gamma, \beta)$, and the partial sums become

$$
\sum_{n=0}^{N} \frac{(At)^n}{n!} = I + \Big(\sum_{2k+1 \le N} \frac{(-\nu^2)^k t^{2k+1}}{(2k+1)!}\Big) A
+ \Big(\sum_{1 \le k,\ 2k \le N} \frac{(-\nu^2)^{k-1} t^{2k}}{(2k)!}\Big) A^2 ,
$$

whose coefficients are the Taylor polynomials of $\sin(\nu t)/\nu$ and $(1 - \cos(\nu t))/\nu^2$.
So

$$
e^{[a]_\times t} = I + \frac{\sin(\lVert a\rVert t)}{\lVert a\rVert}\, [a]_\times
+ \frac{1 - \cos(\lVert a\rVert t)}{\lVert a\rVert^2}\, [a]_\times^2 .
$$ (eq-d03-rodrigues-general)

With $a = w = \omega\tau$ and $t = 1$ this is the formula for a rotation vector. Below: the
coefficient polynomials are checked against `series` for $N \le 20$, and the closed form is
checked against the series of the matrix exponential itself, $\sum_{n \le 12} (At)^n / n!$
computed by matrix multiplication with $a^1, a^2, a^3$ free.
""",
    ),
    code(
        "general-coefficients",
        r"""
nu = sp.Symbol("nu", positive=True)  # nu = ||a||
t = sp.Symbol("t", real=True)


def general_coefficients(N):
    # (p_N, q_N, r_N) with sum_{n<=N} (A t)^n / n! = p_N I + q_N A + r_N A^2
    p = q = r = sp.Integer(0)
    alpha, beta, gamma = 1, 0, 0
    for n in range(N + 1):
        term = t**n / sp.factorial(n)
        p, q, r = p + alpha * term, q + beta * term, r + gamma * term
        alpha, beta, gamma = 0, alpha - nu**2 * gamma, beta
    return sp.expand(p), sp.expand(q), sp.expand(r)


for N in range(0, 21):
    p, q, r = general_coefficients(N)
    assert p == 1, N
    q_series = sp.series(sp.sin(nu * t) / nu, t, 0, N + 1).removeO()
    r_series = sp.series((1 - sp.cos(nu * t)) / nu**2, t, 0, N + 1).removeO()
    assert sp.expand(q - q_series) == 0, N
    assert sp.expand(r - r_series) == 0, N
""",
    ),
    code(
        "general-matrix-series",
        r"""
a1, a2, a3 = sp.symbols("a^1 a^2 a^3", real=True)
A = sp.Matrix([[0, -a3, a2], [a3, 0, -a1], [-a2, a1, 0]])  # [a]_x
N = 12
matrix_series = sp.zeros(3, 3)
term = sp.eye(3)
for n in range(N + 1):
    matrix_series += term
    term = sp.expand(term * A * t / (n + 1))

closed_form_q = sp.series(sp.sin(nu * t) / nu, t, 0, N + 1).removeO()
closed_form_r = sp.series((1 - sp.cos(nu * t)) / nu**2, t, 0, N + 1).removeO()
norm_a = sp.sqrt(a1**2 + a2**2 + a3**2)
closed_form = I3 + closed_form_q.subs(nu, norm_a) * A + closed_form_r.subs(nu, norm_a) * A**2
assert sp.expand(matrix_series - closed_form) == ZERO
""",
    ),
    md(
        "numeric-text",
        r"""
## How fast the truncated series converges

Numerically, for the unit axis $\omega = (1, 2, 2)/3$ and a few angles, the plot shows the
error $\lVert S_N - e^{W\tau} \rVert_2$ of the partial sum against $N$, with
`scipy.linalg.expm` as the reference. Because $\lVert W^n \rVert_2 \le 1$, the error is at most the
tail of the scalar series, $\sum_{n > N} \tau^n / n!$ (dashed); the code asserts this bound
(up to rounding) and that 25 terms reach rounding level for $\tau \le 3$. Larger angles need
more terms before the factorial wins, which is one reason to use the closed form.
""",
    ),
    code(
        "numeric-convergence",
        r"""
axis = {w1: sp.Rational(1, 3), w2: sp.Rational(2, 3), w3: sp.Rational(2, 3)}
W_num = np.array(W.subs(axis), dtype=float)
angles = [0.1, 1.0, np.pi / 2, 3.0]
orders = np.arange(0, 31)

fig, ax = plt.subplots(figsize=(6.4, 4.0))
for angle in angles:
    reference = scipy.linalg.expm(W_num * angle)
    partial, term = np.zeros((3, 3)), np.eye(3)
    errors, bounds = [], []
    for n in orders:
        partial = partial + term
        term = term @ (W_num * angle) / (n + 1)
        errors.append(np.linalg.norm(partial - reference, 2))
        bounds.append(sum(angle**m / math.factorial(m) for m in range(n + 1, n + 80)))
    errors, bounds = np.array(errors), np.array(bounds)
    assert np.all(errors <= bounds + 1e-14), angle
    assert errors[25] < 1e-13, angle
    (line,) = ax.semilogy(orders, np.maximum(errors, 1e-17), "o-", ms=3, label=f"τ = {angle:.3g}")
    ax.semilogy(orders, bounds, "--", color=line.get_color(), lw=0.8)
ax.set_xlabel("N (highest power kept)")
ax.set_ylabel("‖S_N − expm(Wτ)‖₂")
ax.set_ylim(1e-17, 10)
ax.set_title("Truncation error of the exponential series (dashed: tail bound)")
ax.legend()
plt.show()
""",
    ),
]

# ---------------------------------------------------------------------------------------
# 04 The exponential is a rotation
# ---------------------------------------------------------------------------------------

IDEAL_SETUP = r"""
w1, w2, w3 = sp.symbols("omega^1 omega^2 omega^3", real=True)
s, c, v = sp.symbols("s_tau c_tau v_tau", real=True)
omega = sp.Matrix([w1, w2, w3])
W = sp.Matrix([[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]])  # W = [omega]_x
I3 = sp.eye(3)
ZERO = sp.zeros(3, 3)

relations = [v - (1 - c), s**2 + c**2 - 1, w1**2 + w2**2 + w3**2 - 1]
generators = (v, s, w3, c, w1, w2)
basis = sp.groebner(relations, *generators, order="lex")
assert set(basis.exprs) == {sp.expand(r) for r in relations}  # already a Groebner basis


def normal_form(expr):
    # remainder of expr modulo v = 1 - c, s^2 + c^2 = 1 and ||omega||^2 = 1
    return sp.reduced(sp.expand(expr), relations, *generators, order="lex")[1]


def normal_form_matrix(M):
    return M.applyfunc(normal_form)


R = I3 + s * W + v * W**2  # Rodrigues' formula
"""

IDEAL_TEXT = r"""
## Working modulo the relations

Rodrigues' formula is $R = I + s_\tau W + v_\tau W^2$. The entries of everything below are
polynomials in $\omega^1, \omega^2, \omega^3, s_\tau, c_\tau, v_\tau$, subject to three
relations: $v_\tau = 1 - c_\tau$, $s_\tau^2 + c_\tau^2 = 1$, and $\lVert\omega\rVert^2 = 1$.
These three polynomials form a Gröbner basis (their leading terms $v_\tau$, $s_\tau^2$,
$(\omega^3)^2$ share no variable; SymPy confirms it), so `normal_form` (SymPy's `reduced`)
returns a unique remainder: a claim $X = Y$ holds for every unit $\omega$ and every $\tau$ when
`normal_form(X - Y)` is zero.
"""

NB04 = [
    md(
        "title",
        r"""
# The exponential is a rotation

For a unit axis $\omega$, $W = [\omega]_\times$ and any angle $\tau$, Rodrigues' formula
$R = e^{W\tau} = I + s_\tau W + v_\tau W^2$ (with $s_\tau = \sin\tau$, $c_\tau = \cos\tau$,
$v_\tau = 1 - \cos\tau$) gives a rotation: $R^\top R = I$ and $\det R = 1$, so $R \in SO(3)$.
This notebook checks both symbolically, and checks the lecture's expanded $3 \times 3$ form of
$R$ entry by entry (the printed version has typos).
""",
    ),
    code("imports", "import sympy as sp"),
    md("ideal-text", IDEAL_TEXT),
    code("setup", IDEAL_SETUP),
    md(
        "orthogonal-text",
        r"""
## $R^\top R = I$ and $\det R = 1$

The lecture's argument: $(e^{W\tau})^\top = e^{W^\top\tau} = e^{-W\tau}$, the inverse of $e^{W\tau}$;
and $\det e^{W\tau} = e^{\operatorname{Tr}(W)\,\tau} = e^0 = 1$. In terms of the closed form,
$R^\top = I - s_\tau W + v_\tau W^2$ is the same formula with $\tau \to -\tau$ ($s_\tau$ is odd,
$v_\tau$ even). SymPy checks these ingredients and the two conclusions directly on the closed form.
""",
    ),
    code(
        "orthogonal",
        r"""
assert sp.expand(R.T - (I3 - s * W + v * W**2)) == ZERO
assert W.trace() == 0
assert normal_form_matrix(R.T * R - I3) == ZERO
assert normal_form_matrix(R * R.T - I3) == ZERO
assert normal_form(R.det() - 1) == 0
""",
    ),
    md(
        "expanded-text",
        r"""
## The expanded matrix, entry by entry

The lecture prints $R$ in two expanded forms. Corrected, the second reads

$$
R = \begin{bmatrix}
(\omega^1)^2 v_\tau + c_\tau & \omega^1\omega^2 v_\tau - \omega^3 s_\tau & \omega^1\omega^3 v_\tau + \omega^2 s_\tau \\
\omega^1\omega^2 v_\tau + \omega^3 s_\tau & (\omega^2)^2 v_\tau + c_\tau & \omega^2\omega^3 v_\tau - \omega^1 s_\tau \\
\omega^1\omega^3 v_\tau - \omega^2 s_\tau & \omega^2\omega^3 v_\tau + \omega^1 s_\tau & (\omega^3)^2 v_\tau + c_\tau
\end{bmatrix}
$$ (eq-d04-expanded)

and the first has the same off-diagonal entries, with the diagonal written as

$$
r_{11} = 1 - v_\tau\big((\omega^2)^2 + (\omega^3)^2\big), \quad
r_{22} = 1 - v_\tau\big((\omega^1)^2 + (\omega^3)^2\big), \quad
r_{33} = 1 - v_\tau\big((\omega^1)^2 + (\omega^2)^2\big)
$$

(equal to the second form's diagonal because $(\omega^1)^2 + (\omega^2)^2 + (\omega^3)^2 = 1$ and
$1 - v_\tau = c_\tau$).

> **Note (lecture erratum 4).** In the first printed form, entry (3,2) lacks the index of $\omega$
> (it is $\omega^2\omega^3 v_\tau + \omega^1 s_\tau$) and entry (3,3) reads $(\omega')^2$ where
> $(\omega^1)^2$ is meant. In the second form, (3,2) is $\omega^2\omega^3 v_\tau + \omega^1 s_\tau$ and
> (3,3) is $(\omega^3)^2 v_\tau + c_\tau$.

All nine entries of both forms are checked against $I + s_\tau W + v_\tau W^2$.
""",
    ),
    code(
        "expanded-forms",
        r"""
form_1 = sp.Matrix(
    [
        [1 - v * (w2**2 + w3**2), w1 * w2 * v - w3 * s, w1 * w3 * v + w2 * s],
        [w1 * w2 * v + w3 * s, 1 - v * (w1**2 + w3**2), w2 * w3 * v - w1 * s],
        [w1 * w3 * v - w2 * s, w2 * w3 * v + w1 * s, 1 - v * (w1**2 + w2**2)],
    ]
)
form_2 = sp.Matrix(
    [
        [w1**2 * v + c, w1 * w2 * v - w3 * s, w1 * w3 * v + w2 * s],
        [w1 * w2 * v + w3 * s, w2**2 * v + c, w2 * w3 * v - w1 * s],
        [w1 * w3 * v - w2 * s, w2 * w3 * v + w1 * s, w3**2 * v + c],
    ]
)
for name, form in [("first form", form_1), ("second form", form_2)]:
    for i in range(3):
        for j in range(3):
            assert normal_form(form[i, j] - R[i, j]) == 0, f"{name}, entry ({i + 1},{j + 1})"
form_2
""",
    ),
    md(
        "typos-text",
        r"""
The misprinted entries are really wrong, not just differently written: reading the missing
index in (3,2) as 2 or 3, or $(\omega')^2$ in (3,3) as $(\omega^3)^2$, gives a matrix that differs
from $R$ for general $\omega$ and $\tau$.
""",
    ),
    code(
        "typos",
        r"""
for wrong_32 in [w2 * w3 * v + w2 * s, w2 * w3 * v + w3 * s]:
    assert normal_form(wrong_32 - R[2, 1]) != 0
assert normal_form(1 - v * (w3**2 + w2**2) - R[2, 2]) != 0
""",
    ),
]

# ---------------------------------------------------------------------------------------
# 05 The logarithm
# ---------------------------------------------------------------------------------------

NB05 = [
    md(
        "title",
        r"""
# The logarithm: recovering the axis and the angle

Given $R = I + s_\tau W + v_\tau W^2$ with $W = [\omega]_\times$, $\lVert\omega\rVert = 1$, the
logarithm recovers $(\omega, \tau)$. The textbook formulas read the angle from the trace and
the axis from the skew-symmetric part:

$$
\tau = \arccos\frac{\operatorname{Tr} R - 1}{2}, \qquad
\omega = \frac{1}{2\sin\tau}\begin{bmatrix} r_{32} - r_{23} \\ r_{13} - r_{31} \\ r_{21} - r_{12} \end{bmatrix} .
$$ (eq-d05-textbook-log)

This notebook proves the facts behind them symbolically (trace, skew part, eigenvalues and
the range of the trace, the case $\tau = \pi$, the axis from the symmetric part at every angle,
and that they invert Rodrigues' formula for $0 < \tau < \pi$), then shows numerically where the
formulas lose accuracy, and how far the axis read from $(R + I)/2$ is off near $\pi$.
""",
    ),
    code(
        "imports",
        r"""
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp
from IPython.display import display
from scipy.spatial.transform import Rotation
""",
    ),
    md("ideal-text", IDEAL_TEXT),
    code("setup", IDEAL_SETUP),
    md(
        "trace-text",
        r"""
## The trace and the skew part

$\operatorname{Tr} R = 3 + v_\tau \operatorname{Tr} W^2 = 3 - 2 v_\tau = 1 + 2 c_\tau$, and since
$W^\top = -W$ and $(W^2)^\top = W^2$,

$$
R - R^\top = 2 s_\tau W ,
$$ (eq-d05-skew-part)

whose entries below the diagonal are $r_{32} - r_{23} = 2\omega^1 s_\tau$,
$r_{13} - r_{31} = 2\omega^2 s_\tau$, $r_{21} - r_{12} = 2\omega^3 s_\tau$. The axis is fixed by
$R$: $R\omega = \omega$.

> **Note (lecture erratum 5).** The lecture writes
> $e^{[\omega]\tau} - (e^{[\omega]\tau})^\top = e^{-[\omega]\tau} - e^{-[\omega]\tau}$, which would be
> zero. The correct statement is $e^{W\tau} - e^{-W\tau} = 2 \sin\tau\, W$.
""",
    ),
    code(
        "trace-skew",
        r"""
assert normal_form(R.trace() - (1 + 2 * c)) == 0
assert normal_form_matrix(R - R.T - 2 * s * W) == ZERO
skew_entries = sp.Matrix([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
assert normal_form_matrix(skew_entries - 2 * s * omega) == sp.zeros(3, 1)
assert normal_form_matrix(R * omega - omega) == sp.zeros(3, 1)
""",
    ),
    md(
        "eigen-text",
        r"""
## Eigenvalues, and why the arccos is defined

The characteristic polynomial factors as

$$
\det(\lambda I - R) = (\lambda - 1)(\lambda^2 - 2 c_\tau \lambda + 1)
= (\lambda - 1)(\lambda - e^{i\tau})(\lambda - e^{-i\tau}) ,
$$

so the eigenvalues are $1$ (eigenvector $\omega$) and $e^{\pm i\tau}$, and
$\operatorname{Tr} R = 1 + 2\operatorname{Re} e^{i\tau} = 1 + 2\cos\tau$. As $\tau$ ranges over
$\mathbb{R}$ this takes every value in $[-1, 3]$ and no other (SymPy's `function_range`), so
$(\operatorname{Tr} R - 1)/2 \in [-1, 1]$ is always in the domain of $\arccos$.

> **Note (lecture erratum 6).** The lecture says $1 + 2\operatorname{Re}\lambda$ lies "between 0 and 1".
> It lies in $[-1, 3]$. In floating point the computed $(\operatorname{Tr} R - 1)/2$ can leave
> $[-1, 1]$ by rounding and must be clipped before taking $\arccos$.
""",
    ),
    code(
        "eigenvalues",
        r"""
lam = sp.Symbol("lambda")
tau = sp.Symbol("tau", real=True)
char_poly = normal_form((lam * I3 - R).det())
factored = (lam - 1) * (lam**2 - 2 * c * lam + 1)
assert sp.expand(char_poly - factored) == 0
display(sp.Eq(sp.Symbol(r"\det(\lambda I - R)"), factored))

quadratic = lam**2 - 2 * sp.cos(tau) * lam + 1
roots_product = (lam - sp.exp(sp.I * tau)) * (lam - sp.exp(-sp.I * tau))
assert sp.expand(sp.expand(roots_product) - quadratic.rewrite(sp.exp)) == 0

trace_range = sp.calculus.util.function_range(1 + 2 * sp.cos(tau), tau, sp.S.Reals)
assert trace_range == sp.Interval(-1, 3)
trace_range
""",
    ),
    md(
        "pi-text",
        r"""
## The angle $\tau = \pi$

At $\tau = \pi$: $s_\tau = 0$, $c_\tau = -1$, $v_\tau = 2$, so $R = I + 2W^2$ is symmetric,
$R - R^\top = 0$, and the skew-part formula gives $0/0$. The axis is found from the symmetric
part instead: by the Lemma $W^2 = \omega\omega^\top - I$, so

$$
\frac{R + I}{2} = I + W^2 = \omega\omega^\top .
$$ (eq-d05-axis-at-pi)

Column $j$ of $\omega\omega^\top$ is $\omega^j\,\omega$ and its diagonal entry is $(\omega^j)^2$. The
diagonal sums to $1$, so its largest entry is at least $1/3$; dividing that column by the square
root of its diagonal entry gives $\pm\omega$ (checked below as $x x^\top = \omega\omega^\top$ for the
normalised column $x$). Both signs are correct: $(\omega, \pi)$ and $(-\omega, \pi)$ give the
same $R$.

This holds at $\tau = \pi$ only. The next section gives the identity that holds at every angle,
and the one to use near $\pi$.

> **Note (lecture erratum 8).** The lecture's case split handles $\tau = 0$ only; at $\tau = \pi$
> the axis comes from $(R + I)/2$ as above.
""",
    ),
    code(
        "angle-pi",
        r"""
at_pi = {s: 0, c: -1, v: 2}
R_pi = R.subs(at_pi)
assert normal_form_matrix(R_pi - R_pi.T) == ZERO
outer = omega * omega.T
assert normal_form_matrix((R_pi + I3) / 2 - outer) == ZERO
assert normal_form(outer.trace() - 1) == 0
for j in range(3):
    column = outer[:, j]
    assert sp.simplify(column * column.T / outer[j, j] - outer) == ZERO
R_pi_flipped = (I3 + s * (-W) + v * (-W) ** 2).subs(at_pi)
assert sp.expand(R_pi_flipped - R_pi) == ZERO
""",
    ),
    md(
        "symmetric-text",
        r"""
## The axis from the symmetric part, at every angle

Rodrigues' formula and $W^2 = \omega\omega^\top - I$ give the symmetric part of $R$ at every angle:
$(R + R^\top)/2 = I + v_\tau W^2 = c_\tau I + v_\tau\,\omega\omega^\top$, that is,

$$
S := \frac{R + R^\top}{2} - \cos\tau\, I = (1 - \cos\tau)\,\omega\omega^\top .
$$ (eq-d05-symmetric-part)

Its diagonal is $v_\tau (\omega^j)^2$ and sums to $v_\tau$, so the largest diagonal entry
$S_{kk}$ is at least $v_\tau/3 > 0$ for $\tau \ne 0$. Column $k$ is $v_\tau\omega^k\,\omega$, with
squared norm $v_\tau S_{kk}$; divided by its norm it is $x = \pm\omega$ (checked as
$x x^\top = S / v_\tau = \omega\omega^\top$). The sign comes from the skew part:
$a = \operatorname{vee}\big((R - R^\top)/2\big) = s_\tau\omega$, so $a \cdot \omega = s_\tau > 0$ for
$0 < \tau < \pi$: keep the sign of $x$ that makes $a \cdot x > 0$. At $\tau = \pi$, $a = 0$ and either
sign is a logarithm.

At $\tau = \pi$ ($c_\tau = -1$, $v_\tau = 2$, $R$ symmetric) $S / v_\tau = (R + I)/2$: the previous section. Elsewhere $(R + I)/2$ is
*not* $\omega\omega^\top$:

$$
\frac{R + I}{2} = \omega\omega^\top + \frac{\sin\tau}{2}\, W + \frac{1 + \cos\tau}{2}\,(I - \omega\omega^\top) ,
$$ (eq-d05-r-plus-i)

so its column $k$ is $\omega^k\omega + \tfrac12 \sin\tau\,(\omega \times e_k) + O\big((\pi - \tau)^2\big)$,
and the axis read from it is turned away from $\omega$ by about
$\tfrac12 (\pi - \tau)\sqrt{1 - (\omega^k)^2}/\lvert\omega^k\rvert$, an error of order $\pi - \tau$.

SymPy checks both identities for a symbolic angle $\tau$ (with $\sin\tau$ and $\cos\tau$ as they are,
reduced modulo $\lVert\omega\rVert^2 = 1$ only), and the column, norm and sign facts modulo all three
relations.
""",
    ),
    code(
        "symmetric-part",
        r"""
unit_axis = [w1**2 + w2**2 + w3**2 - 1]


def modulo_unit_axis(expr):
    # remainder of expr modulo ||omega||^2 = 1; sin(tau) and cos(tau) stay as coefficients
    return sp.reduced(sp.expand(expr), unit_axis, w3, w1, w2)[1]


outer = omega * omega.T
R_sym_tau = I3 + sp.sin(tau) * W + (1 - sp.cos(tau)) * W**2
S_tau = (R_sym_tau + R_sym_tau.T) / 2 - sp.cos(tau) * I3
assert (S_tau - (1 - sp.cos(tau)) * outer).applyfunc(modulo_unit_axis) == ZERO
r_plus_i = outer + sp.sin(tau) / 2 * W + (1 + sp.cos(tau)) / 2 * (I3 - outer)
assert ((R_sym_tau + I3) / 2 - r_plus_i).applyfunc(modulo_unit_axis) == ZERO
assert (r_plus_i - outer).subs(tau, sp.pi) == ZERO  # (R + I)/2 = omega omega^T at pi only
assert ((r_plus_i - outer) * omega).applyfunc(modulo_unit_axis) == sp.zeros(3, 1)

S = (R + R.T) / 2 - c * I3
assert normal_form_matrix(S - v * outer) == ZERO
assert normal_form(S.trace() - v) == 0  # the largest diagonal entry is >= v_tau / 3
for k in range(3):
    column = S[:, k]
    assert normal_form((column.T * column)[0, 0] - v * S[k, k]) == 0
    assert normal_form_matrix(column * column.T - S[k, k] * S) == ZERO  # x x^T = S / v_tau
a = skew_entries / 2
assert normal_form_matrix(a - s * omega) == sp.zeros(3, 1)
assert normal_form((a.T * omega)[0, 0] - s) == 0  # a . omega = sin(tau)
""",
    ),
    md(
        "inverse-text",
        r"""
## The formulas invert Rodrigues' formula for $0 < \tau < \pi$

Apply the textbook formulas to the expanded $R$:

1. $(\operatorname{Tr} R - 1)/2$ reduces to $c_\tau = \cos\tau$, and $\arccos(\cos\tau) = \tau$ for
   $\tau \in (0, \pi)$: the derivative of $\arccos(\cos\tau)$ is
   $\sin\tau / \sqrt{1 - \cos^2\tau} = \sin\tau / \lvert\sin\tau\rvert = 1$ there (as
   $\sin\tau > 0$), and its value at $\tau = \pi/2$ is $\pi/2$.
2. $\sin(\arccos c_\tau) = \sqrt{1 - c_\tau^2} = \lvert s_\tau \rvert = s_\tau$, again because
   $s_\tau > 0$, so the recovered angle has the same sine.
3. The skew-part vector is $2 s_\tau \omega$ (shown above); dividing by $2 s_\tau \ne 0$ gives $\omega$.

So $\log(\exp(\omega, \tau)) = (\omega, \tau)$ for every unit $\omega$ and $\tau \in (0, \pi)$.
SymPy checks each step, with a positive symbol $\sigma$ standing for $s_\tau$.
""",
    ),
    code(
        "log-exp-identity",
        r"""
sigma = sp.Symbol("sigma", positive=True)  # stands for sin(tau) > 0 on (0, pi)
angle_from_trace = sp.acos(normal_form((R.trace() - 1) / 2))
assert angle_from_trace == sp.acos(c)

arccos_cos = sp.acos(sp.cos(tau))
slope = arccos_cos.diff(tau).subs(sp.cos(tau) ** 2, 1 - sp.sin(tau) ** 2).subs(sp.sin(tau), sigma)
assert sp.simplify(slope) == 1
assert arccos_cos.subs(tau, sp.pi / 2) == sp.pi / 2

sine_of_angle = sp.sin(angle_from_trace)
assert sine_of_angle == sp.sqrt(1 - c**2)
assert sine_of_angle.subs(c**2, 1 - sigma**2) == sigma  # c^2 = 1 - s^2, any sign of c

axis_recovered = normal_form_matrix(skew_entries) / (2 * sine_of_angle)
axis_recovered = axis_recovered.subs(c**2, 1 - sigma**2).subs(s, sigma)
assert sp.simplify(axis_recovered - omega) == sp.zeros(3, 1)
""",
    ),
    md(
        "branch-text",
        r"""
The pair is not unique (lecture erratum 9): $(\omega, \tau + 2\pi n)$ and $(-\omega, -\tau)$ give
the same $R$, and so does $(-\omega, 2\pi - \tau)$. The *principal* logarithm takes
$\tau \in [0, \pi]$; for a rotation by $\tau \in (\pi, 2\pi)$ about $\omega$ it returns
$(-\omega, 2\pi - \tau)$.
""",
    ),
    code(
        "branch",
        r"""
R_tau = I3 + sp.sin(tau) * W + (1 - sp.cos(tau)) * W**2
other_way = I3 + sp.sin(2 * sp.pi - tau) * (-W) + (1 - sp.cos(2 * sp.pi - tau)) * (-W) ** 2
negated = I3 + sp.sin(-tau) * (-W) + (1 - sp.cos(-tau)) * (-W) ** 2
assert sp.expand(other_way - R_tau) == ZERO
assert sp.expand(negated - R_tau) == ZERO
""",
    ),
    md(
        "numeric-text",
        r"""
## Where the textbook formulas lose accuracy

In floating point the textbook formulas at the top (written out below as
`textbook_formula`, with the arccos argument clipped to $[-1, 1]$) are accurate for angles well
inside $(0, \pi)$ but not at the ends:

* **$\tau \to \pi$.** $\cos\tau$ is flat near $\pi$, so rounding of order $10^{-16}$ in the trace
  moves the recovered angle by about $10^{-16}/(\pi - \tau)$, and $\sin\tau$ is tiny, so the
  division amplifies the rounding in $r_{32} - r_{23}$ and friends. The error grows as
  $\pi - \tau$ shrinks, and below about $10^{-8}$ the computed trace is exactly $-1$: the result
  is garbage.
* **$\tau \to 0$.** The product $\tau / (2\sin\tau)$ is well conditioned, so the rotation vector
  stays accurate while the formula can be evaluated at all. But once $\cos\tau$ rounds to
  exactly $1$ (for $\tau$ below about $10^{-8}$), the recovered angle is $0$ and the
  formula is $0/0$ = NaN.

A robust logarithm takes the angle from $\operatorname{atan2}(\lVert a\rVert, (\operatorname{Tr} R - 1)/2)$,
switches method near $\pi$ (the axis from $S = (R + R^\top)/2 - \cos\tau\, I$, as above; not from
$(R + I)/2$, see the last section) and uses a series for $\tau/(2\sin\tau)$ near $0$ (notebook
*Small-angle series*). Here SciPy's
`Rotation.from_matrix(R).as_rotvec()` stands in for such a robust method. Both are compared with
the true rotation vector $w = \omega\tau$ over 20 random axes; the plot shows the largest relative
error $\lVert \hat w - w \rVert / \tau$.
""",
    ),
    code(
        "numeric-comparison",
        r"""
def textbook_formula(R):
    # tau = arccos((tr R - 1) / 2), omega = (r32 - r23, r13 - r31, r21 - r12) / (2 sin tau)
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return angle * skew / (2 * np.sin(angle))


rng = np.random.default_rng(20261214)
axes = rng.normal(size=(20, 3))
axes /= np.linalg.norm(axes, axis=1, keepdims=True)
gaps = 10.0 ** -np.arange(1, 15.5, 0.5)  # pi - tau near pi, and tau itself near 0


def worst_relative_errors(angles):
    textbook, scipy_errors = [], []
    for angle in angles:
        t_err, s_err = [], []
        for axis in axes:
            w = angle * axis
            R_num = Rotation.from_rotvec(w).as_matrix()
            with np.errstate(divide="ignore", invalid="ignore"):
                t_err.append(np.linalg.norm(textbook_formula(R_num) - w) / angle)
            s_err.append(np.linalg.norm(Rotation.from_matrix(R_num).as_rotvec() - w) / angle)
        textbook.append(np.max(t_err))  # NaN if any axis gave NaN
        scipy_errors.append(np.max(s_err))
    return np.array(textbook), np.array(scipy_errors)


near_pi_textbook, near_pi_scipy = worst_relative_errors(np.pi - gaps)
near_0_textbook, near_0_scipy = worst_relative_errors(gaps)

fig, (ax_pi, ax_0) = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
for ax, textbook, robust, title in [
    (ax_pi, near_pi_textbook, near_pi_scipy, "τ → π  (x-axis: π − τ)"),
    (ax_0, near_0_textbook, near_0_scipy, "τ → 0  (x-axis: τ)"),
]:
    ax.loglog(gaps, np.maximum(textbook, 1e-17), "o-", label="textbook formula")
    ax.loglog(gaps, np.maximum(robust, 1e-17), "s-", label="SciPy as_rotvec")
    failed = np.isnan(textbook)
    if failed.any():
        ax.loglog(gaps[failed], np.ones(failed.sum()), "kx", ms=8, label="textbook: NaN (0/0)")
    ax.set_title(title)
    ax.set_xlabel("π − τ" if ax is ax_pi else "τ")
    ax.invert_xaxis()
    ax.legend()
ax_pi.set_ylabel("max relative error ‖ŵ − w‖ / τ")
ax_pi.set_ylim(1e-17, 1e10)
plt.show()
""",
    ),
    md(
        "numeric-assert-text",
        r"""
What the plot shows, asserted: SciPy's result is at rounding level everywhere; the textbook
formula is at rounding level for moderate angles, loses many digits close to $\pi$ (worse than
$10^{-6}$ at $\pi - \tau = 10^{-6}$, with no meaningful digit left at $10^{-8}$), and returns NaN
for tiny angles.
""",
    ),
    code(
        "numeric-assertions",
        r"""
assert np.all(near_pi_scipy < 1e-13) and np.all(near_0_scipy < 1e-13)
assert near_pi_textbook[0] < 1e-13 and np.all(near_0_textbook[:10] < 1e-13)
assert near_pi_textbook[gaps == 1e-6][0] > 1e-6
assert near_pi_textbook[gaps == 1e-8][0] > 1
assert np.all(np.isnan(near_0_textbook[gaps <= 1e-9]))
print(
    f"worst textbook error near pi: {np.nanmax(near_pi_textbook):.1e}; "
    f"worst SciPy error: {max(near_pi_scipy.max(), near_0_scipy.max()):.1e}"
)
""",
    ),
    md(
        "r-plus-i-text",
        r"""
## The axis from $(R + I)/2$ near $\pi$

Near $\pi$ the axis must come from the symmetric part. Reading it from $(R + I)/2$, which equals
$\omega\omega^\top$ only at $\tau = \pi$, leaves the error of order $\pi - \tau$ predicted by
{eq}`eq-d05-r-plus-i`. Both methods below take the column of largest diagonal entry, normalise
it, fix the sign by $a \cdot x > 0$, and multiply by the angle
$\operatorname{atan2}(\lVert a\rVert, (\operatorname{Tr} R - 1)/2)$; they differ only in the matrix the
column comes from. The plot shows the worst error $\lVert \hat w - w\rVert$ of the rotation vector
over the same 20 random axes, against the first-order prediction
$\tfrac{\pi}{2}(\pi - \tau)\sqrt{1 - (\omega^k)^2}/\lvert\omega^k\rvert$ (worst axis; dashed).
""",
    ),
    code(
        "r-plus-i",
        r"""
def axis_from_column(M, a):
    # the column of M with the largest diagonal entry, normalised, with a . x >= 0
    k = int(np.argmax(np.diag(M)))
    x = M[:, k] / np.linalg.norm(M[:, k])
    return -x if a @ x < 0 else x


def rotation_vector_errors(angle, axis):
    R_num = Rotation.from_rotvec(angle * axis).as_matrix()
    a = np.array([R_num[2, 1] - R_num[1, 2], R_num[0, 2] - R_num[2, 0], R_num[1, 0] - R_num[0, 1]]) / 2
    cos_angle = (np.trace(R_num) - 1) / 2
    recovered = np.arctan2(np.linalg.norm(a), cos_angle)
    symmetric = (R_num + R_num.T) / 2 - cos_angle * np.eye(3)
    plus_identity = (R_num + np.eye(3)) / 2
    return [
        np.linalg.norm(recovered * axis_from_column(M, a) - angle * axis)
        for M in (symmetric, plus_identity)
    ]


pi_gaps = 10.0 ** -np.arange(1, 15.5, 0.5)
errors = np.array([[rotation_vector_errors(np.pi - gap, axis) for axis in axes] for gap in pi_gaps])
symmetric_errors, plus_identity_errors = errors[:, :, 0], errors[:, :, 1]
k_of_axis = np.argmax(axes**2, axis=1)  # the largest diagonal entry of omega omega^T
omega_k = np.abs(axes[np.arange(len(axes)), k_of_axis])
predicted = np.pi / 2 * pi_gaps[:, None] * np.sqrt(1 - omega_k**2) / omega_k

fig, ax = plt.subplots(figsize=(6, 4))
ax.loglog(pi_gaps, np.maximum(plus_identity_errors.max(axis=1), 1e-17), "o-", label="column of (R + I)/2")
ax.loglog(pi_gaps, np.maximum(symmetric_errors.max(axis=1), 1e-17), "s-", label="column of (R + Rᵀ)/2 − cos τ I")
ax.loglog(pi_gaps, predicted.max(axis=1), "k--", lw=0.8, label="(π/2)(π − τ)·√(1 − ωₖ²)/|ωₖ|")
ax.set_xlabel("π − τ")
ax.set_ylabel("max ‖ŵ − w‖")
ax.set_ylim(1e-17, 1)
ax.invert_xaxis()
ax.legend()
plt.show()
""",
    ),
    md(
        "r-plus-i-assert-text",
        r"""
What the plot shows, asserted: the symmetric part gives the rotation vector to rounding at every
distance from $\pi$. The error of $(R + I)/2$ follows the first-order prediction per axis (within
1 % for $10^{-10} \le \pi - \tau \le 10^{-3}$), so it is proportional to $\pi - \tau$: a fitted
log-log slope of 1, and a factor 100 between $\pi - \tau = 10^{-4}$ and $10^{-6}$. It is at most
$(\pi/\sqrt 2)(\pi - \tau)$ (since $(\omega^k)^2 \ge 1/3$), far above $10^{-7}$ at
$\pi - \tau = 10^{-6}$.
""",
    ),
    code(
        "r-plus-i-assertions",
        r"""
assert symmetric_errors.max() < 1e-14
first_order = (pi_gaps >= 1e-10) & (pi_gaps <= 1e-3)
ratio = plus_identity_errors[first_order] / predicted[first_order]
assert np.all(np.abs(ratio - 1) < 0.01), ratio
slope = np.polyfit(np.log10(pi_gaps[first_order]), np.log10(plus_identity_errors[first_order].max(axis=1)), 1)[0]
assert abs(slope - 1) < 0.01, slope
worst = plus_identity_errors.max(axis=1)
assert np.isclose(worst[pi_gaps == 1e-4][0] / worst[pi_gaps == 1e-6][0], 100, rtol=0.01)
assert np.all(plus_identity_errors <= np.pi / np.sqrt(2) * pi_gaps[:, None] * (1 + 1e-6) + 1e-15)
assert worst[pi_gaps == 1e-6][0] > 1e-7
print(
    f"(R + I)/2: {worst[pi_gaps == 1e-4][0]:.1e} at pi - tau = 1e-4, "
    f"{worst[pi_gaps == 1e-6][0]:.1e} at 1e-6; symmetric part: {symmetric_errors.max():.1e}"
)
""",
    ),
]

# ---------------------------------------------------------------------------------------
# 06 Small-angle series
# ---------------------------------------------------------------------------------------

NB06 = [
    md(
        "title",
        r"""
# Small-angle series

Three functions of the angle appear in the exponential and the logarithm for a rotation vector
$w = \omega\tau$ (so $\tau = \lVert w \rVert$):

$$
e^{[w]_\times} = I + \frac{\sin\tau}{\tau}[w]_\times + \frac{1 - \cos\tau}{\tau^2}[w]_\times^2,
\qquad
w = \frac{\tau}{2\sin\tau}\begin{bmatrix} r_{32} - r_{23} \\ r_{13} - r_{31} \\ r_{21} - r_{12} \end{bmatrix} .
$$

Each of $\sin\tau/\tau$, $(1 - \cos\tau)/\tau^2$ and $\tau/(2\sin\tau)$ is $0/0$ at $\tau = 0$,
and the middle one also loses its digits to cancellation for small $\tau$ in floating point.
Near $0$ an implementation replaces them by a few terms of their Taylor series. This notebook
derives the series with SymPy and computes, for $k$ terms, the angle below which the
truncation error is below one rounding error $\varepsilon\,\lvert f(\tau)\rvert$, where
$\varepsilon = 2^{-52}$ is the double-precision machine epsilon.
""",
    ),
    code(
        "imports",
        r"""
import functools
import math

import mpmath
import numpy as np
import sympy as sp
from IPython.display import Markdown, display
""",
    ),
    md(
        "series-text",
        r"""
## The series

$$
\frac{\sin\tau}{\tau} = \sum_{j \ge 0} \frac{(-1)^j \tau^{2j}}{(2j+1)!}, \qquad
\frac{1 - \cos\tau}{\tau^2} = \sum_{j \ge 0} \frac{(-1)^j \tau^{2j}}{(2j+2)!},
$$ (eq-d06-series-exp)

$$
\frac{\tau}{2\sin\tau} = \frac12 + \frac{\tau^2}{12} + \frac{7\tau^4}{720} + \frac{31\tau^6}{30240} + \cdots
$$ (eq-d06-series-log)

The first two follow from the series of $\sin$ and $\cos$; SymPy's `series` agrees with these
coefficients to order $\tau^{18}$. The third has only positive coefficients (it does not
alternate); its first four are checked, and the whole series is checked independently:
multiplied by the series of $\sin\tau/\tau$ it must give exactly $1/2$.
""",
    ),
    code(
        "series",
        r"""
tau = sp.Symbol("tau", positive=True)
ORDER = 20  # series up to tau^18
functions = {
    r"\sin\tau/\tau": sp.sin(tau) / tau,
    r"(1 - \cos\tau)/\tau^2": (1 - sp.cos(tau)) / tau**2,
    r"\tau/(2\sin\tau)": tau / (2 * sp.sin(tau)),
}
SINC, COSC, LOGC = functions
series = {name: sp.series(f, tau, 0, ORDER).removeO() for name, f in functions.items()}
for name, poly in series.items():
    display(Markdown(f"${name} = {sp.latex(poly.series(tau, 0, 9))}$"))

sinc_expected = sum((-1) ** j * tau ** (2 * j) / sp.factorial(2 * j + 1) for j in range(10))
cosc_expected = sum((-1) ** j * tau ** (2 * j) / sp.factorial(2 * j + 2) for j in range(10))
assert sp.expand(series[SINC] - sinc_expected) == 0
assert sp.expand(series[COSC] - cosc_expected) == 0

log_coefficients = [
    sp.Rational(1, 2),
    sp.Rational(1, 12),
    sp.Rational(7, 720),
    sp.Rational(31, 30240),
]
for j, expected in enumerate(log_coefficients):
    assert series[LOGC].coeff(tau, 2 * j) == expected, j
assert all(series[LOGC].coeff(tau, 2 * j) > 0 for j in range(ORDER // 2))
product = sp.expand(series[LOGC] * series[SINC])
assert sum(product.coeff(tau, n) * tau**n for n in range(ORDER)) == sp.Rational(1, 2)
""",
    ),
    md(
        "cancellation-text",
        r"""
## Why a branch is needed: cancellation

In double precision, $\cos\tau$ rounds to exactly $1$ once $\tau$ is below about $10^{-8}$,
and before that $1 - \cos\tau$ keeps only about $\log_{10}(\tau^2/\varepsilon)$ correct digits.
So $(1 - \cos\tau)/\tau^2$ evaluated as written has relative error of order $\varepsilon/\tau^2$
and is $0$ instead of $1/2$ at $\tau = 10^{-8}$, while two terms of the series,
$1/2 - \tau^2/24$, are correct to full precision there. ($\sin\tau/\tau$ evaluated directly is
accurate for every $\tau \ne 0$, since $\sin$ itself is computed to full relative precision; it
needs a branch only at $\tau = 0$.) The reference values come from 60-digit arithmetic (mpmath).
""",
    ),
    code(
        "cancellation",
        r"""
mpmath.mp.dps = 60
eps = 2.0**-52


def cosc_reference(t):
    t = mpmath.mpf(t)
    return float(2 * mpmath.sin(t / 2) ** 2 / t**2)  # = (1 - cos t) / t^2, no cancellation


def relative_error(x, t):
    return abs(x - cosc_reference(t)) / cosc_reference(t)


angles = [1e-4, 1e-6, 1e-7, 1e-8]
direct_error = {t: relative_error((1 - np.cos(t)) / t**2, t) for t in angles}
series_error = {t: relative_error(0.5 - t**2 / 24, t) for t in angles}
assert direct_error[1e-8] == 1.0  # (1 - cos t) / t^2 evaluates to 0
assert direct_error[1e-6] > 1e-6 and direct_error[1e-7] > 1e-4
assert all(direct_error[t] <= 2 * eps / t**2 for t in angles)
assert all(series_error[t] <= eps for t in angles)
print("relative error of (1 - cos t)/t^2 as written:")
print({t: f"{e:.1e}" for t, e in direct_error.items()})
for t in [1e-3, 1e-5, 1e-7, 1e-12]:
    sinc_reference = float(mpmath.sin(mpmath.mpf(t)) / mpmath.mpf(t))
    assert abs(np.sin(t) / t - sinc_reference) <= 2 * eps * sinc_reference
""",
    ),
    md(
        "threshold-text",
        r"""
## How many terms, up to which angle

Keep the first $k$ nonzero terms $P_k(\tau)$ of the series of $f$; the first omitted term is
$t_k(\tau) = c_k \tau^{2k}$. The threshold $\tau_k$ is the angle at which
$\lvert t_k(\tau)\rvert = \varepsilon\,\lvert f(\tau)\rvert$ (solved with mpmath's `findroot`, starting
from $(\varepsilon\lvert f(0)\rvert/\lvert c_k\rvert)^{1/(2k)}$). Below $\tau_k$ the omitted term is
below one rounding error. For the whole remainder $f - P_k$:

* the first two series alternate, with terms decreasing in size (for $\tau < \sqrt 6$), so
  $\lvert f - P_k\rvert \le \lvert t_k\rvert$;
* for $\tau/(2\sin\tau)$ all terms are positive and successive coefficients shrink by a factor of
  about $1/\pi^2$, so the remainder exceeds $t_k$ only by a relative amount of order
  $\tau^2/\pi^2$; the check below uses $\lvert f - P_k - t_k\rvert \le \tau^2 \lvert t_k\rvert$.

So below $\tau_k$ the truncation error is at most $(1 + \tau_k^2)\,\varepsilon\,\lvert f(\tau)\rvert$,
one rounding error up to a factor within $0.3\%$ of $1$. The bounds are checked in 60-digit
arithmetic at 60 angles between $\tau_k/100$ and $\tau_k$, for $k = 1, \dots, 4$.
""",
    ),
    code(
        "thresholds",
        r"""
mp_functions = {
    SINC: lambda t: mpmath.sin(t) / t,
    COSC: lambda t: 2 * mpmath.sin(t / 2) ** 2 / t**2,
    LOGC: lambda t: t / (2 * mpmath.sin(t)),
}
eps_mp = mpmath.mpf(2) ** -52


def first_omitted_minus_eps_value(t, c_k, k, f):
    # |c_k| t^(2k) - eps f(t): zero at the threshold tau_k
    return c_k * t ** (2 * k) - eps_mp * f(t)


def first_terms(poly, k):
    return sum(poly.coeff(tau, 2 * j) * tau ** (2 * j) for j in range(k))


thresholds = {}
for name, poly in series.items():
    f = mp_functions[name]
    for k in range(1, 5):
        c_k = poly.coeff(tau, 2 * k)
        c_k_mp = mpmath.mpf(sp.Abs(c_k).p) / sp.Abs(c_k).q
        start = (eps * float(poly.coeff(tau, 0)) / float(abs(c_k))) ** (1 / (2 * k))
        gap = functools.partial(first_omitted_minus_eps_value, c_k=c_k_mp, k=k, f=f)
        tau_k = mpmath.findroot(gap, start)
        thresholds[name, k] = float(tau_k)
        P_k = sp.lambdify(tau, first_terms(poly, k), "mpmath")
        t_k = sp.lambdify(tau, c_k * tau ** (2 * k), "mpmath")
        for t in mpmath.linspace(tau_k / 100, tau_k, 60):
            value, remainder, next_term = f(t), f(t) - P_k(t), t_k(t)
            assert abs(next_term) <= eps_mp * value * (1 + mpmath.mpf(10) ** -30), (name, k)
            if name in (SINC, COSC):
                assert abs(remainder) <= abs(next_term), (name, k)
            else:
                assert abs(remainder - next_term) <= t**2 * abs(next_term), (name, k)
            assert abs(remainder) <= (1 + tau_k**2) * eps_mp * value, (name, k)

rows = ["| $k$ terms | " + " | ".join(f"${name}$" for name in series) + " |"]
rows.append("|---:|" + "---:|" * len(series))
for k in range(1, 5):
    rows.append(f"| {k} | " + " | ".join(f"{thresholds[name, k]:.3g}" for name in series) + " |")
display(Markdown("\n".join(rows)))
""",
    ),
    md(
        "threshold-summary",
        r"""
With one term ($f \approx f(0)$) the branch is exact to rounding only below about $10^{-8}$;
with three or four terms it covers angles up to about $0.01$ to $0.07$. The thresholds grow
with $k$, stay far below $1$, and for $k = 1$ agree with the closed form
$\tau_1 = \sqrt{\varepsilon\, f(0)/\lvert c_1\rvert}$:
""",
    ),
    code(
        "threshold-checks",
        r"""
for name, poly in series.items():
    values = [thresholds[name, k] for k in range(1, 5)]
    assert values == sorted(values) and values[-1] < 0.1, name
    one_term = math.sqrt(eps * float(poly.coeff(tau, 0) / abs(poly.coeff(tau, 2))))
    assert math.isclose(values[0], one_term, rel_tol=1e-6), name
""",
    ),
]

NOTEBOOKS = {
    "01-hat-map-and-lemma.ipynb": NB01,
    "02-w-power-pattern.ipynb": NB02,
    "03-rodrigues-from-series.ipynb": NB03,
    "04-exp-is-a-rotation.ipynb": NB04,
    "05-logarithm.ipynb": NB05,
    "06-small-angle-series.ipynb": NB06,
}


def build_notebooks() -> dict[str, NotebookNode]:
    """Return {file name: notebook} for the six derivation notebooks, without outputs."""
    notebooks = {}
    for name, cells in NOTEBOOKS.items():
        nb = nbformat.v4.new_notebook(
            cells=[nbformat.from_dict(cell) for cell in cells],
            metadata={
                "kernelspec": KERNELSPEC,
                "language_info": {"name": "python"},
                # the book renders text/markdown outputs (the tables) as MyST, not CommonMark
                "mystnb": {"render_markdown_format": "myst"},
            },
        )
        nbformat.validate(nb)
        notebooks[name] = nb
    return notebooks


def main() -> None:
    """Write every notebook next to this script."""
    for name, nb in build_notebooks().items():
        nbformat.write(nb, HERE / name)
        print(f"wrote {name}")


if __name__ == "__main__":
    main()
