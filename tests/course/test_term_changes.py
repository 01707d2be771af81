"""The one door for every term change (grader/course/changes.py, issue 36): the CLI (a real
subprocess), the API and the instructor page's forms (the real app in process, TestClient) refuse
the same changes with the same sentence, nothing is stored or audited then, no combination of
schedule and extensions makes a page, an export or an upload answer 500, a partial change keeps
what it does not name, and the page's schedule form round-trips exactly."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from datetime import UTC, datetime, timedelta

import pytest

from grader.course import rules
from grader.course.clock import FixedClock, parse_time
from grader.service.dispatcher import GradingService
from grader.service.lti.tool import LtiTool
from grader.service.store import Store
from grader.settings import Settings
from tests.conftest import ROOT
from tests.course.test_term import _csv, _graded
from tests.service.test_api import Api

DUE = parse_time("2027-01-15T23:59")  # Asia/Tokyo
BASE = "/api/v1/assignments/ggsample09"
ORIGIN = {"Origin": "http://testserver"}


def _api(tmp_path, zone: str = "Asia/Tokyo") -> Api:
    api = Api(tmp_path)
    # nothing grades here: the page answers with the queued state at once instead of waiting GRADER_WAIT for a verdict
    api.settings = Settings(data_dir=tmp_path / "data", rate_limit=3, rate_limit_total=5, timezone=zone, wait_s=0.1)
    api.store.clock = FixedClock(DUE - timedelta(days=1))
    return api


def _call(api: Api, method: str, url: str, body: dict | None = None, raw: str | None = None):
    headers = {**api.as_("teacher"), **({"Content-Type": "application/json"} if raw else {})}
    return api.http.request(method, url, headers=headers, json=body, content=raw)


def _page(api: Api, path: str, form: dict):
    """A form of the instructor page, posted with the instructor's page session."""
    teacher = api.store.user("teacher")
    api.http.cookies.set("grader_session", api.store.create_session(teacher, 3600))
    try:
        return api.http.post(path, data=form, headers={**ORIGIN, "Accept-Language": "en"}, follow_redirects=False)
    finally:
        api.http.cookies.clear()


def _error(r) -> str:
    found = re.search(r'<p class="error" id="error" role="alert">(.*?)</p>', r.text, re.S)
    return found.group(1).replace("&#39;", "'").replace("&gt;", ">") if found else ""


def _grader(*args: str, data, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "grader.cli", *args, "--data", str(data)], cwd=ROOT, capture_output=True,
                          text=True, env={**os.environ, **(env or {})})


