"""The one base of the grader's own errors.

Every error the grader raises on purpose derives from :class:`GraderError`, so that a front end
can tell "the grader refused this, with a reason for a person" from a bug. A leaf: it imports
nothing of ``grader``, so every room may use it.
"""

from __future__ import annotations


class GraderError(Exception):
    """An error the grader raises on purpose, with a message meant for a person."""
