"""The engine's three settings, read from the environment each time one is asked for.

The engine is a library that runs without the service (``grader.grade``, the lab tools, spawned
workers, an installed wheel), so it cannot take them from :class:`grader.settings.Settings`,
which imports the engine. They are read at call time, not at import, because each process must
see the value its environment has now (tests point ``GRADER_ASSIGNMENTS`` at a folder for one
pool, and a spawned worker inherits its parent's environment). The README's settings table marks
them *engine*.
"""

from __future__ import annotations

import os
from pathlib import Path

ASSIGNMENTS_VAR = "GRADER_ASSIGNMENTS"
CACHE_VAR = "GRADER_CACHE"
ASSETS_VAR = "GRADER_ASSETS"


def assignment_folders() -> list[Path]:
    """``GRADER_ASSIGNMENTS``: folders (``os.pathsep``-separated) searched for assignments before
    the installed ones; empty entries are skipped."""
    return [Path(p) for p in os.environ.get(ASSIGNMENTS_VAR, "").split(os.pathsep) if p]


def cache_dir() -> Path:
    """``GRADER_CACHE``: where prepared reference renders are kept (default ``~/.cache/glsl-grader``)."""
    return Path(os.environ.get(CACHE_VAR) or Path.home() / ".cache" / "glsl-grader")


def assets_folder() -> str | None:
    """``GRADER_ASSETS``: the course's texture folder for a caller that passes none; None (also for
    an empty value): the built-in textures."""
    return os.environ.get(ASSETS_VAR) or None
