"""A course term through the API, with time from an injected clock (no test sleeps toward a
deadline): on time, late with its penalty, closed and refused, an extension, an override, and
the audit log; the CLI that sets them. In process (TestClient) on the real app and store."""

from __future__ import annotations

import subprocess
import sys
from datetime import timedelta

import pytest

from grader.course import rules
from grader.course.clock import FixedClock, parse_time
from grader.engine.result import Result
from grader.service.store import Store
from tests.conftest import ROOT
from tests.service.test_api import Api

DUE = parse_time("2027-01-15T23:59")  # Asia/Tokyo


def _term(tmp_path) -> tuple[Api, FixedClock]:
    api = Api(tmp_path)
    clock = FixedClock(DUE - timedelta(days=1))
    api.store.clock = clock
    api.store.set_schedule("ggsample09", rules.Schedule(opens=DUE - timedelta(days=7), due=DUE, close=DUE + timedelta(days=3),
                                                        late_penalty=10, per="day", late_floor=50), "teacher")
    return api, clock


def _graded(api: Api, sid: str, score: float) -> None:
    assert api.store.mark_running(sid) is not None
    result = Result(assignment="ggsample09", status="graded", score=score).model_dump_json()
    assert api.store.finish(sid, result, "graded", score, 0.1, attempt=api.store.get(sid).attempts)


def _at(api: Api, clock: FixedClock, when, who: str = "s1"):
    clock.set(when)
    r = api.submit(who)
    if r.status_code == 202:  # the row's time is the clock's
        assert api.store.get(r.json()["id"]).created_at == when.timestamp()
    return r


def test_on_time_late_and_closed(tmp_path):
    api, clock = _term(tmp_path)
    try:
        on_time = _at(api, clock, DUE).json()["id"]  # exactly at due is on time
        late = _at(api, clock, DUE + timedelta(days=1, seconds=1)).json()["id"]  # two started days
        for sid in (on_time, late):
            _graded(api, sid, 90)
        got = {sid: api.get(f"/api/v1/submissions/{sid}", "s1").json() for sid in (on_time, late)}
        assert [(g["score"], g["late_seconds"], g["penalty_points"], g["final_score"]) for g in got.values()] == [
            (90, 0, 0.0, 90.0), (90, 86401, 20.0, 70.0)]
        before = api.stored()
        r = _at(api, clock, DUE + timedelta(days=3, seconds=1))
        assert r.status_code == 403
        assert r.json() == {"detail": "ggsample09 closed at 2027-01-18 23:59 JST; your file was not accepted"}
        r = api.submit("s1", headers={"Accept-Language": "ja"})
        assert r.status_code == 403 and "2027-01-18 23:59 JST" in r.json()["detail"] and "締め切" in r.json()["detail"]
        assert api.stored() == before  # nothing stored
        assert api.get("/api/v1/assignments/ggsample09/rate", "s1").json()["remaining"] == 3  # the two refusals used none
        assert api.submit("teacher").status_code == 202  # instructors may still submit
        clock.set(DUE - timedelta(days=8))
        r = api.submit("s2")
        assert (r.status_code, r.json()["detail"]) == (403, "ggsample09 opens at 2027-01-08 23:59 JST; your file was not accepted")
        rows = _csv(api)
        assert rows["s1"][3:] == ["90", "100", "graded", "2027-01-16T23:59:01+09:00", late, "70", "86401", "20", "", "2", "90"]
        api.store.set_schedule("ggsample09", rules.Schedule(due=DUE, late_penalty=10, late_floor=50, counts="best"), "teacher")
        api.store.set_override("s2", "ggsample09", 55.0, "make-up exam", "teacher")
        rows = _csv(api)  # the best after penalties is the on-time 90; s2 has no submission: the override is her grade
        assert rows["s1"][7:] == [on_time, "90", "0", "0", "", "2", "90"]
        assert rows["s2"] == ["s2", "Name s2", "ggsample09", "", "100", "", "", "", "55", "", "", "55", "0", ""]
    finally:
        api.store.close()


def _csv(api: Api) -> dict[str, list[str]]:
    import csv
    import io

    r = api.get("/api/v1/assignments/ggsample09/grades.csv", "teacher")
    rows = list(csv.reader(io.StringIO(r.text.lstrip("\ufeff"))))
    assert rows[0][8:] == ["final_score", "late_seconds", "penalty_points", "override", "submissions", "best"]
    return {row[0]: row for row in rows[1:]}


