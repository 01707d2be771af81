"""A whole course term on a real server, with the LMS's gradebook watching (issue 26).

A real ``grader serve`` whose course clock is a file (``GRADER_CLOCK_FILE``: the test moves time
by writing it, nothing sleeps toward a deadline), the test platform (lti1p3platform,
tests/lti_platform.py) and Chromium. Alice launches the activity and walks the term: before it
opens (refused), on time, late with its penalty, an extension, after her close (refused, nothing
stored), an override, a class regrade. At each step the gradebook must hold the course rule's
final score, with the submission's time as its timestamp. The schedule is set with the CLI (a
change from another process, which the running service notices), the rest through the API.
"""

from __future__ import annotations

import time
from datetime import datetime, timedelta

import httpx
import pytest

from grader.course.clock import parse_time
from grader.service.store import Store
from tests.conftest import SHADERS
from tests.lti_platform import LMS, USERS
from tests.service.test_lti import deep_linked, launched, wait_for
from tests.service_helpers import Server, cli, new_token

pytestmark = [pytest.mark.browser, pytest.mark.server]

DUE = parse_time("2027-01-15T23:59")  # Asia/Tokyo: 14:59 UTC
REFERENCE = SHADERS / "reference.frag"


@pytest.fixture(scope="module")
def term(tmp_path_factory):
    data = tmp_path_factory.mktemp("term")
    clock = data.parent / "clock.txt"
    clock.write_text((DUE - timedelta(days=10)).isoformat())
    server = Server(data, GRADER_CLOCK_FILE=str(clock))
    lms = LMS(server.url).start()
    cli("lti", "add-platform", *lms.tool_args(), data=data)
    cli("lti", "allow-instructor", "--issuer", lms.url, "--sub", USERS["teacher"][0], data=data)
    token = new_token("--instructor", "--student", "prof", data=data)
    server.start()
    yield server, lms, data, clock, token
    server.stop()
    lms.stop()


def _upload(page, server, shader) -> int:
    """Alice uploads on the assignment's page: the answer's status (303 to her result when taken)."""
    page.goto(f"{server.url}/?assignment=ggsample09")
    page.set_input_files("input[name=file]", str(shader))
    with page.expect_response(lambda r: r.url.endswith("/submit")) as answer:
        page.click("text=Grade it")
    page.wait_for_load_state()
    return answer.value.status


def _posted(lms: LMS, count: int) -> dict:
    """The gradebook's newest score once it has ``count`` of them."""
    wait_for(lambda: len(lms.scores) >= count, timeout=40, what=f"score post {count}")
    return lms.scores[-1]


def _alice(data):
    store = Store(data)
    try:
        user = next((u for u in store.users() if u.name == "Alice Liddell"), None)
        if user is None:
            return []
        return [(s.id, s.created_at, s.score, s.finished_at) for s in sorted(store.for_user(user), key=lambda s: s.created_at)]
    finally:
        store.close()


def test_a_term_from_opening_to_final_grades(term, browser):
    server, lms, data, clock, token = term
    api = httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {token}"}, timeout=30)
    base = "/api/v1/assignments/ggsample09"
    cli("schedule", "set", "ggsample09", "--opens", "2027-01-08T09:00", "--due", "2027-01-15T23:59",
        "--close", "2027-01-18T23:59", "--late-penalty", "10", "--per", "day", "--late-floor", "50", data=data)
    link = deep_linked(browser, (server, lms, data))
    context, page, launch = launched(browser, lms, link, "alice")
    assert launch.status == 200
    page.wait_for_selector("input[name=file]")

    # before it opens: refused with when it opens, nothing stored
    assert _upload(page, server, REFERENCE) == 403
    assert "opens at 2027-01-08 09:00 JST" in page.inner_text("#error") and _alice(data) == []

    # on time: the gradebook gets 100, stamped with the submission's time
    clock.write_text((DUE - timedelta(hours=1)).isoformat())
    assert _upload(page, server, REFERENCE) == 303
    first = _posted(lms, 1)
    assert first["scoreGiven"] == 100 and datetime.fromisoformat(first["timestamp"]) == DUE - timedelta(hours=1)

    # late: one day and a second after due is two started days: 100 - 2 x 10 % of 100 = 80
    late_at = DUE + timedelta(days=1, seconds=1)
    clock.write_text(late_at.isoformat())
    assert _upload(page, server, REFERENCE) == 303
    late = _posted(lms, 2)
    assert late["scoreGiven"] == 80 and datetime.fromisoformat(late["timestamp"]) == late_at
    assert late["comment"].endswith("(1 d late: 20 points off)"), late["comment"]
    subs = _alice(data)
    assert [s[2] for s in subs] == [100, 100]
    mine = httpx.get(f"{server.url}/api/v1/submissions/{subs[1][0]}", headers={"Authorization": f"Bearer {token}"}).json()
    assert (mine["score"], mine["late_seconds"], mine["penalty_points"], mine["final_score"]) == (100, 86401, 20.0, 80.0)

    # an extension to two days after due: the late upload is on time for her; re-posted, nothing re-rendered
    r = api.put(f"{base}/extensions/s1001", json={"due": "2027-01-17T23:59", "reason": "flu"})
    assert r.status_code == 200, r.text
    assert r.json()["shown"]["close"] == "2027-01-18 23:59 JST"
    again = _posted(lms, 3)
    assert again["scoreGiven"] == 100 and datetime.fromisoformat(again["timestamp"]) == late_at + timedelta(seconds=1)
    assert _alice(data) == subs  # same rows, same finish times: no grading

    # after her close: refused in her language, nothing stored, the gradebook unchanged
    clock.write_text((DUE + timedelta(days=3, minutes=1)).isoformat())
    assert _upload(page, server, SHADERS / "starter.frag") == 403
    assert "closed at 2027-01-18 23:59 JST" in page.inner_text("#error")
    assert _alice(data) == subs and len(lms.scores) == 3

    # an override from the CLI (another process): the service notices and posts it
    cli("override", "set", "--student", "s1001", "--assignment", "ggsample09", "--score", "95",
        "--reason", "oral exam", data=data)
    over = _posted(lms, 4)
    assert over["scoreGiven"] == 95 and "oral exam" in over["comment"]

    # the extension revoked: the override stands, so the gradebook keeps 95
    assert api.delete(f"{base}/extensions/s1001").status_code == 204
    # a class regrade: lateness is the submission's own, the override stands; nothing new posted
    assert api.post(f"{base}/regrade").json()["requeued"] == 2
    wait_for(lambda: all(s[3] is not None and s[3] != old[3] for s, old in zip(_alice(data), subs)),
             timeout=60, what="the regrade")
    time.sleep(6)  # the poster's idle period: a changed score would be queued and sent by now
    assert len(lms.scores) == 4
    mine = httpx.get(f"{server.url}/api/v1/submissions/{subs[1][0]}", headers={"Authorization": f"Bearer {token}"}).json()
    assert (mine["late_seconds"], mine["penalty_points"], mine["final_score"]) == (86401, 20.0, 95.0)
    assert [s[1] for s in _alice(data)] == [s[1] for s in subs]  # the submission times, never the regrade's
    audit = cli("audit", "--assignment", "ggsample09", data=data)
    for what in ("schedule", "extension", "override", "regrade"):
        assert what in audit
    grades = api.get(f"{base}/grades.csv").text.splitlines()
    row = dict(zip(grades[0].lstrip("\ufeff").split(","), grades[1].split(",")))
    assert (row["student_id"], row["final_score"], row["override"], row["submissions"], row["best"]) == (
        "s1001", "95", "95", "2", "100")
    context.close()
    api.close()
