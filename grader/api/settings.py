"""Service settings, read once from the environment (``GRADER_*``)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from .. import intake


def _int(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


@dataclass(frozen=True)
class Settings:
    data_dir: Path = field(default_factory=lambda: Path(os.environ.get("GRADER_DATA_DIR") or "submissions"))
    assets: str | None = field(default_factory=lambda: os.environ.get("GRADER_ASSETS") or None)
    workers: int = field(default_factory=lambda: _int("GRADER_WORKERS", 0))
    timeout_s: float = field(default_factory=lambda: float(os.environ.get("GRADER_TIMEOUT", 10.0)))
    max_bytes: int = field(default_factory=lambda: _int("GRADER_MAX_BYTES", intake.DEFAULT_MAX_BYTES))
    rate_limit: int = field(default_factory=lambda: _int("GRADER_RATE_LIMIT", 30))  # per student, assignment, hour
    rate_window_s: float = 3600.0
    wait_s: float = field(default_factory=lambda: float(os.environ.get("GRADER_WAIT", 30.0)))  # ?wait=true bound
    default_assignment: str = field(default_factory=lambda: os.environ.get("GRADER_DEFAULT_ASSIGNMENT", "ggsample09"))
    broker_url: str | None = field(default_factory=lambda: os.environ.get("GRADER_BROKER_URL") or None)  # Celery if set
    inflight: int = field(default_factory=lambda: _int("GRADER_INFLIGHT", 32))  # tasks kept in flight on Celery
