"""The times in Moodle's grading worksheet, read back into instants.

The worksheet's "Last modified (submission)" column (``lastmodifiedsubmission``) is filled by
``assign_grading_table::col_timesubmitted`` (moodle/moodle mod/assign/gradingtable.php): ``'-'``
when the participant has no submission (none, or one still in the "new" state), otherwise
``userdate($submission->timemodified)`` with no format, which means the language's
``strftimedaydatetime`` (calendar/type/gregorian/classes/structure.php,
``timestamp_to_date_string``; lib/moodlelib.php ``userdate`` before the calendar types). The
string names no zone: Moodle renders it in the *downloading user's* time zone
(``core_date::get_user_timezone``, lib/classes/date.php: the user's zone, ``$CFG->forcetimezone``
or the server's), so the caller has to say which zone that was.

The formats, from the language packs' ``langconfig.php``:

* ``en`` (moodle/moodle lang/en/langconfig.php, the same since Moodle 1.x as ``en_utf8``):
  ``'%A, %d %B %Y, %I:%M %p'`` -> ``Friday, 5 April 2024, 9:05 AM``. The locale is ``en_AU.UTF-8``,
  whose ``%p`` is ``AM``/``PM`` in glibc (PHP's strftime, up to Moodle 4.2). Since 4.3,
  ``core_date::strftime`` renders through IntlDateFormatter; it is a port of the bohwaz/alphp
  strftime, whose ``%p`` is PHP's ``date('A')``, ``AM``/``PM`` (the stored lib/classes/date.php
  predates it, so that detail comes from the port, not from Moodle's copy). lib/moodlelib.php
  ``date_format_string`` can put the langconfig ``amcaps``/``pmcaps`` strings in instead, and
  glibc's en_GB writes ``am``/``pm``. lib/tests/moodlelib_test.php ``test_userdate`` compares
  without case because "on different systems case of AM PM changes", so the marker is read in
  either case.
  (The ``%l:%M %p`` and ``%k:%M`` English strings found in search results are Mahara's
  langconfig, not Moodle's.)
* ``en_us`` (moodle/moodle lang/en_us/langconfig.php): ``'%A, %B %d, %Y, %I:%M %p'`` ->
  ``Friday, April 5, 2024, 9:05 AM`` (``strftimedatetime`` ``'%B %d %Y, %I:%M %p'`` has no comma).
* ``ja`` (AMOS pack, lang/ja/langconfig.php for MOODLE_22_STABLE and MOODLE_33_STABLE, as kept in
  moodlehq/totara and motorpilotltd/moodle): ``'%Y年 %m月 %d日(%A) %H:%M'`` ->
  ``2024年 04月 5日(金曜日) 09:05``: the month keeps its zero, the day loses it, 24-hour time, and
  no ``%p`` at all (so 午前/午後 never appear; glibc's ja_JP ``%p`` would write them, but no ja
  string uses it). ``strftimerecentfull`` has the short weekday, ``(金)``.

The "fixes" userdate applies (both code paths above): unless ``$CFG->nofixday``, ``%d`` loses
its leading zero (before 4.3 by rendering ``DD`` and putting ``ltrim(date(' d'))`` with ``' 0'``
removed in its place; since 4.3 by ``%e`` in placeholders with the padding space dropped); unless
``$CFG->nofixhour``, ``%I`` likewise (``date(' h')``, then ``%l``). A site with either setting
writes ``05``/``09``, as did Moodle 2.0-2.2 before the hour fix (its moodlelib_test.php expects
``Friday, 1 July 2011, 07:00 AM``), so both are read. Moodle 1.x's day fix left a space before two-digit days
(``str_replace(' 0', '', ' 15')``), and ``%k``/``%l`` pad with a space, so runs of white space
are read as one. The English names are Moodle's own (``%A``/``%B`` of en_AU in glibc or ICU),
never the process's locale; the abbreviated forms of other en strings (``Fri``, ``Apr``, ICU's
``Sept``) and a string without the weekday (``strftimedatetime``) are read too, since their
month is a name and cannot be misread. Numeric dates (``strftimedatetimeshort``,
``05/04/24, 09:05``) are refused: their day and month order is the language's, not the text's.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime
from zoneinfo import ZoneInfo

from grader.course.clock import DEFAULT_ZONE
from grader.errors import GraderError

NO_SUBMISSION = {"", "-"}  # col_timesubmitted's '-'; an empty cell (a worksheet edited by hand)

_EN_MONTHS = ["january", "february", "march", "april", "may", "june", "july", "august", "september",
              "october", "november", "december"]
_EN_WEEKDAYS = ["monday", "tuesday", "wednesday", "thursday", "friday", "saturday", "sunday"]  # date.weekday()
_JA_WEEKDAYS = ["月", "火", "水", "木", "金", "土", "日"]  # 月曜日 .. 日曜日, the short form without 曜日
_MONTH = {name: i for i, full in enumerate(_EN_MONTHS, 1) for name in (full, full[:3])} | {"june": 6, "july": 7, "sept": 9}
_WEEKDAY = {name: i for i, full in enumerate(_EN_WEEKDAYS) for name in (full, full[:3])}

_TIME = r"(?P<hour>\d{1,2}):(?P<minute>\d{2})(?:\s*(?P<ampm>[ap]m))?"
_WD_EN = r"(?:(?P<weekday>[a-z]+),\s*)?"
_EN_DAY_FIRST = re.compile(_WD_EN + r"(?P<day>\d{1,2})\s+(?P<month>[a-z]+)\s+(?P<year>\d{4}),\s*" + _TIME)
_EN_MONTH_FIRST = re.compile(_WD_EN + r"(?P<month>[a-z]+)\s+(?P<day>\d{1,2}),?\s+(?P<year>\d{4}),\s*" + _TIME)
_JA = re.compile(r"(?P<year>\d{4})年\s*(?P<month>\d{1,2})月\s*(?P<day>\d{1,2})日\s*"
                 r"(?:\((?P<weekday>[月火水木金土日])(?:曜日)?\)\s*)?(?P<hour>\d{1,2}):(?P<minute>\d{2})")


class MoodleTimeError(GraderError, ValueError):
    """A worksheet time this reader cannot take as one of Moodle's: the message names the text."""