def _audit_count(store: Store) -> int:
    return len(store.audit())


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_time_outside_the_calendar_is_refused_at_every_door_and_old_entries_read(tmp_path):
    """Item 1: year 9999 with an offset, year 1: 422 / exit 2 / the form again, with the range;
    nothing stored or audited. An audit entry an older version wrote is read by every reader."""
    api = _api(tmp_path)
    try:
        r = _call(api, "PUT", f"{BASE}/schedule", {"due": "9999-12-31T23:59-05:00"})
        assert (r.status_code, r.json()["detail"]) == (422, "due: 9999-12-31T23:59-05:00 is outside the times the grader "
                                                            "keeps (1970-01-02 .. 9998-12-31 UTC)")
        r = _call(api, "PUT", f"{BASE}/extensions/s1", {"due": "0001-01-01T00:00"})
        assert (r.status_code, r.json()["detail"]) == (422, "due: 0001-01-01T00:00 is outside the times the grader keeps "
                                                            "(1970-01-02 .. 9998-12-31 UTC)")
        r = _page(api, "/instructor/schedule", {"assignment": "ggsample09", "close": "0001-01-01T00:00", "action": "set"})
        assert r.status_code == 422 and _error(r) == ("closes: 0001-01-01T00:00 is outside the times the grader keeps "
                                                      "(1970-01-02 .. 9998-12-31 UTC)")
        assert api.store.schedule("ggsample09") is None and api.store.extensions() == [] and _audit_count(api.store) == 0
        with api.store._transaction() as db:  # what an older version may have left in the log
            for old, new in (("{not json", "12 requeued"), ('{"due": 1e300}', '{"due": "soon", "close": null}')):
                db.execute("INSERT INTO course_audit (at, who, what, assignment, student_id, old, new, reason) "
                           "VALUES (0, 'old', 'extension', 'ggsample09', 's1', ?, ?, '')", (old, new))
        assert _call(api, "GET", "/api/v1/audit").status_code == 200
        assert api.get("/instructor?assignment=ggsample09", "teacher").status_code in (200, 303)
    finally:
        api.store.close()
    data = tmp_path / "data"
    r = _grader("schedule", "set", "ggsample09", "--due", "9999-12-31T23:59-05:00", data=data)
    assert (r.returncode, r.stderr) == (2, "error: due: 9999-12-31T23:59-05:00 is outside the times the grader keeps "
                                           "(1970-01-02 .. 9998-12-31 UTC)\n")
    r = _grader("audit", data=data)
    assert r.returncode == 0 and len(r.stdout.splitlines()) == 2  # the two old entries, read


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_no_order_of_changes_through_any_door_breaks_a_page(tmp_path):
    """Item 2: the three ways issue 36 found are refused at their door, with the sentence; and
    a bad combination already in the store (an older version's) answers no 500 anywhere."""
    api = _api(tmp_path)
    try:
        opens = DUE - timedelta(days=7)
        assert _call(api, "PUT", f"{BASE}/schedule", {"opens": "2027-01-08T23:59", "due": "2027-01-15T23:59"}).status_code == 200
        r = _call(api, "PUT", f"{BASE}/extensions/s1", {"due": "2027-01-01T00:00"})
        assert (r.status_code, r.json()["detail"]) == (422, "an extension's due (2027-01-01 00:00 JST) cannot be before "
                                                            "the assignment opens (2027-01-08 23:59 JST)")
        r = _page(api, "/instructor/extensions", {"assignment": "ggsample09", "student_id": "s1", "due": "2027-01-01T00:00"})
        assert r.status_code == 422 and _error(r).startswith("an extension's due (2027-01-01 00:00 JST)")
        assert _call(api, "PUT", f"{BASE}/extensions/s1", {"due": "2027-01-10T12:00"}).status_code == 200
        r = _call(api, "PATCH", f"{BASE}/schedule", {"opens": "2027-01-12T00:00"})  # past s1's extension
        assert (r.status_code, r.json()["detail"]) == (422, "s1's extension: an extension's due (2027-01-10 12:00 JST) "
                                                            "cannot be before the assignment opens (2027-01-12 00:00 JST); "
                                                            "change or revoke it first")
        assert api.store.schedule("ggsample09").opens == opens  # unchanged
        # what an older version could store: s2's extension due before the class opens, close before due
        api.store.grant_extension("s2", "ggsample09", opens - timedelta(days=3), opens - timedelta(days=5), "old")
        api.store.clock.set(DUE)
        sid = api.store.create_submission(api.store.user("s2"), "ggsample09", b"void main() {}").id  # made before
        _graded(api, sid, 90)
        for url in (f"{BASE}/standings", f"{BASE}/grades.csv", f"{BASE}/extensions", f"/api/v1/submissions/{sid}"):
            assert api.get(url, "teacher").status_code == 200, url
        assert api.submit("s2").status_code == 403  # closed for her (her close is past), not a 500
        for path in ("/instructor?assignment=ggsample09", "/instructor/students/s2?assignment=ggsample09", f"/s/{sid}"):
            api.http.cookies.set("grader_session", api.store.create_session(api.store.user("teacher"), 3600))
            assert api.http.get(path).status_code == 200, path
            api.http.cookies.clear()
    finally:
        api.store.close()
    r = _grader("extension", "grant", "--student", "s1", "--assignment", "ggsample09", "--due", "2027-01-20T00:00",
                "--close", "2027-01-19T00:00", data=tmp_path / "data")
    assert (r.returncode, r.stderr) == (2, "error: the assignment cannot close before it is due\n")


def _lti_link(api: Api, student_id: str):
    user = api.store.lti_upsert_user("https://lms.example", f"sub-{student_id}", hint=student_id, name=student_id,
                                     email="", role="student")
    return user, api.store.lti_upsert_link(user, "ggsample09", iss="https://lms.example", client_id="c", deployment_id="d",
                                           sub=f"sub-{student_id}", resource_link_id="rl", lineitem="https://lms.example/li")


