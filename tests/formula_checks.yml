# Every display formula of the book's pages (the book/ entries of _toc.yml) and the checks that
# verify it (tests/test_formula_checks.py); a page without display formulas has no entry here.
# An entry names its formula by `label` (the `(eq-...)` after the closing $$, or `:label:` of
# {math}) or, for a formula without a label, by `formula`: a piece of its LaTeX (single-quoted,
# backslashes as in the page) found in exactly one display formula of the page.
# `checks` lists one or more of
#   'notebook: <derivation notebook>#<cell name>'   (notebooks/derivations/<name>.md, a code cell's first tag)
#   'page: <page>#<tag>'                                 (a code cell of book/<page>.md with :tags: [<tag>])
#   'test: tests/<file>.py::<test function>'
# and the named notebook or page cell must contain an assert that fails if the formula is wrong.

imu-example.md:
  - label: eq-imu-kinematics
    checks: ['page: imu-example#check-imu-kinematics']
  - label: eq-imu-frame-change
    checks:
      - 'page: imu-example#check-imu-kinematics'
      - 'notebook: 01-hat-map-and-lemma#hat-conjugation'
  - label: eq-imu-body
    checks:
      - 'page: imu-example#check-imu-integrators'
      - 'page: imu-example#check-imu-kinematics'
  - label: eq-imu-spatial
    checks:
      - 'page: imu-example#check-imu-kinematics'
      - 'page: imu-example#check-imu-frames'
  - label: eq-euler-rates
    checks: ['page: imu-example#check-imu-integrators']
  - label: eq-first-order-gram
    checks: ['page: imu-example#check-imu-integrators']
  - label: eq-first-order-drift
    checks: ['page: imu-example#check-imu-integrators']

lie-groups.md:
  - label: eq-exp-ln
    checks: ['page: lie-groups#check-lie-exp-ln']
  - formula: '\exp\begin{bmatrix} [w]_\times & v \\ 0 & 0 \end{bmatrix}'
    checks: ['page: lie-groups#check-lie-exp-ln']
  - formula: '\exp\begin{bmatrix} 0 & -\theta & v_1'
    checks: ['page: lie-groups#check-lie-exp-ln']

logarithm.md:
  - label: eq-log-symmetric-part
    checks:
      - 'notebook: 05-logarithm#symmetric-part'
      - 'page: logarithm#check-near-pi-axis'
  - label: eq-log-r-plus-i
    checks:
      - 'notebook: 05-logarithm#symmetric-part'
      - 'page: logarithm#check-near-pi-axis'
  - label: eq-rotation-about-u
    checks:
      - 'notebook: 01-hat-map-and-lemma#axis-rotation'
      - 'notebook: 01-hat-map-and-lemma#hat-conjugation'
      - 'notebook: 01-hat-map-and-lemma#exp-conjugation'
  - formula: '\operatorname{tr} R = 3 - 2 v_\tau = 1 + 2 c_\tau'
    checks:
      - 'notebook: 05-logarithm#trace-skew'
      - 'notebook: 05-logarithm#log-exp-identity'
      - 'page: logarithm#check-log-formulas'
  - formula: 'r_{32} - r_{23} = 2\omega^1 s_\tau'
    checks:
      - 'notebook: 05-logarithm#trace-skew'
      - 'page: logarithm#check-log-formulas'
  - formula: '\omega = \frac{1}{2 s_\tau}'
    checks: ['notebook: 05-logarithm#log-exp-identity']
  - formula: '\omega\omega^\top = \frac{R + I}{2}'
    checks:
      - 'notebook: 05-logarithm#angle-pi'
      - 'page: logarithm#check-log-formulas'
  - formula: '\exp\big([\omega]_\times(\tau + 2\pi n)\big)'
    checks:
      - 'page: logarithm#check-branches'
      - 'notebook: 05-logarithm#branch'
  - formula: '\tau = \operatorname{atan2}'
    checks: ['page: logarithm#check-log-formulas']