def test_an_extension_an_override_and_the_audit_log(tmp_path):
    api, clock = _term(tmp_path)
    try:
        api.store.grant_extension("s2", "ggsample09", DUE + timedelta(days=5), None, "teacher", "sick note")
        sid = _at(api, clock, DUE + timedelta(days=4), who="s2")  # after the class's close, before their own
        assert sid.status_code == 202
        sid = sid.json()["id"]
        _graded(api, sid, 80)
        body = api.get(f"/api/v1/submissions/{sid}", "s2").json()
        assert (body["late_seconds"], body["final_score"]) == (0, 80.0)
        api.store.set_override("s2", "ggsample09", 95.0, "oral exam", "teacher")
        assert api.get(f"/api/v1/submissions/{sid}", "s2").json()["final_score"] == 95.0
        assert api.store.requeue(sid)  # a regrade: graded again later, lateness from the submission's own time
        clock.set(DUE + timedelta(days=30))
        _graded(api, sid, 80)
        body = api.get(f"/api/v1/submissions/{sid}", "s2").json()
        assert (body["late_seconds"], body["final_score"]) == (0, 95.0)  # the override survives the regrade
        assert _csv(api)["s2"][8:] == ["95", "0", "0", "95", "1", "80"]  # the override is the final score
        api.store.set_override("s2", "ggsample09", None, "mistake", "teacher")
        assert api.get(f"/api/v1/submissions/{sid}", "s2").json()["final_score"] == 80.0
        log = [(e.what, e.student_id, e.old, e.new, e.reason) for e in api.store.audit("ggsample09")]
        assert [row[0] for row in log] == ["schedule", "extension", "override", "override"]
        assert log[2][2:] == (None, '{"score": 95.0}', "oral exam") and log[3][2:] == ('{"score": 95.0}', None, "mistake")
        assert api.store.audit("ggsample09")[1].at == DUE - timedelta(days=1)  # the clock's time, not the machine's
    finally:
        api.store.close()


def _grader(*args: str, data) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "grader.cli", *args, "--data", str(data)], cwd=ROOT, capture_output=True,
                          text=True)


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_the_cli_sets_shows_and_refuses(tmp_path):
    data = tmp_path / "data"
    r = _grader("schedule", "set", "ggsample09", "--due", "2027-01-15T23:59", "--close", "2027-01-18T23:59+09:00",
                "--late-penalty", "10", "--late-floor", "50", data=data)
    assert r.returncode == 0, r.stderr
    r = _grader("schedule", "show", "ggsample09", data=data)
    assert r.stdout == ("ggsample09\topens -\tdue 2027-01-15 23:59 JST\tcloses 2027-01-18 23:59 JST\t"
                        "late 10% per day, floor 50%\tcounts latest\n")
    r = _grader("schedule", "set", "ggsample09", "--due", "tomorrow", data=data)
    assert r.returncode == 2 and "not an ISO time: 'tomorrow'" in r.stderr
    r = _grader("schedule", "set", "ggsample09", "--due", "2027-01-15T23:59", "--close", "2027-01-14T00:00", data=data)
    assert (r.returncode, r.stderr) == (2, "error: the assignment cannot close before it is due\n")
    store = Store(data)
    store.upsert_user("s1", "Student One")
    store.close()
    r = _grader("override", "set", "--student", "s1", "--assignment", "ggsample09", "--score", "88",
                "--reason", "regraded by hand", data=data)
    assert (r.returncode, r.stdout) == (0, "s1\tggsample09\tfinal score 88 of 100 (override)\tregraded by hand\n")
    r = _grader("override", "clear", "--student", "s9", "--assignment", "ggsample09", "--reason", "x", data=data)
    assert r.returncode == 2 and "s9 has no override" in r.stderr
    r = _grader("audit", "--assignment", "ggsample09", data=data)
    lines = r.stdout.splitlines()
    assert [ln.split("\t")[2] for ln in lines] == ["schedule", "override"] and lines[1].endswith("- -> 88\tregraded by hand")
    assert all(ln.split("\t")[0].endswith(" JST") for ln in lines)




def _put(api: Api, url: str, body: dict | None = None, who: str = "teacher", method: str = "put"):
    return api.http.request(method.upper(), url, headers=api.as_(who), json=body)


