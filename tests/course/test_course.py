"""The rules of a course term, with times from the test, never the machine's: late penalties
(Canvas's semantics), the floor, extensions, opening and closing, and which submission counts."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from grader.course import clock, rules

DUE = clock.parse_time("2027-01-15T23:59", "Asia/Tokyo")  # 14:59 UTC


def test_an_iso_time_without_an_offset_is_in_the_course_zone_and_shown_naming_it():
    assert DUE == datetime(2027, 1, 15, 14, 59, tzinfo=UTC)
    assert clock.parse_time("2027-01-15T14:59Z") == DUE == clock.parse_time("2027-01-15T23:59+09:00")
    assert clock.show(DUE) == "2027-01-15 23:59 JST"
    assert clock.show(DUE, "Europe/Berlin") == "2027-01-15 15:59 CET"
    with pytest.raises(ValueError, match="not an ISO time: 'tomorrow'"):
        clock.parse_time("tomorrow")


def test_the_penalty_counts_started_intervals_and_stops_at_the_floor():
    s = rules.Schedule(due=DUE, late_penalty=10, per="day", late_floor=50)
    assert rules.late_seconds(s, DUE) == 0  # exactly at due is on time
    assert rules.late_seconds(s, DUE + timedelta(seconds=1)) == 1
    assert rules.penalty_points(s, 90, 100, 1) == 10  # one second late is one interval
    assert rules.penalty_points(s, 90, 100, 86400) == 10
    assert rules.penalty_points(s, 90, 100, 86401) == 20
    assert rules.penalty_points(s, 90, 100, 30 * 86400) == 40  # never below the floor (50)
    assert rules.penalty_points(s, 40, 100, 30 * 86400) == 0  # nor does it raise a grade under it
    assert rules.penalty_points(rules.Schedule(due=DUE, late_penalty=5, per="hour"), 88, 20, 7201) == 3.0


def test_an_extension_moves_due_and_close():
    s = rules.Schedule(due=DUE, close=DUE + timedelta(days=3), late_penalty=10)
    later = s.extended(DUE + timedelta(days=5))
    assert (later.due, later.close) == (DUE + timedelta(days=5), DUE + timedelta(days=5))  # the later of the two
    own = s.extended(DUE + timedelta(days=1), DUE + timedelta(days=9))
    assert own.close == DUE + timedelta(days=9)
    assert rules.Schedule(due=DUE).extended(DUE + timedelta(days=1)).close is None  # never closes stays so


def test_open_and_closed():
    s = rules.Schedule(opens=DUE - timedelta(days=7), due=DUE, close=DUE + timedelta(days=2))
    assert rules.state(s, DUE - timedelta(days=8)) == "before"
    assert rules.state(s, DUE + timedelta(days=2)) == "open"  # close itself still takes an upload
    assert rules.state(s, DUE + timedelta(days=2, seconds=1)) == "closed"
    assert rules.state(rules.Schedule(), DUE) == "open"  # no schedule: always open
    # the rules never refuse an order (the one door, grader.course.changes, does): a combined
    # schedule read back is total, whatever the store holds
    odd = rules.Schedule(opens=DUE, due=DUE - timedelta(days=1), close=DUE - timedelta(days=2))
    assert rules.state(odd, DUE - timedelta(days=3)) == "before" and rules.late_seconds(odd, DUE) == 86400


def test_which_submission_counts():
    s = rules.Schedule(due=DUE, close=DUE + timedelta(days=3), late_penalty=25)
    subs = [rules.Graded("a", DUE - timedelta(hours=2), 70.0), rules.Graded("b", DUE + timedelta(hours=1), 90.0),
            rules.Graded("c", DUE + timedelta(days=4), 100.0)]  # after close: never counts
    latest = rules.counting(s, subs, 100)
    assert latest == rules.Final("b", 90.0, 3600, 25.0, 65.0)
    best = rules.counting(rules.Schedule(due=DUE, close=DUE + timedelta(days=3), late_penalty=25, counts="best"), subs, 100)
    assert best == rules.Final("a", 70.0, 0, 0.0, 70.0)  # 70 on time beats 90 - 25 late
    assert rules.standing(s, subs[1], 100, override=95.0).final_score == 95.0
    assert rules.counting(s, subs[2:], 100) is None


def test_a_file_clock_follows_its_file(tmp_path):
    path = tmp_path / "now"
    c = clock.clock_for(path)
    before = datetime.now(UTC)
    assert c.now() >= before  # no file: the system's time
    path.write_text("2027-01-16T00:00:01+09:00")
    assert c.now() == DUE + timedelta(seconds=61)