def parse_moodle_time(text: str, zone: str = DEFAULT_ZONE) -> datetime | None:
    """The instant a worksheet time stands for, aware and in UTC; None for "no submission".

    ``zone`` is the time zone Moodle rendered the text in: the downloading user's (their
    profile's, else the site's forced or default zone), normally the course's; the default is
    the course's, Asia/Tokyo. Moodle shows minutes only, so the result is the start of that
    minute (the stored time lies in the 60 seconds after it). A wall time that a daylight-saving
    change makes happen twice is taken as the earlier of the two instants (the one that favours
    the student against a deadline); one that the change skips cannot come from Moodle in that
    zone and is refused, as are an impossible date ("31 February", a 13th month), a weekday that
    is not the date's, a 12-hour time without AM/PM range (``13:05 PM``) and anything not in the
    forms listed in the module's docstring. Raises :class:`MoodleTimeError`; an unknown ``zone``
    raises ``zoneinfo.ZoneInfoNotFoundError``.
    """
    tz = ZoneInfo(zone)
    cleaned = " ".join(text.split())  # any Unicode white space (NBSP, U+202F) and its runs
    if cleaned in NO_SUBMISSION:
        return None
    local = _read_wall_time(cleaned, text)
    return _to_utc(local, tz, text, zone)


def _read_wall_time(cleaned: str, text: str) -> datetime:
    """The naive wall time the text writes, checked field by field."""
    lowered = cleaned.lower()
    match = _JA.fullmatch(cleaned) or _EN_DAY_FIRST.fullmatch(lowered) or _EN_MONTH_FIRST.fullmatch(lowered)
    if match is None:
        raise MoodleTimeError(f"not a time Moodle writes in the worksheet: {text!r} "
                              "(e.g. 'Friday, 5 April 2024, 9:05 AM' or '2024年 04月 5日(金曜日) 09:05')")
    fields = match.groupdict()
    month_text = fields["month"]
    month = int(month_text) if month_text.isdigit() else _MONTH.get(month_text)
    if month is None:
        raise MoodleTimeError(f"no such month {month_text!r} in {text!r}")
    hour = _hour(int(fields["hour"]), fields.get("ampm"), text)
    try:
        local = datetime(int(fields["year"]), month, int(fields["day"]), hour, int(fields["minute"]))
    except ValueError as e:
        raise MoodleTimeError(f"no such date or time: {text!r} ({e})") from None
    weekday = fields.get("weekday")
    if weekday is not None:
        named = _JA_WEEKDAYS.index(weekday) if weekday in _JA_WEEKDAYS else _WEEKDAY.get(weekday)
        if named is None:
            raise MoodleTimeError(f"no such weekday {weekday!r} in {text!r}")
        if named != local.weekday():
            raise MoodleTimeError(f"the weekday does not match the date in {text!r} "
                                  f"({local:%Y-%m-%d} is a {_EN_WEEKDAYS[local.weekday()].title()})")
    return local


def _hour(hour: int, ampm: str | None, text: str) -> int:
    """The 24-hour hour: ``%I``/``%l`` with ``%p`` is 1-12 (12 AM is midnight), ``%H``/``%k`` 0-23."""
    if ampm is None:
        if hour > 23:
            raise MoodleTimeError(f"no such hour {hour} in {text!r}")
        return hour
    if not 1 <= hour <= 12:
        raise MoodleTimeError(f"no such hour {hour} {ampm.upper()} in {text!r} (a 12-hour clock runs 1-12)")
    return hour % 12 + (12 if ampm == "pm" else 0)


def _to_utc(local: datetime, tz: ZoneInfo, text: str, zone: str) -> datetime:
    """The UTC instant of a wall time in ``tz``: the earlier one when the wall time happens twice,
    an error when it never happens (a daylight-saving gap)."""
    candidates = []
    for fold in (0, 1):
        instant = local.replace(tzinfo=tz, fold=fold).astimezone(UTC)
        if instant.astimezone(tz).replace(tzinfo=None) == local:
            candidates.append(instant)
    if not candidates:
        raise MoodleTimeError(f"{text!r} never happened in {zone} (a daylight-saving change skips it): "
                              "is the zone the one Moodle showed the worksheet in?")
    return min(candidates)

