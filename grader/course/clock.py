"""Time as a dependency: one injectable clock, UTC inside, the course's zone for people.

Every "now" of the course rules (is the assignment open, how late is this upload) comes from a
:class:`Clock`, so that a test walks a term by setting the clock instead of sleeping toward a
deadline: :class:`FixedClock` in process, :class:`FileClock` for a real server in another
process (the file holds one ISO time; ``GRADER_CLOCK_FILE``, a test setting, never a
production one).
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Protocol
from zoneinfo import ZoneInfo

DEFAULT_ZONE = "Asia/Tokyo"  # the course is taught in Japan


class Clock(Protocol):
    def now(self) -> datetime:
        """The current time, aware, in UTC."""
        ...


class SystemClock:
    def now(self) -> datetime:
        return datetime.now(UTC)


class FixedClock:
    """A clock that says what it was set to (tests in process)."""

    def __init__(self, at: datetime):
        self.at = as_utc(at)

    def now(self) -> datetime:
        return self.at

    def set(self, at: datetime) -> None:
        self.at = as_utc(at)


class FileClock:
    """The time written in ``path`` (an ISO time with its offset), read at every call; the
    system's time while the file is missing or empty. For tests of a real server."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def now(self) -> datetime:
        try:
            text = self.path.read_text().strip()
        except OSError:
            text = ""
        return as_utc(datetime.fromisoformat(text)) if text else datetime.now(UTC)


def clock_for(clock_file: str | Path | None) -> Clock:
    """The clock a process uses: the file's when a test names one, else the system's."""
    return FileClock(clock_file) if clock_file else SystemClock()


def as_utc(at: datetime) -> datetime:
    """``at`` in UTC; a naive time is taken as UTC (the store's own)."""
    return at.replace(tzinfo=UTC) if at.tzinfo is None else at.astimezone(UTC)


def parse_time(text: str, zone: str = DEFAULT_ZONE) -> datetime:
    """An ISO time as a person types it, in UTC: with an offset (``2027-01-15T23:59+09:00``, ``Z``)
    as it says, without one in the course's ``zone``. Raises ValueError with the text."""
    try:
        at = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"not an ISO time: {text!r} (e.g. 2027-01-15T23:59 or 2027-01-15T23:59+09:00)") from None
    if at.tzinfo is None:
        at = at.replace(tzinfo=ZoneInfo(zone))
    return at.astimezone(UTC)


def show(at: datetime | None, zone: str = DEFAULT_ZONE) -> str:
    """``at`` as a person reads it, in the course's zone and naming it:
    ``2027-01-15 23:59 JST``; empty for None."""
    if at is None:
        return ""
    local = as_utc(at).astimezone(ZoneInfo(zone))
    return f"{local:%Y-%m-%d %H:%M} {local.tzname() or zone}"


def from_epoch(seconds: float) -> datetime:
    """A stored UNIX time as an aware UTC datetime."""
    return datetime.fromtimestamp(seconds, UTC)
