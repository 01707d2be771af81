"""The worksheet's "Last modified (submission)" times read back (grader/instructor/lms/moodletime.py).

The strings are made by a small re-creation of Moodle's ``userdate`` (below), not by the parser:
the language's ``strftimedaydatetime`` (and the other en/ja strings a worksheet could carry) put
through strftime in the language's locale, with the day and hour "fixes" of each generation of
Moodle, ``$CFG->nofixday``/``nofixhour`` on and off. Every string is parsed back and must give
the instant it was made from, to the minute. Then strings copied from Moodle's own tests
(lib/tests/moodlelib_test.php ``test_userdate`` and ``test_dst_changes``), and refusals.
"""

from __future__ import annotations

import locale
import re
from datetime import UTC, datetime, timedelta
from zoneinfo import ZoneInfo

import pytest

from grader.instructor.lms.moodletime import MoodleTimeError, parse_moodle_time

# --- a re-creation of Moodle's userdate, as its sources write it ------------------------------------

# The language strings (strftimedaydatetime is what col_timesubmitted's userdate() uses).
FORMATS = {
    "en": "%A, %d %B %Y, %I:%M %p",  # moodle/moodle lang/en/langconfig.php strftimedaydatetime
    "en strftimedatetime": "%d %B %Y, %I:%M %p",  # lang/en/langconfig.php
    "en strftimerecentfull": "%a, %d %b %Y, %I:%M %p",  # lang/en/langconfig.php
    "en 24h": "%A, %d %B %Y, %H:%M",  # the format of moodlelib_test.php test_dst_changes
    "en_us": "%A, %B %d, %Y, %I:%M %p",  # lang/en_us/langconfig.php strftimedaydatetime
    "en_us strftimedatetime": "%B %d %Y, %I:%M %p",  # lang/en_us/langconfig.php
    "ja": "%Y年 %m月 %d日(%A) %H:%M",  # AMOS ja langconfig.php (MOODLE_22/33_STABLE) strftimedaydatetime
    "ja strftimerecentfull": "%Y年 %m月 %d日(%a) %H:%M",  # the same file
}
# Names as the locale gives them (date.weekday() order): glibc en_AU.UTF-8 / ja_JP.UTF-8, which
# PHP's strftime used up to Moodle 4.2; ICU (core_date::strftime since 4.3) gives the same full
# names and, in en_AU, "June", "July" and "Sept" for %b.
EN_DAYS = ["Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday"]
EN_MONTHS = ["January", "February", "March", "April", "May", "June", "July", "August", "September", "October",
             "November", "December"]
ICU_EN_AU_MONTHS_SHORT = ["Jan", "Feb", "Mar", "Apr", "May", "June", "July", "Aug", "Sept", "Oct", "Nov", "Dec"]
JA_DAYS = ["月曜日", "火曜日", "水曜日", "木曜日", "金曜日", "土曜日", "日曜日"]


def strftime(fmt: str, t: datetime, lang: str, generation: str, meridiem: tuple[str, str]) -> str:
    """PHP's strftime of ``t`` (a wall time) in the language's locale: glibc's conversions, or
    core_date::strftime's (4.3+: %e/%l/%k space-padded with sprintf('% 2u'), %p from date('A'))."""
    ja = lang.startswith("ja")
    short_months = ICU_EN_AU_MONTHS_SHORT if generation == "4.3" else [m[:3] for m in EN_MONTHS]
    values = {
        "A": (JA_DAYS if ja else EN_DAYS)[t.weekday()],
        "a": JA_DAYS[t.weekday()][0] if ja else EN_DAYS[t.weekday()][:3],
        "B": EN_MONTHS[t.month - 1], "b": short_months[t.month - 1],
        "d": f"{t.day:02d}", "e": f"{t.day:2d}", "m": f"{t.month:02d}", "Y": f"{t.year}",
        "H": f"{t.hour:02d}", "k": f"{t.hour:2d}", "I": f"{(t.hour - 1) % 12 + 1:02d}", "l": f"{(t.hour - 1) % 12 + 1:2d}",
        "M": f"{t.minute:02d}",
        "p": ("AM", "PM")[t.hour >= 12] if generation == "4.3" else meridiem[t.hour >= 12],
    }
    return re.sub(r"%([A-Za-z])", lambda m: values[m.group(1)], fmt)