def test_an_override_without_a_submission_is_the_grade_everywhere(tmp_path):
    """Item 3: an oral exam: standings, grades.csv, the class table and the LMS gradebook."""
    api = _api(tmp_path)
    api.app.state.lti = LtiTool(api.settings, api.store)  # the poster, not started: what it queues is read here
    try:
        _, link = _lti_link(api, "oral1")
        r = _call(api, "PUT", f"{BASE}/overrides/oral1", {"score": 64, "reason": "oral exam"})
        assert r.status_code == 200 and r.json()["final_score"] == 64.0
        st = _call(api, "GET", f"{BASE}/standings").json()
        assert [(s["student_id"], s["submissions"], s["final_score"], s["override"]) for s in st] == [("oral1", 0, 64.0, 64.0)]
        assert _csv(api)["oral1"] == ["oral1", "oral1", "ggsample09", "", "100", "", "", "", "64", "", "", "64", "0", ""]
        api.http.cookies.set("grader_session", api.store.create_session(api.store.user("teacher"), 3600))
        html = api.http.get("/instructor?assignment=ggsample09").text
        api.http.cookies.clear()
        row = re.search(r"<tr[^>]*data-student='?\"?oral1.*?</tr>", html, re.S).group(0)
        assert '<td class="num final">64</td>' in row, row
        (post,) = api.store.lti_open_scores("ggsample09")
        assert (post.link_id, post.score_given, post.score_maximum, post.comment) == (
            link.id, 64.0, 100.0, "set by your instructor: oral exam")
    finally:
        api.store.close()


class StepClock(FixedClock):
    """A clock that moves one second on at every reading: the time goes on while a request is read."""

    def now(self) -> datetime:
        at = self.at
        self.at = at + timedelta(seconds=1)
        return at


def test_the_time_that_decides_open_or_closed_is_one_time(tmp_path):
    """Item 4: an upload whose request begins before close and whose body is read after it is
    stored with the time that was checked, and counts as on time (the API and the page)."""
    api = _api(tmp_path)
    try:
        close = DUE + timedelta(days=3)
        api.store.set_schedule("ggsample09", rules.Schedule(due=DUE, close=close), "teacher")
        api.store.clock = StepClock(close)
        sid = api.submit("s1").json()["id"]
        assert api.store.get(sid).created_at == close.timestamp()  # the checked time, not a later reading
        _graded(api, sid, 90)
        assert _call(api, "GET", f"{BASE}/standings").json()[0]["counting_id"] == sid
        api.store.clock = StepClock(close)
        api.http.cookies.set("grader_session", api.store.create_session(api.store.user("s2"), 3600))
        r = api.http.post("/submit", headers=ORIGIN, data={"assignment": "ggsample09"},
                          files={"file": ("ggsample09.frag", b"void main() {}")}, follow_redirects=False)
        api.http.cookies.clear()
        assert r.status_code == 303, r.text
        (mine,) = [s for s in api.store.for_assignment("ggsample09") if s.student_id == "s2"]
        assert mine.created_at == close.timestamp()
    finally:
        api.store.close()


def test_a_moved_account_takes_its_extensions_and_overrides(tmp_path):
    """Item 5: a roster import moves an LMS-made account; its term goes with it."""
    api = _api(tmp_path)
    try:
        _lti_link(api, "s7")
        assert _call(api, "PUT", f"{BASE}/extensions/s7", {"due": "2027-01-20T23:59", "reason": "flu"}).status_code == 200
        assert _call(api, "PUT", f"{BASE}/overrides/s7", {"score": 80, "reason": "oral"}).status_code == 200
        _, moved = api.store.roster_user("s7", "Roster Seven")
        assert moved is not None and moved.student_id != "s7"
        assert [e.student_id for e in api.store.extensions("ggsample09")] == [moved.student_id]
        assert api.store.override(moved.student_id, "ggsample09").score == 80.0
        assert api.store.extension("s7", "ggsample09") is None and api.store.override("s7", "ggsample09") is None
    finally:
        api.store.close()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_an_override_is_a_finite_number_up_to_max_score(tmp_path):
    """Item 6: the CLI refuses -5, 1000, inf and nan (exit 2, nothing stored); the API NaN, ±Infinity."""
    api = _api(tmp_path)
    try:
        for raw in ('{"score": NaN, "reason": "x"}', '{"score": Infinity, "reason": "x"}', '{"score": -Infinity, "reason": "x"}'):
            r = _call(api, "PUT", f"{BASE}/overrides/s1", raw=raw)
            assert (r.status_code, r.json()["detail"]) == (422, "score must be a number from 0 to 100"), raw
    finally:
        api.store.close()
    data = tmp_path / "data"
    for score in ("-5", "1000", "inf", "nan"):
        r = _grader("override", "set", "--student", "s1", "--assignment", "ggsample09", "--score", score, "--reason", "x",
                    data=data)
        assert (r.returncode, r.stderr) == (2, "error: score must be a number from 0 to 100\n"), score
    store = Store(data)
    assert store.overrides("ggsample09") == {} and store.audit() == []
    store.close()