matrix-exponential.md:
  - label: eq-lti
    checks: ['page: matrix-exponential#check-matrix-exponential']
  - label: eq-lti-solution
    checks: ['page: matrix-exponential#check-matrix-exponential']
  - label: eq-expm-series
    checks: ['page: matrix-exponential#check-matrix-exponential']
  - label: eq-oscillator
    checks: ['page: matrix-exponential#check-matrix-exponential']

representations.md:
  - label: eq-gimbal-lock
    checks: ['page: representations#check-gimbal-lock']
  - label: eq-geodesic
    checks: ['page: representations#check-geodesic']

rodrigues.md:
  - formula: '\frac{1}{n!} \big([\omega]_\times \tau\big)^n'
    checks:
      - 'notebook: 03-rodrigues-from-series#partial-sums'
      - 'notebook: 03-rodrigues-from-series#numeric-convergence'
  - formula: 'W^2 = \omega\omega^\top - I, \qquad W^3 = -W'
    checks:
      - 'notebook: 02-w-power-pattern#w2-not-minus-identity'
      - 'notebook: 02-w-power-pattern#w3'
  - label: eq-w-powers
    checks: ['notebook: 02-w-power-pattern#pattern']
  - formula: 'e^{W\tau} &= I + W\tau + W^2\frac{\tau^2}{2!}'
    checks:
      - 'notebook: 03-rodrigues-from-series#partial-sums'
      - 'notebook: 03-rodrigues-from-series#taylor'
  - label: eq-rodrigues
    checks:
      - 'notebook: 03-rodrigues-from-series#taylor'
      - 'notebook: 03-rodrigues-from-series#ode-check'
  - label: eq-rodrigues-matrix
    checks: ['notebook: 04-exp-is-a-rotation#expanded-forms']
  - label: eq-rodrigues-nonunit
    checks:
      - 'notebook: 03-rodrigues-from-series#general-coefficients'
      - 'notebook: 03-rodrigues-from-series#general-matrix-series'
  - label: eq-rodrigues-rotvec
    checks: ['notebook: 03-rodrigues-from-series#general-matrix-series']
  - label: eq-small-angle
    checks:
      - 'notebook: 06-small-angle-series#series'
      - 'page: rodrigues#check-small-angle'
  - formula: '\big(e^{A}\big)^\top e^{A} = e^{-A} e^{A} = I'
    checks: ['notebook: 04-exp-is-a-rotation#orthogonal']
  - label: eq-det-exp-trace
    checks: ['page: rodrigues#check-det-exp-trace']
  - label: eq-det-exp-skew
    checks:
      - 'notebook: 04-exp-is-a-rotation#orthogonal'
      - 'page: rodrigues#check-det-exp-trace'

so3.md:
  - label: eq-point-velocity
    checks: ['page: so3#check-point-motion']
  - label: eq-point-solution
    checks: ['page: so3#check-point-motion']
  - label: eq-hat
    checks: ['notebook: 01-hat-map-and-lemma#cross-product']
  - label: eq-lemma-hat-powers
    checks:
      - 'notebook: 01-hat-map-and-lemma#lemma-square'
      - 'notebook: 01-hat-map-and-lemma#lemma-cube'
  - label: eq-triple-product
    checks:
      - 'notebook: 01-hat-map-and-lemma#cross-product'
      - 'notebook: 01-hat-map-and-lemma#lemma-square'
  - label: eq-lemma-cube-proof
    checks: ['notebook: 01-hat-map-and-lemma#lemma-cube']
  - label: eq-hat-conjugation
    checks:
      - 'notebook: 01-hat-map-and-lemma#hat-conjugation'
      - 'page: so3#check-point-motion'
  - label: eq-exp-conjugation
    checks: ['notebook: 01-hat-map-and-lemma#exp-conjugation']
  - label: eq-cross-rotated
    checks: ['notebook: 01-hat-map-and-lemma#hat-conjugation']
  - label: eq-hat-conjugation-proof
    checks:
      - 'notebook: 01-hat-map-and-lemma#hat-conjugation'
      - 'page: so3#check-point-motion'
  - label: eq-exp-conjugation-proof
    checks: ['notebook: 01-hat-map-and-lemma#exp-conjugation']

