"""Reference solutions of the exercise ``so3-exp-log`` (instructors only; see README.md)."""

from solutions import so3
from solutions.so3 import *  # noqa: F403 (the public names are so3.__all__)

__all__ = so3.__all__