def test_the_hint_names_only_assignments_open_for_the_student(tmp_path):
    """Item 7: an assignment not open for the student is never graded for, named or suggested."""
    api = _api(tmp_path)
    try:
        service = GradingService(api.settings, api.store)
        sub = api.store.get(api.submit("s1").json()["id"])
        others = {a.name for a in service.hint_targets(sub)}
        assert "phong" in others
        api.store.set_schedule("phong", rules.Schedule(opens=DUE + timedelta(days=30)), "teacher")
        assert "phong" not in {a.name for a in service.hint_targets(sub)}
        api.store.grant_extension("s1", "phong", DUE + timedelta(days=40), None, "teacher")  # still not open
        assert "phong" not in {a.name for a in service.hint_targets(sub)}
    finally:
        api.store.close()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_skipped_or_ambiguous_local_time_is_refused_in_every_door(tmp_path):
    """Item 8: America/New_York: 2027-03-14 02:30 does not exist, 2027-11-07 01:30 happens twice."""
    api = _api(tmp_path, "America/New_York")
    skipped = "due: 2027-03-14T02:30 does not exist in America/New_York: the clocks skip it"
    twice = ("due: 2027-11-07T01:30 happens twice in America/New_York (the clocks go back): add its offset, "
             "2027-11-07T01:30-04:00 or 2027-11-07T01:30-05:00")
    try:
        assert _call(api, "PUT", f"{BASE}/schedule", {"due": "2027-03-14T02:30"}).json()["detail"] == skipped
        assert _call(api, "PUT", f"{BASE}/extensions/s1", {"due": "2027-11-07T01:30"}).json()["detail"] == twice
        r = _page(api, "/instructor/schedule", {"assignment": "ggsample09", "due": "2027-03-14T02:30", "action": "set"})
        assert (r.status_code, _error(r)) == (422, skipped)
        r = _page(api, "/instructor/extensions", {"assignment": "ggsample09", "student_id": "s1", "due": "2027-11-07T01:30"})
        assert (r.status_code, _error(r)) == (422, twice)
        r = _call(api, "PUT", f"{BASE}/schedule", {"due": "2027-11-07T01:30-05:00"})  # an offset says which
        assert r.status_code == 200 and r.json()["due"] == "2027-11-07T06:30:00Z"
    finally:
        api.store.close()
    env = {"GRADER_TIMEZONE": "America/New_York"}
    r = _grader("schedule", "set", "ggsample09", "--due", "2027-11-07T01:30", data=tmp_path / "data", env=env)
    assert r.returncode == 2 and r.stderr.endswith(f"error: {twice}\n")
    r = _grader("extension", "grant", "--student", "s1", "--assignment", "ggsample09", "--due", "2027-03-14T02:30",
                data=tmp_path / "data", env=env)
    assert r.returncode == 2 and r.stderr.endswith(f"error: {skipped}\n")


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_an_unknown_assignment_or_student_is_refused_by_name(tmp_path):
    """Item 9, every door."""
    api = _api(tmp_path)
    try:
        r = _call(api, "PUT", "/api/v1/assignments/nope/schedule", {"due": "2027-01-15T23:59"})
        assert (r.status_code, r.json()["detail"]) == (404, "no assignment 'nope'")
        r = _call(api, "PUT", f"{BASE}/extensions/nobody", {"due": "2027-01-15T23:59"})
        assert (r.status_code, r.json()["detail"]) == (422, "no student 'nobody'")
        r = _call(api, "PUT", f"{BASE}/overrides/nobody", {"score": 5, "reason": "x"})
        assert (r.status_code, r.json()["detail"]) == (422, "no student 'nobody'")
        r = _page(api, "/instructor/overrides", {"assignment": "ggsample09", "student_id": "nobody", "score": "5", "reason": "x"})
        assert (r.status_code, _error(r)) == (422, "no student 'nobody'")
        assert _audit_count(api.store) == 0
    finally:
        api.store.close()
    data = tmp_path / "data"
    r = _grader("schedule", "set", "nope", "--due", "2027-01-15T23:59", data=data)
    assert (r.returncode, r.stderr) == (2, "error: no assignment 'nope'\n")
    for cmd in (("extension", "grant", "--due", "2027-01-15T23:59"), ("override", "set", "--score", "5", "--reason", "x")):
        r = _grader(*cmd, "--student", "nobody", "--assignment", "ggsample09", data=data)
        assert (r.returncode, r.stderr) == (2, "error: no student 'nobody'\n"), cmd


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_reason_cannot_forge_an_audit_line(tmp_path):
    """Item 10: a newline, a tab or an escape in a reason prints as its escape, on the entry's line."""
    api = _api(tmp_path)
    forged = "oral\n2027-01-01 00:00 JST\tcli:root\toverride\tggsample09\ts2\t- -> 100\t\x1b[2Kforged"
    try:
        assert _call(api, "PUT", f"{BASE}/overrides/s1", {"score": 70, "reason": forged}).status_code == 200
    finally:
        api.store.close()
    r = _grader("audit", data=tmp_path / "data")
    (line,) = r.stdout.splitlines()
    assert line.split("\t")[1:] == ["api:teacher", "override", "ggsample09", "s1", "- -> 70",
                                    "oral\\n2027-01-01 00:00 JST\\tcli:root\\toverride\\tggsample09\\ts2\\t- -> 100\\t"
                                    "\\x1b[2Kforged"]