summary.md:
  - formula: 'e^{[\omega]_\times \tau} = I + s_\tau\, W + v_\tau\, W^2 \in SO(3)'
    checks:
      - 'notebook: 03-rodrigues-from-series#ode-check'
      - 'notebook: 04-exp-is-a-rotation#orthogonal'
  - formula: '\begin{cases}'
    checks:
      - 'notebook: 05-logarithm#trace-skew'
      - 'notebook: 05-logarithm#angle-pi'
      - 'notebook: 05-logarithm#log-exp-identity'

exercises.md:
  - formula: 'W^2 = \omega\omega^\top - I ,'
    checks: ['page: exercises#check-exercises-1-2']
  - formula: '\exp([w]_\times)\, w = \sum_{n=0}^{\infty}'
    checks: ['page: exercises#check-exercises-1-2']
  - formula: '\begin{bmatrix} 1 & -a \\ a & 1 \end{bmatrix}'
    checks: ['page: exercises#check-exercises-3-4']
  - formula: 'R_k &= R_z(k\alpha)'
    checks: ['page: exercises#check-exercises-3-4']
  - formula: 'R = I + W + W^2 = W + \omega\omega^\top,'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: 'W = \frac{1}{\sqrt3}\begin{bmatrix}'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: 'R = \frac13\begin{bmatrix}'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: 'R_a = \frac19\begin{bmatrix}'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: '\omega = \frac{1}{2}\begin{bmatrix} r_{32} - r_{23}'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: '\frac{R_b + I}{2} = \frac19'
    checks: ['page: exercises#check-exercises-5-6']
  - formula: 'R_z(\psi)\,R_y(\tfrac{\pi}{2})\,R_x(\phi)'
    checks: ['page: exercises#check-exercise-7']
  - formula: 'R^\top\frac{\partial R}{\partial\psi}'
    checks: ['page: exercises#check-exercise-7']
  - formula: '-\sin\theta & 0 & 1'
    checks: ['page: exercises#check-exercise-7']

se3.md:
  - label: eq-se3-group
    checks: ['page: se3#check-se3-group']
  - label: eq-twist-hat
    checks: ['page: se3#check-se3-twists', 'notebook: 07-twist-exponential#twist-powers']
  - label: eq-body-spatial-twist
    checks: ['page: se3#check-se3-twists']
  - label: eq-adjoint
    checks: ['notebook: 09-jacobians-adjoint#adjoint', 'page: se3#check-adjoint']
  - label: eq-ad
    checks: ['notebook: 09-jacobians-adjoint#adjoint']
  - label: eq-twist-order
    checks: ['page: se3#check-twist-order']

se3-exponential.md:
  - label: eq-twist-powers
    checks: ['notebook: 07-twist-exponential#twist-powers']
  - label: eq-exp-twist-four-term
    checks: ['notebook: 07-twist-exponential#four-term']
  - label: eq-exp-twist
    checks:
      - 'notebook: 07-twist-exponential#v-series'
      - 'notebook: 07-twist-exponential#exp-in-se3'
  - label: eq-v-matrix
    checks: ['notebook: 07-twist-exponential#v-series']
  - label: eq-v-grouped
    checks: ['notebook: 07-twist-exponential#v-series']
  - label: eq-v-small-angle
    checks:
      - 'notebook: 07-twist-exponential#v-small-angle'
      - 'page: se3-exponential#check-v-small-angle'
  - label: eq-pure-translation
    checks:
      - 'notebook: 07-twist-exponential#v-small-angle'
      - 'page: se3-exponential#check-v-small-angle'
  - label: eq-screw-axis
    checks: ['notebook: 07-twist-exponential#screw', 'page: se3-exponential#check-screw']
  - label: eq-screw
    checks: ['notebook: 07-twist-exponential#screw', 'page: se3-exponential#check-screw']