def userdate(at: datetime, fmt: str, zone: str, *, lang: str = "en", generation: str = "2.x",
             nofixday: bool = False, nofixhour: bool = False, meridiem: tuple[str, str] = ("AM", "PM")) -> str:
    """userdate($at, $fmt) for a user in ``zone``, as each generation of Moodle wrote it:

    * ``1.x`` (lib/moodlelib.php, Moodle 1.x): ``%d`` -> ``DD``, rendered, then ``DD`` replaced by
      ``str_replace(' 0', '', strftime(' %d'))`` (no ltrim: a two-digit day keeps a space); no hour fix.
    * ``2.x`` (lib/moodlelib.php 2.x, calendar/type/gregorian/classes/structure.php up to 4.2):
      ``%d`` -> ``DD`` and ``%I`` -> ``HH``, then ``ltrim(str_replace([' 0', ' '], '', date(' d')))``
      and the same with ``date(' h')``.
    * ``4.3`` (structure.php since 4.3): ``%d`` -> ``DDHH%eHHDD``, ``%I`` -> ``DDHH%lHHDD``, then
      ``preg_replace('/DDHH ?(\\d{1,2})HHDD/', '$1')``.
    """
    t = at.astimezone(ZoneInfo(zone))
    fixday, fixhour = not nofixday, not nofixhour and generation != "1.x"
    if generation == "4.3":
        fmt = fmt.replace("%d", "DDHH%eHHDD") if fixday else fmt
        fmt = fmt.replace("%I", "DDHH%lHHDD") if fixhour else fmt
        return re.sub(r"DDHH ?(\d{1,2})HHDD", r"\1", strftime(fmt, t, lang, generation, meridiem))
    fixday, fixhour = fixday and "%d" in fmt, fixhour and "%I" in fmt
    fmt = fmt.replace("%d", "DD") if fixday else fmt
    out = strftime(fmt.replace("%I", "HH") if fixhour else fmt, t, lang, generation, meridiem)
    if fixday:
        day = f" {t.day:02d}".replace(" 0", "") if generation == "1.x" else f" {t.day:02d}".replace(" 0", "").replace(" ", "")
        out = out.replace("DD", day)
    if fixhour:
        out = out.replace("HH", f" {(t.hour - 1) % 12 + 1:02d}".replace(" 0", "").replace(" ", ""))
    return out


VARIANTS = [dict(generation=g, nofixday=nd, nofixhour=nh) for g in ("1.x", "2.x", "4.3")
            for nd in (False, True) for nh in (False, True) if not (g == "1.x" and nh)]


def expected(at: datetime, zone: str) -> datetime:
    """What a reader can know from a string without an offset: ``at`` to the minute, and for a wall
    time a daylight-saving change shows twice, the earlier instant (the documented choice)."""
    at = at.replace(second=0, microsecond=0)
    local = at.astimezone(ZoneInfo(zone))
    return at - (local.replace(fold=0).utcoffset() - local.utcoffset()) if local.fold else at


def test_the_re_creation_writes_what_moodle_s_tests_expect():
    """The helper against lib/tests/moodlelib_test.php (before it is trusted for the sweep)."""
    friday = datetime.fromtimestamp(1309514400, UTC)
    assert userdate(friday, FORMATS["en"], "America/Moncton") == "Friday, 1 July 2011, 7:00 AM"
    assert userdate(friday, FORMATS["en"], "UTC") == "Friday, 1 July 2011, 10:00 AM"
    assert userdate(friday, FORMATS["en"], "America/Moncton", generation="4.3") == "Friday, 1 July 2011, 7:00 AM"
    # Moodle 2.0-2.2 had no hour fix: the old test expects the zero
    assert userdate(friday, FORMATS["en"], "America/Moncton", nofixhour=True) == "Friday, 1 July 2011, 07:00 AM"
    prague = datetime.fromisoformat("1989-03-26T02:01:00+01:00")
    assert userdate(prague, FORMATS["en 24h"], "Europe/Prague") == "Sunday, 26 March 1989, 03:01"
    tokyo = datetime(2024, 4, 5, 0, 5, tzinfo=UTC)
    assert userdate(tokyo, FORMATS["ja"], "Asia/Tokyo", lang="ja") == "2024年 04月 5日(金曜日) 09:05"
    assert userdate(tokyo, FORMATS["ja"], "Asia/Tokyo", lang="ja", nofixday=True) == "2024年 04月 05日(金曜日) 09:05"
    late = datetime(2024, 4, 15, 12, 5, tzinfo=UTC)
    assert userdate(late, FORMATS["en"], "UTC", generation="1.x") == "Monday,  15 April 2024, 12:05 PM"


def _sweep() -> list[datetime]:
    """Every hour of the clock, every day of a month (single digits included), odd minutes."""
    start = datetime(2024, 1, 1, 0, 0, tzinfo=ZoneInfo("Asia/Tokyo")).astimezone(UTC)
    return [start + timedelta(minutes=61 * i + (i % 7)) for i in range(24 * 32)]