def test_page_and_api_changes_reach_the_lms_poster_at_once(tmp_path):
    """Item 11: a change from the page or the API queues the score it moved before it answers
    (no poll); the poll (for the CLI) is a setting."""
    api = _api(tmp_path)
    api.app.state.lti = LtiTool(api.settings, api.store)
    try:
        user, link = _lti_link(api, "s8")
        sub = api.store.create_submission(user, "ggsample09", b"void main() {}")
        _graded(api, sub.id, 90)
        r = _page(api, "/instructor/overrides", {"assignment": "ggsample09", "student_id": "s8", "score": "75",
                                                 "reason": "oral"})
        assert r.status_code == 303
        assert [(p.link_id, p.score_given) for p in api.store.lti_open_scores("ggsample09")] == [(link.id, 75.0)]
        assert _call(api, "PUT", f"{BASE}/overrides/s8", {"score": 85, "reason": "again"}).status_code == 200
        assert [p.score_given for p in api.store.lti_open_scores("ggsample09")] == [85.0]
    finally:
        api.store.close()
    assert Settings(course_poll_s=0.5).course_poll_s == 0.5


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_the_cli_says_what_it_set_and_lists_effective_closes(tmp_path):
    """Item 12, and a partial change keeps what it does not name (--no-close and clear remove)."""
    data = tmp_path / "data"
    store = Store(data)
    store.upsert_user("s1")
    store.close()
    assert _grader("extension", "list", data=data).stdout == "no extensions\n"
    r = _grader("schedule", "set", "ggsample09", "--opens", "2027-01-08T09:00", "--due", "2027-01-15T23:59", "--close",
                "2027-01-18T23:59", "--late-penalty", "10", "--late-floor", "50", "--reason", "syllabus", data=data)
    assert r.returncode == 0, r.stderr
    r = _grader("schedule", "set", "ggsample09", "--counts", "best", "--reason", "R", data=data)
    assert r.stdout == ("ggsample09\topens 2027-01-08 09:00 JST\tdue 2027-01-15 23:59 JST\tcloses 2027-01-18 23:59 JST\t"
                        "late 10% per day, floor 50%\tcounts best\n")
    r = _grader("extension", "grant", "--student", "s1", "--assignment", "ggsample09", "--due", "2027-01-17T12:00", data=data)
    assert r.stdout == ("s1\tggsample09\tdue 2027-01-17 12:00 JST\tcloses 2027-01-18 23:59 JST (the later of the class's "
                        "close and this due)\n")
    r = _grader("schedule", "set", "ggsample09", "--no-close", data=data)
    assert "\tcloses -\t" in r.stdout
    assert _grader("extension", "list", data=data).stdout == "s1\tggsample09\tdue 2027-01-17 12:00 JST\tcloses never\n"
    r = _grader("override", "set", "--student", "s1", "--assignment", "ggsample09", "--score", "95", "--reason", "oral",
                data=data)
    assert r.stdout == "s1\tggsample09\tfinal score 95 of 100 (override)\toral\n"
    assert _grader("schedule", "clear", "ggsample09", data=data).stdout == "ggsample09\tno schedule (always open, nothing late)\n"


