"""Reference solutions of the exercises ``so3-exp-log`` and ``se3-exp-log``, and the calculus on
SE(3) (instructors only; see README.md)."""

from solutions import calculus, se2, se3, so3
from solutions.calculus import *  # noqa: F403 (the public names are calculus.__all__)
from solutions.se2 import *  # noqa: F403 (the public names are se2.__all__)
from solutions.se3 import *  # noqa: F403 (the public names are se3.__all__)
from solutions.so3 import *  # noqa: F403 (the public names are so3.__all__)

__all__ = so3.__all__ + se3.__all__ + se2.__all__ + calculus.__all__
