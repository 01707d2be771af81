"""The hourly limit holds under concurrency, on a real `grader serve` with real SQLite.

The count and the INSERT used to be separate steps with an ``await`` between them, so uploads
arriving together all saw the same count and all got in. Now they are one transaction.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from datetime import datetime
from zoneinfo import ZoneInfo

import pytest

from grader.service.store import RateLimited, Store
from tests.conftest import variant
from tests.service_helpers import LiveApp, instructor_token, student_token

SUBMIT = "/api/v1/assignments/{}/submissions"
# a compile error: accepted and stored like any shader, and graded in milliseconds
QUICK = variant("normalize(h)", "normalize(nm)")


@pytest.fixture(scope="module")
def env(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("rate")
    tokens = {s: student_token(data, s) for s in ("r1", "r2", "r3")}
    teacher = instructor_token(data)
    server = LiveApp(data, pool, GRADER_RATE_LIMIT="10", GRADER_RATE_LIMIT_TOTAL="12").start()
    yield server, tokens, teacher
    server.stop()


def rows_of(server: LiveApp, student_id: str) -> dict[str, int]:
    with sqlite3.connect(server.data / "grader.db") as db:
        return dict(db.execute("SELECT s.assignment, COUNT(*) FROM submissions s JOIN users u ON u.id = s.user_id "
                               "WHERE u.student_id = ? GROUP BY s.assignment", (student_id,)).fetchall())


def together(n: int, send) -> list:
    """Run ``send()`` in ``n`` threads released at the same moment; their answers."""
    gate, out = threading.Barrier(n), [None] * n

    def one(i):
        gate.wait()
        out[i] = send()

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return out


def assert_again(r, lead: str) -> None:
    """The refusal names the clock time (course zone, whole minutes, never early) at which the
    next upload is allowed: Retry-After seconds from now, rounded up to the minute."""
    detail = r.json()["detail"]
    assert detail.startswith(lead), detail
    when = datetime.strptime(detail[len(lead):], "%Y-%m-%d %H:%M JST").replace(tzinfo=ZoneInfo("Asia/Tokyo"))
    allowed = time.time() + int(r.headers["retry-after"])
    assert allowed - 5 <= when.timestamp() <= allowed + 65, (detail, allowed)


@pytest.mark.server
def test_concurrent_uploads_cannot_pass_the_hourly_limit(env):
    """Limit 10: nine uploads, then sixteen at once. Exactly one of the sixteen gets in; the
    other fifteen get 429 with Retry-After, and the store holds exactly ten rows."""
    server, tokens, _ = env
    with server.client(tokens["r1"]) as c:
        for _ in range(9):
            assert c.post(SUBMIT.format("ggsample09"), content=QUICK).status_code == 202
        answers = together(16, lambda: c.post(SUBMIT.format("ggsample09"), content=QUICK))
    codes = sorted(r.status_code for r in answers)
    assert codes == [202] + [429] * 15
    for r in answers:
        if r.status_code == 429:
            assert 3500 <= int(r.headers["retry-after"]) <= 3600
            assert_again(r, "limit of 10 submissions per hour reached; you can submit again from ")
    assert rows_of(server, "r1") == {"ggsample09": 10}


@pytest.mark.server
def test_the_total_across_assignments_is_capped_too(env):
    """Per assignment alone, ten assignments would allow 300 an hour; GRADER_RATE_LIMIT_TOTAL
    (12 here) caps a student's submissions across all assignments, in the same transaction."""
    server, tokens, _ = env
    with server.client(tokens["r2"]) as c:
        for _ in range(10):
            assert c.post(SUBMIT.format("ggsample09"), content=QUICK).status_code == 202
        answers = together(6, lambda: c.post(SUBMIT.format("phong"), content=QUICK))
        assert sorted(r.status_code for r in answers) == [202, 202, 429, 429, 429, 429]
        r = c.post(SUBMIT.format("decal"), content=QUICK)
        assert r.status_code == 429
        assert_again(r, "limit of 12 submissions per hour across all assignments reached; you can submit again from ")
        rate = c.get("/api/v1/assignments/decal/rate").json()
        assert (rate["limit"], rate["remaining"], rate["total_limit"], rate["total_remaining"]) == (10, 0, 12, 0)
    assert rows_of(server, "r2") == {"ggsample09": 10, "phong": 2}


@pytest.mark.server
def test_the_page_shows_the_limit_when_concurrent_uploads_race(env):
    """The page goes through the same transaction: of sixteen simultaneous form posts after
    nine uploads, one is graded (a redirect to its result) and fifteen get the page back with
    the limit's message and 429."""
    server, tokens, _ = env
    with server.client(tokens["r3"]) as c:
        for _ in range(9):
            assert c.post(SUBMIT.format("ggsample09"), content=QUICK).status_code == 202
    page = server.client()
    page.follow_redirects = False
    assert page.post("/login", data={"token": tokens["r3"]}).status_code == 303
    form = {"assignment": "ggsample09", "source": QUICK.decode()}
    answers = together(16, lambda: page.post("/submit", data=form, files={"file": ("", b"")}))
    page.close()
    assert sorted(r.status_code for r in answers) == [303] + [429] * 15
    refused = [r for r in answers if r.status_code == 429]
    for r in refused:
        assert "limit of 10 submissions per hour reached; you can submit again from " in r.text and 'id="error"' in r.text
        assert 3500 <= int(r.headers["retry-after"]) <= 3600
    assert rows_of(server, "r3") == {"ggsample09": 10}


@pytest.mark.server
def test_instructors_have_no_limit(env):
    server, _, teacher = env
    with server.client(teacher) as c:
        answers = together(14, lambda: c.post(SUBMIT.format("ggsample09"), content=QUICK))
    assert [r.status_code for r in answers] == [202] * 14


def test_store_counts_and_inserts_in_one_transaction(tmp_path):
    """The store on its own, from threads: a cap of 3 lets exactly 3 of 12 in and names the
    cap that refused the others; a refused upload leaves no source file behind."""
    store = Store(tmp_path / "data")
    user = store.upsert_user("t1")
    outcomes = together(12, lambda: _try(store, user, b"void main() {}\n"))
    assert sorted(o for o in outcomes if isinstance(o, str)) == ["ok"] * 3
    refused = [o for o in outcomes if isinstance(o, RateLimited)]
    assert len(refused) == 9 and {(e.scope, e.limit) for e in refused} == {("assignment", 3)}
    with pytest.raises(RateLimited) as total:
        store.create_submission(user, "phong", b"// another\n", limit=3, total_limit=3)
    assert (total.value.scope, total.value.limit) == ("total", 3)
    assert len(list((tmp_path / "data" / "sources").rglob("*"))) == 2  # one folder, one file: the accepted source
    store.close()


def _try(store: Store, user, data: bytes):
    try:
        store.create_submission(user, "ggsample09", data, limit=3)
        return "ok"
    except RateLimited as exc:
        return exc