def test_the_api_sets_schedules_extensions_and_overrides_and_audits_them(tmp_path):
    """Instructors set the term through the API (bearer token); final scores follow at once,
    nothing is graded again; a student gets 404; every change and a class regrade is in the
    audit log, in UTC and as the course's clock shows it."""
    api, clock = _term(tmp_path)
    base = "/api/v1/assignments/ggsample09"
    try:
        sid = _at(api, clock, DUE + timedelta(hours=30)).json()["id"]  # two started days late
        _graded(api, sid, 90)
        assert api.get(f"{base}/schedule", "s1").status_code == 404
        assert _put(api, f"{base}/schedule", {"due": "2027-01-15T23:59"}, who="s1").status_code == 404
        r = _put(api, f"{base}/schedule", {"due": "2027-01-16T23:59", "close": "2027-01-20T23:59", "late_penalty": 5,
                                           "per": "day", "late_floor": 0, "reason": "snow day"})
        assert r.status_code == 200, r.text
        assert (r.json()["due"], r.json()["shown"]["due"]) == ("2027-01-16T14:59:00Z", "2027-01-16 23:59 JST")
        assert api.get(f"/api/v1/submissions/{sid}", "s1").json()["final_score"] == 85.0  # 6 h late: one day, 5 %
        assert _put(api, f"{base}/schedule", {"due": "someday"}).status_code == 422
        assert _put(api, f"{base}/schedule", {"due": "2027-01-16T23:59", "close": "2027-01-10T00:00"}).status_code == 422
        r = _put(api, f"{base}/extensions/s1", {"due": "2027-01-17T12:00", "reason": "flu"})
        assert (r.status_code, r.json()["shown"]) == (200, {"due": "2027-01-17 12:00 JST", "close": "2027-01-20 23:59 JST"})
        assert api.get(f"/api/v1/submissions/{sid}", "s1").json()["final_score"] == 90.0
        assert [e["student_id"] for e in api.get(f"{base}/extensions", "teacher").json()] == ["s1"]
        r = _put(api, f"{base}/overrides/s1", {"score": 77, "reason": "oral exam"})
        assert (r.status_code, r.json()["final_score"], r.json()["override_reason"]) == (200, 77.0, "oral exam")
        assert _put(api, f"{base}/overrides/s1", {"score": 77, "reason": ""}).status_code == 422
        assert _put(api, f"{base}/overrides/s1", {"score": 101, "reason": "x"}).status_code == 422
        st = api.get(f"{base}/standings", "teacher").json()
        assert [(s["student_id"], s["submissions"], s["final_score"], s["best"], s["override"]) for s in st] == [
            ("s1", 1, 77.0, 90.0, 77.0)]
        assert _put(api, f"{base}/overrides/s1", {"reason": "mistake"}, method="delete").json()["final_score"] == 90.0
        assert _put(api, f"{base}/overrides/s1", {"reason": "again"}, method="delete").status_code == 404
        assert _put(api, f"{base}/extensions/s1", method="delete").status_code == 204
        assert _put(api, f"{base}/extensions/s1", method="delete").status_code == 404
        assert api.post(f"{base}/regrade", "teacher").json()["requeued"] == 1
        log = api.get("/api/v1/audit?assignment=ggsample09", "teacher").json()
        assert [(e["what"], e["who"], e["reason"]) for e in log] == [
            ("schedule", "teacher", ""), ("schedule", "api:teacher", "snow day"), ("extension", "api:teacher", "flu"),
            ("override", "api:teacher", "oral exam"), ("override", "api:teacher", "mistake"),
            ("extension", "api:teacher", ""), ("regrade", "api:teacher", "")]
        assert (log[3]["new"], log[3]["new_shown"]) == ('{"score": 77.0}', "77")  # typed JSON per kind, shown in words
        assert (log[-1]["new"], log[-1]["new_shown"]) == ('{"requeued": 1}', "1 requeued")
        assert log[1]["new_shown"] == ("due 2027-01-16 23:59 JST, close 2027-01-20 23:59 JST; late 5% per day, floor 0%; "
                                       "counts latest")
        assert (log[2]["old_shown"], log[2]["new_shown"]) == ("-", "due 2027-01-17 12:00 JST")
        assert log[1]["shown"] == "2027-01-17 05:59 JST" and log[1]["at"] == "2027-01-16T20:59:00Z"
        assert api.store.get(sid).state == "queued"  # the regrade; lateness stays the submission's own
        assert api.get(f"/api/v1/submissions/{sid}", "s1").json()["late_seconds"] == 6 * 3600
    finally:
        api.store.close()
