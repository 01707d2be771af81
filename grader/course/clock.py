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
from zoneinfo import ZoneInfo

from grader.db import Clock, SystemClock  # the store's clock is the course's "now"
from grader.i18n import N_, Text

__all__ = ["Clock", "FileClock", "FixedClock", "SystemClock", "TimeRefused", "as_utc", "clock_for", "from_epoch",
           "kept", "local_time", "parse_time", "show"]

DEFAULT_ZONE = "Asia/Tokyo"  # the course is taught in Japan

# The times the course keeps: each is shown in every zone (an offset of up to a day either way
# stays inside datetime's years 1 to 9999) and stored as UNIX seconds.
EARLIEST = datetime(1970, 1, 2, tzinfo=UTC)
LATEST = datetime(9998, 12, 31, tzinfo=UTC)
RANGE = "1970-01-02 .. 9998-12-31 UTC"


class TimeRefused(ValueError):
    """A time the course does not take, with the sentence (:class:`Text`) saying why."""

    def __init__(self, text: Text):
        super().__init__(text.render())
        self.text = text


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
    as it says, without one in the course's ``zone``. Raises :class:`TimeRefused` (a ValueError)
    for a text that is not a time, a time outside :data:`RANGE`, a local time the clock change
    skips, and a local time it makes ambiguous (then an offset says which)."""
    try:
        at = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise TimeRefused(Text(N_("not an ISO time: %(text)s (e.g. 2027-01-15T23:59 or 2027-01-15T23:59+09:00)"),
                               {"text": repr(text)})) from None
    if at.tzinfo is None:
        at = local_time(at, zone, text)
    return kept(at, text)


def local_time(naive: datetime, zone: str, text: str = "") -> datetime:
    """``naive`` as a wall-clock time in ``zone``: refused when the zone's clocks skip it (a
    spring-forward gap) or show it twice (fall-back: without an offset it could be either)."""
    tz = ZoneInfo(zone)
    first, second = naive.replace(tzinfo=tz, fold=0), naive.replace(tzinfo=tz, fold=1)
    shown = text.strip() or naive.isoformat()
    try:
        if first.astimezone(UTC).astimezone(tz).replace(tzinfo=None) != naive:
            raise TimeRefused(Text(N_("%(text)s does not exist in %(zone)s: the clocks skip it"),
                                   {"text": shown, "zone": zone}))
        if first.utcoffset() != second.utcoffset():
            raise TimeRefused(Text(N_("%(text)s happens twice in %(zone)s (the clocks go back): add its offset, "
                                      "%(first)s or %(second)s"),
                                   {"text": shown, "zone": zone, "first": _offset(first), "second": _offset(second)}))
    except OverflowError:
        raise TimeRefused(_outside(shown)) from None
    return first


def _offset(at: datetime) -> str:
    return at.isoformat(timespec="minutes" if at.second == 0 else "seconds")


def _outside(text: str) -> Text:
    return Text(N_("%(text)s is outside the times the grader keeps (%(range)s)"), {"text": text, "range": RANGE})


def kept(at: datetime, text: str = "") -> datetime:
    """``at`` (aware) in UTC, if the course keeps it (:data:`RANGE`); else :class:`TimeRefused`."""
    try:
        utc = as_utc(at)
        if not EARLIEST <= utc <= LATEST:
            raise OverflowError
    except OverflowError:
        raise TimeRefused(_outside(text or at.isoformat())) from None
    return utc


def show(at: datetime | None, zone: str = DEFAULT_ZONE) -> str:
    """``at`` as a person reads it, in the course's zone and naming it: ``2027-01-15 23:59 JST``;
    empty for None. Never raises: a time outside what the zone can show (an old entry) is
    shown in UTC."""
    if at is None:
        return ""
    try:
        local = as_utc(at).astimezone(ZoneInfo(zone))
    except (OverflowError, ValueError):
        local = as_utc(at)
    return f"{local:%Y-%m-%d %H:%M} {local.tzname() or zone}"


def from_epoch(seconds: float) -> datetime:
    """A stored UNIX time as an aware UTC datetime (one outside what datetime holds, written by
    something else, is clamped to the nearest end of :data:`RANGE`: reading never raises)."""
    try:
        return datetime.fromtimestamp(seconds, UTC)
    except (OverflowError, OSError, ValueError):
        return LATEST if seconds > 0 else EARLIEST
