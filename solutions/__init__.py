"""Reference solutions of the exercises ``so3-exp-log`` and ``se3-exp-log`` (instructors only;
see README.md)."""

from solutions import se2, se3, so3
from solutions.se2 import *  # noqa: F403 (the public names are se2.__all__)
from solutions.se3 import *  # noqa: F403 (the public names are se3.__all__)
from solutions.so3 import *  # noqa: F403 (the public names are so3.__all__)

__all__ = so3.__all__ + se3.__all__ + se2.__all__