EDGES = [datetime(2024, 3, 4, h, m, tzinfo=ZoneInfo("Asia/Tokyo")).astimezone(UTC)
         for h, m in [(0, 0), (0, 1), (0, 59), (1, 0), (9, 5), (11, 59), (12, 0), (12, 1), (12, 59), (13, 0), (23, 59)]]
EDGES += [datetime(2023, 12, 31, 23, 59, tzinfo=ZoneInfo("Asia/Tokyo")).astimezone(UTC),
          datetime(2024, 2, 29, 12, 0, tzinfo=ZoneInfo("Asia/Tokyo")).astimezone(UTC)]


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_every_form_reads_back_in_tokyo(name):
    zone = "Asia/Tokyo"
    for variant in VARIANTS:
        for at in _sweep() + EDGES:
            text = userdate(at, FORMATS[name], zone, lang=name.split()[0], **variant)
            assert parse_moodle_time(text, zone) == expected(at, zone), (text, variant)


@pytest.mark.parametrize("name", ["en", "en 24h", "en_us", "ja"])
def test_a_daylight_saving_zone_around_both_switches(name):
    """Europe/London, 2024: 01:00 UTC on 31 March skips 01:00-01:59; 01:00 UTC on 27 October
    shows 01:00-01:59 a second time, read as the first (expected() says so)."""
    zone = "Europe/London"
    switches = [datetime(2024, 3, 31, 1, 0, tzinfo=UTC), datetime(2024, 10, 27, 1, 0, tzinfo=UTC)]
    for switch in switches:
        for minutes in range(-150, 151, 1):
            at = switch + timedelta(minutes=minutes, seconds=37)  # seconds Moodle does not show
            for variant in VARIANTS:
                text = userdate(at, FORMATS[name], zone, lang=name.split()[0], **variant)
                assert parse_moodle_time(text, zone) == expected(at, zone), (text, variant)


def test_the_am_pm_marker_in_either_case():
    """glibc's en_GB and Moodle's langconfig 'am'/'pm' write lower case (moodlelib_test.php compares
    case-insensitively for that reason)."""
    zone = "Asia/Tokyo"
    for at in EDGES:
        text = userdate(at, FORMATS["en"], zone, meridiem=("am", "pm"))
        assert parse_moodle_time(text, zone) == expected(at, zone), text


# Copied from moodle/moodle lib/tests/moodlelib_test.php: (time, the zone Moodle used, its expected string).
# '0.0', '2' and '-2' are UTC offsets without DST; Etc/GMT-2 is UTC+2.
MOODLE_TEST_USERDATE = [
    (1309514400, "UTC", "Friday, 1 July 2011, 10:00 AM"),
    (1309514400, "America/Moncton", "Friday, 1 July 2011, 7:00 AM"),
    (1309514400, "America/Moncton", "Friday, 1 July 2011, 07:00 AM"),  # the Moodle 2.0-2.2 test, before %I was fixed
    (1293876000, "UTC", "Saturday, 1 January 2011, 10:00 AM"),
    (1293876000, "America/Moncton", "Saturday, 1 January 2011, 6:00 AM"),
    (1293876000, "Etc/GMT-2", "Saturday, 1 January 2011, 12:00 PM"),
    (1293876000, "Etc/GMT+2", "Saturday, 1 January 2011, 8:00 AM"),
    (1293876000, "Australia/Perth", "Saturday, 1 January 2011, 6:00 PM"),
]
# test_dst_changes: (the instant, zone, Moodle's string, what a reader gets: the earlier of a repeated time)
MOODLE_TEST_DST = [
    ("1989-03-26T01:59:00+01:00", "Europe/Prague", "Sunday, 26 March 1989, 01:59", None),
    ("1989-03-26T02:01:00+01:00", "Europe/Prague", "Sunday, 26 March 1989, 03:01", None),
    ("1989-09-24T01:59:00+01:00", "Europe/Prague", "Sunday, 24 September 1989, 02:59", None),
    ("1989-09-24T02:01:00+01:00", "Europe/Prague", "Sunday, 24 September 1989, 02:01", "1989-09-24T01:01:00+01:00"),
    ("2014-10-26T01:59:00+01:00", "Europe/Prague", "Sunday, 26 October 2014, 02:59", None),
    ("2014-10-26T02:01:00+01:00", "Europe/Prague", "Sunday, 26 October 2014, 02:01", "2014-10-26T01:01:00+01:00"),
    ("2015-04-05T03:01:00+13:00", "Pacific/Auckland", "Sunday, 5 April 2015, 02:01", "2015-04-05T02:01:00+13:00"),
    ("2015-09-27T02:01:00+12:00", "Pacific/Auckland", "Sunday, 27 September 2015, 03:01", None),
    ("2008-03-30T02:01:00+08:00", "Australia/Perth", "Sunday, 30 March 2008, 02:01", "2008-03-30T01:01:00+08:00"),
    ("2014-03-09T02:01:00-05:00", "America/New_York", "Sunday, 9 March 2014, 03:01", None),
    ("2014-11-02T01:59:00-04:00", "America/New_York", "Sunday, 2 November 2014, 01:59", None),
    ("2014-11-02T02:01:00-04:00", "America/New_York", "Sunday, 2 November 2014, 01:01", "2014-11-02T01:01:00-04:00"),
]