def test_the_page_schedule_form_round_trips_exactly(tmp_path):
    """Saving the form with only the penalty changed keeps a due of 23:59:59 and the second
    (standard-time) 01:30 of a day the clocks go back."""
    api = _api(tmp_path, "America/New_York")
    try:
        assert _call(api, "PUT", f"{BASE}/schedule", {"opens": "2027-11-07T01:30-05:00", "due": "2027-11-14T23:59:59",
                                                      "late_penalty": 10}).status_code == 200
        api.http.cookies.set("grader_session", api.store.create_session(api.store.user("teacher"), 3600))
        html = api.http.get("/instructor?assignment=ggsample09").text
        api.http.cookies.clear()
        form = {name: re.search(rf'<input[^>]*name="{name}"[^>]*value="([^"]*)"', html).group(1)
                for name in ("opens", "due", "close", "late_penalty", "late_floor")}
        assert (form["opens"], form["due"]) == ("2027-11-07T01:30", "2027-11-14T23:59:59")
        r = _page(api, "/instructor/schedule", {**form, "late_penalty": "5", "per": "day", "counts": "latest",
                                                "assignment": "ggsample09", "action": "set"})
        assert r.status_code == 303, _error(r)
        s = api.store.schedule("ggsample09")
        assert (s.opens, s.due, s.late_penalty) == (datetime(2027, 11, 7, 6, 30, tzinfo=UTC),
                                                    datetime(2027, 11, 15, 4, 59, 59, tzinfo=UTC), 5.0)
        last = json.loads(api.store.audit()[-1].new)
        assert last["late_penalty"] == 5.0
    finally:
        api.store.close()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_audit_values_are_typed_json_per_kind_and_an_older_versions_still_read(tmp_path):
    """An override's and a regrade's audit values are JSON objects (not ``"12 requeued"`` parsed
    back); the strings an older version wrote read into the same shape, in the CLI, the API and
    the page alike."""
    from grader.course.store import audit_data
    from grader.course.term import describe
    from grader.service.instructor_views import audit_rows

    store = Store(tmp_path / "data")
    try:
        store.clock = FixedClock(DUE)
        store.upsert_user("s1", "S One")
        store.set_override("s1", "ggsample09", 85, "oral exam", "t")
        store.set_override("s1", "ggsample09", 90.5, "regraded", "t")
        store.audit_regrade("ggsample09", "t", 12)
        with store._transaction() as db:  # what an older version wrote
            for what, old, new in (("override", "85", "90.5"), ("regrade", None, "12 requeued")):
                db.execute("INSERT INTO course_audit (at, who, what, assignment, student_id, old, new, reason) "
                           "VALUES (0, 'old', ?, 'ggsample09', 's1', ?, ?, '')", (what, old, new))
        log = store.audit()
        assert [(e.what, e.old, e.new) for e in log] == [
            ("override", None, '{"score": 85.0}'), ("override", '{"score": 85.0}', '{"score": 90.5}'),
            ("regrade", None, '{"requeued": 12}'), ("override", "85", "90.5"), ("regrade", None, "12 requeued")]
        assert [(audit_data(e.what, e.old), audit_data(e.what, e.new)) for e in log] == [
            (None, {"score": 85.0}), ({"score": 85.0}, {"score": 90.5}), (None, {"requeued": 12}),
            ({"score": 85.0}, {"score": 90.5}), (None, {"requeued": 12})]
        assert [(describe(e.old, "Asia/Tokyo", e.what), describe(e.new, "Asia/Tokyo", e.what)) for e in log] == [
            ("-", "85"), ("85", "90.5"), ("-", "12 requeued"), ("85", "90.5"), ("-", "12 requeued")]
        rows = audit_rows(log, "Asia/Tokyo", "ja")  # the page, newest first, in Japanese
        assert [(r["old"], r["new"]) for r in rows] == [
            ("—", "12 件を再採点"), ("85", "90.5"), ("—", "12 件を再採点"), ("85", "90.5"), ("—", "85")]
    finally:
        store.close()
    r = _grader("audit", data=tmp_path / "data")
    assert r.returncode == 0 and [line.split("\t")[5] for line in r.stdout.splitlines()] == [
        "- -> 85", "85 -> 90.5", "- -> 12 requeued", "85 -> 90.5", "- -> 12 requeued"]
