"""Service settings, read once from the environment (``GRADER_*``)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from grader.engine import intake


def _int(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


def _floats(name: str, default: str) -> tuple[float, ...]:
    return tuple(float(x) for x in (os.environ.get(name) or default).split(",") if x.strip()) or (60.0,)


@dataclass(frozen=True)
class Settings:
    data_dir: Path = field(default_factory=lambda: Path(os.environ.get("GRADER_DATA_DIR") or "submissions"))
    assets: str | None = field(default_factory=lambda: os.environ.get("GRADER_ASSETS") or None)
    workers: int = field(default_factory=lambda: _int("GRADER_WORKERS", 0))
    timeout_s: float = field(default_factory=lambda: float(os.environ.get("GRADER_TIMEOUT", 10.0)))
    max_bytes: int = field(default_factory=lambda: _int("GRADER_MAX_BYTES", intake.DEFAULT_MAX_BYTES))
    rate_limit: int = field(default_factory=lambda: _int("GRADER_RATE_LIMIT", 30))  # per student, assignment, hour
    # per student across all assignments, hour (0: no such cap): 8 assignments x 30 would be 240
    rate_limit_total: int = field(default_factory=lambda: _int("GRADER_RATE_LIMIT_TOTAL", 60))
    rate_window_s: float = 3600.0
    session_days: float = field(default_factory=lambda: float(os.environ.get("GRADER_SESSION_DAYS", 30)))  # page log-in
    wait_s: float = field(default_factory=lambda: float(os.environ.get("GRADER_WAIT", 30.0)))  # ?wait=true bound
    default_assignment: str = field(default_factory=lambda: os.environ.get("GRADER_DEFAULT_ASSIGNMENT", "ggsample09"))
    broker_url: str | None = field(default_factory=lambda: os.environ.get("GRADER_BROKER_URL") or None)  # Celery if set
    inflight: int = field(default_factory=lambda: _int("GRADER_INFLIGHT", 32))  # tasks kept in flight on Celery
    # readiness needs this much free space in data_dir (and a write there to succeed)
    min_free_mb: int = field(default_factory=lambda: _int("GRADER_MIN_FREE_MB", 64))
    # seconds between tries to store a result the disk refused; the last one repeats while it lasts
    store_retry_s: tuple[float, ...] = field(default_factory=lambda: _floats("GRADER_STORE_RETRY", "1,5,30,60"))
    # a connection must send a whole request head within this many seconds (slow or stuck clients)
    header_timeout_s: float = field(default_factory=lambda: float(os.environ.get("GRADER_HEADER_TIMEOUT", 10.0)))