@pytest.mark.parametrize("stamp,zone,text", MOODLE_TEST_USERDATE)
def test_strings_from_moodle_s_own_tests(stamp, zone, text):
    assert parse_moodle_time(text, zone) == datetime.fromtimestamp(stamp, UTC)
    assert parse_moodle_time(text.lower(), zone) == datetime.fromtimestamp(stamp, UTC)


@pytest.mark.parametrize("instant,zone,text,earlier", MOODLE_TEST_DST)
def test_moodle_s_daylight_saving_strings(instant, zone, text, earlier):
    assert parse_moodle_time(text, zone) == datetime.fromisoformat(earlier or instant).astimezone(UTC)


def test_no_submission():
    """col_timesubmitted writes '-' without a submission; an emptied cell means the same."""
    for text in ["-", "", "  ", " - "]:
        assert parse_moodle_time(text, "Asia/Tokyo") is None


def test_the_default_zone_is_the_course_s():
    assert parse_moodle_time("2024年 04月 5日(金曜日) 09:05") == datetime(2024, 4, 5, 0, 5, tzinfo=UTC)
    assert parse_moodle_time("Friday, 5 April 2024, 9:05 AM") == datetime(2024, 4, 5, 0, 5, tzinfo=UTC)


def test_white_space_as_a_spreadsheet_may_leave_it():
    assert parse_moodle_time("Friday,\u00a05 April 2024,  9:05\u202fAM ", "UTC") == datetime(2024, 4, 5, 9, 5, tzinfo=UTC)


REFUSED = [
    "garbage", "Friday", "2024-04-05 09:05", "05/04/24, 09:05", "04/05/2024 9:05 AM", "24/04/05 09:05",
    "Saturday, 31 February 2024, 9:05 AM", "31 February 2024, 9:05 AM", "2024年 02月 31日(土曜日) 09:05",
    "2024年 13月 5日 09:05", "Friday, 5 Smarch 2024, 9:05 AM", "Friday, 5 13 2024, 9:05 AM",
    "Thursday, 5 April 2024, 9:05 AM", "2024年 04月 5日(木曜日) 09:05", "Friyay, 5 April 2024, 9:05 AM",
    "Friday, 5 April 2024, 13:05 PM", "Friday, 5 April 2024, 0:05 AM", "Friday, 5 April 2024, 24:00",
    "Friday, 5 April 2024, 9:60 AM", "Friday, 5 April 2024, 9:05 XM", "Friday, 5 April 2024 9:05 AM",
    "2024年 04月 5日(金曜日) 9:05 午前", "2024年 04月 5日(Fri) 09:05", "Friday, 5 April 24, 9:05 AM",
]


@pytest.mark.parametrize("text", REFUSED)
def test_refusals_name_the_text(text):
    with pytest.raises(MoodleTimeError) as caught:
        parse_moodle_time(text, "Asia/Tokyo")
    assert isinstance(caught.value, ValueError)
    assert repr(text) in str(caught.value)


def test_a_time_the_zone_never_showed_is_refused():
    """01:30 on 31 March 2024 does not exist in London: Moodle cannot have written it there."""
    with pytest.raises(MoodleTimeError, match="never happened in Europe/London"):
        parse_moodle_time("Sunday, 31 March 2024, 1:30 AM", "Europe/London")
    assert parse_moodle_time("Sunday, 31 March 2024, 1:30 AM", "Asia/Tokyo") == datetime(2024, 3, 30, 16, 30, tzinfo=UTC)


def test_english_names_do_not_depend_on_the_process_locale():
    """Whatever LC_TIME the process has (any of these that is installed), the names read the same."""
    before = locale.setlocale(locale.LC_TIME)
    try:
        for name in ["ja_JP.UTF-8", "de_DE.UTF-8", "fr_FR.UTF-8", "C.UTF-8", "C"]:
            try:
                locale.setlocale(locale.LC_TIME, name)
            except locale.Error:
                continue
            assert parse_moodle_time("Friday, 5 April 2024, 9:05 PM", "UTC") == datetime(2024, 4, 5, 21, 5, tzinfo=UTC)
    finally:
        locale.setlocale(locale.LC_TIME, before)