so3-jacobians.md:
  - label: eq-jacobian-definition
    checks: ['notebook: 09-jacobians-adjoint#jl-is-v']
  - label: eq-jacobians
    checks: ['notebook: 09-jacobians-adjoint#jl-is-v', 'page: so3-jacobians#check-jacobian-uses']
  - label: eq-jl-r-jr
    checks: ['notebook: 09-jacobians-adjoint#jl-r-jr', 'page: so3-jacobians#check-jacobian-uses']
  - label: eq-jacobian-inverses
    checks:
      - 'notebook: 09-jacobians-adjoint#jacobian-inverses'
      - 'notebook: 08-se3-logarithm#v-inverse'
  - label: eq-angular-velocity-jacobian
    checks: ['notebook: 09-jacobians-adjoint#jl-is-v', 'page: so3-jacobians#check-jacobian-uses']
  - label: eq-first-order-composition
    checks: ['page: so3-jacobians#check-jacobian-uses']

se3-logarithm.md:
  - label: eq-se3-log
    checks:
      - 'notebook: 08-se3-logarithm#v-inverse'
      - 'notebook: 08-se3-logarithm#log-exp'
      - 'page: se3-logarithm#check-se3-log'
  - label: eq-v-inverse-series
    checks: ['notebook: 08-se3-logarithm#v-inverse-series', 'page: se3-logarithm#check-se3-log']
  - label: eq-se3-log-pi
    checks: ['notebook: 08-se3-logarithm#angle-pi', 'page: se3-logarithm#check-se3-log-pi']

se2.md:
  - label: eq-se2-hat
    checks: ['notebook: 10-se2#se2-exp', 'page: se2#check-se2-pitfalls']
  - label: eq-se2-exp
    checks: ['notebook: 10-se2#se2-exp']
  - label: eq-se2-log
    checks: ['notebook: 10-se2#se2-log', 'notebook: 10-se2#se2-angle']
  - label: eq-se2-robot
    checks: ['page: se2#check-se2-robot']

calculus.md:
  - label: eq-plus-minus
    checks: ['notebook: 11-se3-calculus#left-right', 'page: calculus#check-conventions']
  - label: eq-right-left
    checks: ['notebook: 11-se3-calculus#left-right']
  - label: eq-convention-conversion
    checks: ['notebook: 11-se3-calculus#left-right', 'page: calculus#check-conventions']
  - label: eq-se3-jacobian-definition
    checks: ['notebook: 11-se3-calculus#q-numeric']
  - label: eq-se3-jacobians
    checks:
      - 'notebook: 11-se3-calculus#jacobian-blocks'
      - 'notebook: 11-se3-calculus#q-numeric'
      - 'notebook: 11-se3-calculus#jr-jl-inverse'
  - label: eq-q-closed
    checks: ['notebook: 11-se3-calculus#q-series', 'notebook: 11-se3-calculus#q-numeric']
  - label: eq-q-coefficients
    checks: ['notebook: 11-se3-calculus#q-series', 'notebook: 11-se3-calculus#q-numeric']
  - label: eq-se3-jacobian-proof
    checks: ['notebook: 11-se3-calculus#jacobian-blocks']
  - label: eq-q-series
    checks: ['notebook: 11-se3-calculus#q-series', 'notebook: 11-se3-calculus#q-numeric']
  - label: eq-se3-jacobian-inverses
    checks: ['notebook: 11-se3-calculus#jr-jl-inverse']
  - label: eq-adjoint-properties
    checks: ['notebook: 11-se3-calculus#adjoint-product', 'notebook: 11-se3-calculus#left-right']
  - label: eq-wrench
    checks: ['notebook: 11-se3-calculus#wrench']
  - label: eq-covariance-propagation
    checks: ['notebook: 11-se3-calculus#covariance', 'page: calculus#check-banana']
  - label: eq-se3-geodesic
    checks: ['page: calculus#check-interpolation']
  - label: eq-bch
    checks: ['page: calculus#check-interpolation']
