"""Autograder for GLSL shader homework (ggsample09 and friends)."""

from .engine import grade, grade_many
from .result import Result, Status

__version__ = "0.1.0"
__all__ = ["grade", "grade_many", "Result", "Status", "__version__"]
