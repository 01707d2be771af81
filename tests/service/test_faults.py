"""Faults the service must come through with trustworthy verdicts: a full disk, start-up and
regrade races, a regrade after the assets changed, a liveness probe under load, and clients that
stop half way through a request head. Real `grader serve` on loopback, real workers and GL, real
SQLite, a real (tmpfs) file system that fills up: no mocks."""

from __future__ import annotations

import concurrent.futures
import errno
import html
import io
import os
import re
import socket
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest
from PIL import Image

from grader.service.dispatcher import STORE_RETRY
from grader.service.store import DISK_FULL, Store
from tests.conftest import ENDLESS, shader
from tests.service_helpers import LiveApp, Server, cli, instructor_token, new_token, wait_done

SUBMIT = "/api/v1/assignments/ggsample09/submissions"


def attempts(data: Path, sid: str) -> int:
    """How many gradings a submission has had: the store's own count, read from the database."""
    db = sqlite3.connect(f"file:{data / 'grader.db'}?mode=ro", uri=True)
    try:
        return db.execute("SELECT attempts FROM submissions WHERE id = ?", (sid,)).fetchone()[0]
    finally:
        db.close()


def settle(server: Server, seconds: float = 1.5) -> None:
    """Let a second grading, if one was (wrongly) queued, happen before counting: wait until
    nothing is queued, then a little longer than a grading of the reference takes."""
    deadline = time.time() + 30
    while httpx.get(server.url + "/readyz", timeout=5).json()["queued"] and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(seconds)


def tmp_files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.tmp"))


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


# --- a regrade's pictures are its own ---------------------------------------------------------

def _jpeg(rgb: tuple[int, int, int]) -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (64, 64), rgb).save(buf, "JPEG", quality=92)
    return buf.getvalue()


def _png(level: int) -> bytes:
    buf = io.BytesIO()
    Image.new("L", (64, 64), level).save(buf, "PNG")
    return buf.getvalue()


def test_regrade_replaces_pictures_and_drops_cases_it_no_longer_has(tmp_path):
    """A regrade after the assets changed must show its own pictures, not the first grading's
    (the store used to keep whatever file was already linked at the picture's name), and a case
    the new result does not have must lose its pictures. Real picture bytes, real store."""
    store = Store(tmp_path / "data")
    user = store.upsert_user("pics")
    sub = store.create_submission(user, "ggsample09", shader("reference.frag"))
    old = {"front": {"student": _jpeg((200, 10, 10)), "reference": _jpeg((10, 200, 10)), "diff": _png(40)},
           "back": {"student": _jpeg((10, 10, 200)), "reference": _jpeg((90, 90, 90)), "diff": _png(80)}}
    store.finish(sub.id, "{}", "graded", 70.0, 0.1, old)
    assert store.image_path(sub.id, "front", "student").read_bytes() == old["front"]["student"]

    store.requeue(sub.id)  # new assets: the regrade renders differently and has one case fewer
    new = {"front": {"student": _jpeg((250, 250, 0)), "reference": _jpeg((0, 250, 250)), "diff": _png(200)}}
    assert new["front"]["student"] != old["front"]["student"]
    store.finish(sub.id, "{}", "graded", 90.0, 0.1, new)

    for kind in ("student", "reference", "diff"):
        assert store.image_path(sub.id, "front", kind).read_bytes() == new["front"][kind]
    folder = tmp_path / "data" / "images" / sub.id
    assert files_under(folder) == ["front-diff.png", "front-reference.jpg", "front-student.jpg"]
    assert not store.image_path(sub.id, "back", "student").exists()
    assert tmp_files(tmp_path / "data") == []
    assert store.get(sub.id).score == 90.0
    store.close()


# --- each queued submission is graded once ----------------------------------------------------

@pytest.fixture(scope="module")
def pair(tmp_path_factory, pool):
    """A server on the session's two-worker pool and an instructor token (regrades are the instructor's)."""
    data = tmp_path_factory.mktemp("once")
    teacher = instructor_token(data)
    server = LiveApp(data, pool).start()
    yield server, teacher
    server.stop()


@pytest.mark.server
def test_two_quick_regrades_grade_once(pair):
    """Two regrades in a row (a double click) used to grade twice: the second put the row back
    to queued while the first grading ran, and a second dispatcher graded it again. A regrade
    of a submission that is still queued or being graded is the same grading."""
    server, teacher = pair
    with server.client(teacher) as t:
        r = t.post(SUBMIT + "?wait=true", content=shader("reference.frag"))
        assert r.status_code == 200 and r.json()["score"] == 100
        sid = r.json()["id"]
        assert attempts(server.data, sid) == 1
        first = t.post(f"/api/v1/submissions/{sid}/regrade")
        second = t.post(f"/api/v1/submissions/{sid}/regrade")
        assert (first.status_code, second.status_code) == (202, 202)
        assert wait_done(t, sid)["score"] == 100
        settle(server)
        assert attempts(server.data, sid) == 2
        assert t.get(f"/api/v1/submissions/{sid}").json()["state"] == "done"


@pytest.mark.server
def test_a_class_regrade_grades_everything_again_once_and_waits_behind_uploads(pair):
    """POST /assignments/{a}/regrade queues every finished submission again (one grading each),
    behind any upload: one sent just after the regrade is graded while most of the class still
    waits, not after all of it (it would be last in a first-come queue)."""
    server, teacher = pair
    with server.client(teacher) as t:
        sids = [t.post(SUBMIT, content=shader("reference.frag") + f"\n// {i}\n".encode()).json()["id"] for i in range(24)]
        assert all(wait_done(t, sid)["score"] == 100 for sid in sids)
        settle(server, 0.2)
        before = {s["id"]: attempts(server.data, s["id"]) for s in t.get(SUBMIT).json()["submissions"]}
        r = t.post("/api/v1/assignments/ggsample09/regrade")
        assert r.status_code == 202 and r.json()["requeued"] == len(before) >= 24
        late = t.post(SUBMIT + "?wait=true", content=shader("calibration/bad/b05_flipped_y.frag"))
        assert late.status_code == 200 and late.json()["state"] == "done"
        waiting = sum(s["state"] != "done" for s in t.get(SUBMIT).json()["submissions"])
        assert waiting >= len(before) // 2, waiting  # two workers: a few regrades ran beside it, not the class
        assert all(wait_done(t, sid)["score"] == 100 for sid in sids)
        settle(server)
        assert {sid: attempts(server.data, sid) for sid in before} == {sid: n + 1 for sid, n in before.items()}


@pytest.mark.server
def test_upload_while_the_server_starts_is_graded_once(tmp_path):
    """The API accepts uploads while the workers start; start-up then queued every unfinished
    row, including those uploads, which were queued already, and both dispatchers graded it."""
    data = tmp_path / "data"
    data.mkdir()
    token = new_token("--student", "early", data=data)
    server = Server(data).spawn()
    try:
        deadline = time.time() + 60
        while True:
            assert time.time() < deadline, "the server never answered"
            try:
                if httpx.get(server.url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.02)
        with server.client(token) as c:
            assert c.get("/readyz").status_code == 503  # the workers are still starting
            r = c.post(SUBMIT, content=shader("reference.frag"))
            assert r.status_code == 202, r.text
            assert c.get("/readyz").status_code == 503, "the workers were up before the upload: no start-up race tested"
            sid = r.json()["id"]
            assert wait_done(c, sid)["score"] == 100
            settle(server)
            assert attempts(data, sid) == 1
    finally:
        server.stop()


# --- liveness under load, and request heads that never end -----------------------------------

@pytest.fixture(scope="module")
def busy(tmp_path_factory):
    """One worker, a 2 s request-head limit, waits bounded at 8 s."""
    data = tmp_path_factory.mktemp("busy")
    teacher = new_token("--instructor", data=data)
    server = Server(data, GRADER_WORKERS="1", GRADER_WAIT="8", GRADER_HEADER_TIMEOUT="2").start()
    yield server, teacher
    server.stop()


@pytest.mark.server
def test_healthz_answers_at_once_while_44_requests_wait(busy, capsys):
    """44 uploads with ?wait=true on one worker, each an endless loop that holds the worker for
    its whole time limit. The waiting requests used to hold the thread pool's threads, and the
    (synchronous) liveness probe queued behind them for seconds: a probe would have killed a
    healthy server. Waiting now holds no thread, and /healthz runs on the event loop."""
    server, teacher = busy
    results: list[tuple[int, float]] = []

    def upload() -> tuple[int, float]:
        t0 = time.perf_counter()
        with server.client(teacher) as c:
            r = c.post(SUBMIT + "?wait=true", content=ENDLESS)
        return r.status_code, time.perf_counter() - t0

    with concurrent.futures.ThreadPoolExecutor(44) as ex:
        futures = [ex.submit(upload) for _ in range(44)]
        time.sleep(2.0)  # all of them sent and waiting
        latencies = []
        with httpx.Client(base_url=server.url, timeout=30) as probe:
            for _ in range(10):
                t0 = time.perf_counter()
                r = probe.get("/healthz")
                latencies.append(time.perf_counter() - t0)
                assert r.status_code == 200 and r.json() == {"status": "ok"}
                time.sleep(0.2)
        pending = sum(not f.done() for f in futures)
        results = [f.result() for f in futures]
    with capsys.disabled():
        print(f"\n/healthz with {pending} of 44 ?wait=true requests waiting: "
              f"max {max(latencies) * 1000:.1f} ms, median {sorted(latencies)[5] * 1000:.1f} ms")
    assert max(latencies) < 1.0, latencies
    assert pending >= 40, "the requests were not waiting while /healthz was measured"
    codes = [code for code, _ in results]
    assert set(codes) <= {200, 202} and codes.count(202) >= 40, codes
    # a request whose head arrived is the application's however long it takes: the 2 s head
    # limit never cut one of these (each waited up to 8 s)
    assert min(took for _, took in results) > 2.0


@pytest.mark.server
def test_partial_request_head_is_closed(busy, capsys):
    """A client that sends part of a request head and then nothing used to hold its connection
    for ever (uvicorn's keep-alive timer starts only after a response). It is closed after
    GRADER_HEADER_TIMEOUT seconds, on a fresh connection and after a kept-alive response."""
    server, _ = busy
    took = []
    with socket.create_connection(("127.0.0.1", server.port)) as s:
        s.settimeout(15)
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        t0 = time.perf_counter()
        assert s.recv(1024) == b""  # closed, no answer
        took.append(time.perf_counter() - t0)
    with socket.create_connection(("127.0.0.1", server.port)) as s:
        s.settimeout(15)
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        head = b""
        while b'{"status":"ok"}' not in head:
            head += s.recv(4096)
        assert head.startswith(b"HTTP/1.1 200 OK")
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # the next request stops half way
        t0 = time.perf_counter()
        assert s.recv(1024) == b""
        took.append(time.perf_counter() - t0)
    with capsys.disabled():
        print(f"\npartial request head closed after {took[0]:.2f} s (fresh) and {took[1]:.2f} s (kept alive); "
              f"GRADER_HEADER_TIMEOUT=2")
    assert all(1.5 < t < 5.0 for t in took), took


# --- a full disk ---------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 16 MiB tmpfs to fill up; unmounted afterwards."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs to fill (needs root): {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def fill(ballast: Path, leave: int = 0) -> None:
    """Write ``ballast`` until the file system is full, then give back ``leave`` bytes."""
    fd = os.open(ballast, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        for size in (1 << 20, 1 << 16, 4096, 512, 1):
            block = b"\0" * size
            try:
                while True:
                    os.write(fd, block)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
        if leave:
            os.ftruncate(fd, max(os.fstat(fd).st_size - leave, 0))
    finally:
        os.close(fd)


def readyz(server: Server) -> tuple[int, dict]:
    time.sleep(1.1)  # the disk check is cached for a second
    r = httpx.get(server.url + "/readyz", timeout=10)
    return r.status_code, r.json()


@pytest.mark.server
def test_full_disk_is_reported_retried_and_graded_once_there_is_room(small_disk):
    """The disk fills while a result's pictures are written. The submission used to stay
    `running` until a restart, its page refreshed for ever, `?wait=true` hung for 30 s, new
    uploads got a bare 500, `*.tmp` files were left and /readyz said ready. Now: it goes back to
    the queue with a note the student reads, the waiting request is answered with that state,
    partial pictures and temporary files are removed, new uploads get 507, /readyz says why it
    is not ready, and once there is room again the submission is graded on its own (back-off
    retry) with its normal score."""
    data = small_disk / "data"
    student = new_token("--student", "full", data=data)
    ballast = small_disk / "ballast"
    server = Server(data, GRADER_WORKERS="1", GRADER_MIN_FREE_MB="1", GRADER_STORE_RETRY="1,2").start()
    try:
        with server.client(student) as c:
            assert readyz(server)[0] == 200
            # the endless loop holds the only worker for its time limit, so that the reference
            # is graded only once the disk is full
            hold = c.post(SUBMIT, content=ENDLESS).json()["id"]
            waited: dict = {}

            def wait_for_it() -> None:
                t0 = time.perf_counter()
                with server.client(student) as w:
                    r = w.post(SUBMIT + "?wait=true", files={"file": ("ggsample09.frag", shader("reference.frag"))})
                waited.update(code=r.status_code, body=r.json(), took=time.perf_counter() - t0)

            waiter = threading.Thread(target=wait_for_it)
            waiter.start()
            deadline = time.time() + 10
            while len(listed := c.get("/api/v1/submissions").json()["submissions"]) < 2:
                assert time.time() < deadline, "the upload was not accepted"
                time.sleep(0.02)
            sid = next(s["id"] for s in listed if s["id"] != hold)
            # almost full: the first picture fits, the next does not
            fill(ballast, leave=64 * 1024)
            waiter.join(30)
            assert not waiter.is_alive()
            assert waited["code"] == 202 and waited["took"] < 20, waited
            assert (waited["body"]["id"], waited["body"]["state"], waited["body"]["detail"]) == (sid, "queued", STORE_RETRY)
            assert waited["body"]["result"] is None and waited["body"]["score"] is None
            body = c.get(f"/api/v1/submissions/{sid}").json()
            assert body["state"] in ("queued", "running") and body["detail"] == STORE_RETRY  # never a silent running
            assert files_under(data / "pictures") == [] and files_under(data / "images") == []  # partial pictures gone
            assert tmp_files(data) == []
            code, ready = readyz(server)
            assert code == 503 and not ready["ready"]
            assert ready["detail"].startswith(f"the data directory {data} has ") and \
                ready["detail"].endswith("MiB free, less than the 1 MiB required (GRADER_MIN_FREE_MB)")

            fill(ballast)  # quite full: nothing more can be written, not even a row
            r = c.post(SUBMIT, content=shader("starter.frag"))
            assert (r.status_code, r.json()) == (507, {"detail": DISK_FULL})
            page = c.post("/submit", data={"assignment": "ggsample09"},
                          files={"file": ("g.frag", shader("calibration/good/g03_helper.frag"))})
            assert page.status_code == 507 and DISK_FULL.replace("'", "&#39;") in page.text
            time.sleep(2.5)  # a retry or two on the full disk
            body = c.get(f"/api/v1/submissions/{sid}").json()
            assert (body["state"], body["detail"]) == ("queued", STORE_RETRY)
            html = c.get(f"/s/{sid}").text
            assert STORE_RETRY in html and 'content="1"' not in html  # told why, not refreshed every second
            assert len(c.get("/api/v1/submissions").json()["submissions"]) == 2  # the refused uploads left no row
            assert tmp_files(data) == [] and files_under(data / "pictures") == []
            code, ready = readyz(server)
            assert (code, ready["ready"], ready["detail"]) == \
                (503, False, f"the data directory {data} cannot be written: No space left on device")

            ballast.unlink()  # room again: the back-off retry stores it without anyone asking
            done = wait_done(c, sid, timeout=60)
            assert (done["status"], done["score"], done["detail"]) == ("graded", 100, None)
            case = next(k for k in done["images"])
            for kind, magic in (("student", b"\xff\xd8\xff"), ("reference", b"\xff\xd8\xff"), ("diff", b"\x89PNG")):
                img = c.get(done["images"][case][kind])
                assert img.status_code == 200 and img.content.startswith(magic)
            assert wait_done(c, hold, timeout=60)["status"] == "timeout"
            assert tmp_files(data) == []
            assert "not graded yet" not in c.get(f"/s/{sid}").text
            assert readyz(server) == (200, {"ready": True, "workers": 1, "queued": 0, "detail": ""})
    finally:
        server.stop()


# --- another process holds the database's write lock --------------------------------------------

@pytest.mark.server
def test_a_held_write_lock_gives_a_clear_503_and_reads_do_not_wait(tmp_path):
    """A backup or a sqlite3 shell holding grader.db's write lock longer than GRADER_DB_BUSY: an
    upload is answered 503 with Retry-After within about that long (it used to hang 30 s and
    then 500), nothing of it is stored; a page log-in is 503 too; reads of another student's
    own submissions answer while the upload still waits (they used to queue behind it); and
    once the lock is gone everything works and is graded."""
    data = tmp_path / "data"
    cli("token", "create", "--student", "s1", data=data)
    s1 = new_token("--student", "s1", "--rotate", data=data)
    s2 = new_token("--student", "s2", data=data)
    server = Server(data, GRADER_DB_BUSY="3").start()
    try:
        with server.client(s2) as c2:
            mine = c2.post(SUBMIT, content=shader("reference.frag")).json()["id"]
            wait_done(c2, mine)
        holder = sqlite3.connect(data / "grader.db", isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")  # another process's writer, held for the whole block
        try:
            answered: dict[str, object] = {}

            def upload():
                with server.client(s1) as c1:
                    answered["upload"] = c1.post(SUBMIT, content=shader("starter.frag"))
                    answered["upload_done"] = time.monotonic()

            t = threading.Thread(target=upload)
            started = time.monotonic()
            t.start()
            time.sleep(0.5)  # the upload is waiting for the lock now
            with server.client(s2) as c2:
                listed = c2.get("/api/v1/submissions")
                read_at = time.monotonic()
                one = c2.get(f"/api/v1/submissions/{mine}")
            login = httpx.post(server.url + "/login", data={"token": s2}, follow_redirects=False, timeout=30)
            t.join(60)
            r = answered["upload"]
            assert (listed.status_code, [s["id"] for s in listed.json()["submissions"]]) == (200, [mine])
            assert one.status_code == 200 and one.json()["result"]["score"] == 100
            assert read_at < answered["upload_done"]  # the reads did not queue behind the waiting write
            assert r.status_code == 503 and r.headers["Retry-After"] == "5", r.text
            assert r.json() == {"detail": "the grader's database is busy; nothing was changed, try again in a few seconds"}
            assert answered["upload_done"] - started < 15  # about GRADER_DB_BUSY (3 s), twice at most
            assert login.status_code == 503 and login.headers["Retry-After"] == "5"
            assert holder.execute("SELECT COUNT(*) FROM submissions").fetchone()[0] == 1  # nothing half-stored
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        with server.client(s1) as c1:
            r = c1.post(SUBMIT, content=shader("starter.frag"))
            assert r.status_code == 202
            assert wait_done(c1, r.json()["id"])["state"] == "done"
    finally:
        server.stop()


def _cookies(r: httpx.Response, jar: dict[str, str]) -> dict[str, str]:
    """The tool's cookies as a browser keeps them (httpx keeps no Secure cookie over http://127.0.0.1,
    which browsers count as secure): name=value of each Set-Cookie, a deleted one dropped."""
    from http.cookies import SimpleCookie

    for header in r.headers.get_list("set-cookie"):
        for name, morsel in SimpleCookie(header).items():
            if morsel["max-age"] == "0":
                jar.pop(name, None)
            else:
                jar[name] = morsel.value
    return jar


def _lti_login(server: Server, lms, jar: dict[str, str], **headers: str) -> httpx.Response:
    """The LMS's login initiation for alice, answered by the tool (its cookies into ``jar``)."""
    r = httpx.get(lms.course_url("rl-1", "alice"))
    assert r.status_code in (302, 307), r.text
    r = httpx.get(r.headers["location"], headers=headers)
    _cookies(r, jar)
    return r


def _lti_launch_form(server: Server, lms, jar: dict[str, str]) -> dict:
    """Login initiation and the platform's signed id_token, not yet posted to the tool."""
    r = _lti_login(server, lms, jar)
    assert r.status_code == 302 and r.headers["location"].startswith(f"{lms.url}/auth?"), r.text
    r = httpx.get(r.headers["location"])
    return dict(re.findall(r'name="(id_token|state)" value="([^"]*)"', r.text))


def _cookie_header(jar: dict[str, str]) -> str:
    return "; ".join(f"{k}={v}" for k, v in jar.items())


@pytest.mark.server
def test_lti_login_launch_and_entry_on_a_full_disk_answer_507_and_work_once_there_is_room(small_disk):
    """Issue 24 #10: on a full data disk the LTI login (it stores the nonce and state), the launch
    (it marks the nonce used, makes the account) and the entry (it takes the one-time code, opens a
    session) answered a bare 500. Now each answers 507 with the uploads' own message, in the
    student's language, and nothing is half done: once there is room, the same launch and the
    same entry code work."""
    from grader import i18n
    from tests.lti_platform import LMS

    data = small_disk / "data"
    server = Server(data, GRADER_WORKERS="1", GRADER_MIN_FREE_MB="1")
    lms = LMS(server.url).start()
    lms.links["rl-1"] = {"title": "Normal mapping", "custom": {"assignment": "ggsample09"}, "lineitem": "li-1"}
    cli("lti", "add-platform", *lms.tool_args(), data=data)
    ballast = small_disk / "ballast"
    server.start()
    try:
        entered: dict[str, str] = {}  # a launch that passed before the disk filled: its entry code
        form = _lti_launch_form(server, lms, entered)
        r = httpx.post(server.url + "/lti/launch", data=form, headers={"Cookie": _cookie_header(entered)})
        assert r.status_code == 200, r.text
        _cookies(r, entered)
        enter = re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1)
        pending = {lang: {} for lang in ("en", "ja")}  # launches whose login passed, not posted yet
        forms = {lang: _lti_launch_form(server, lms, jar) for lang, jar in pending.items()}

        fill(ballast)  # nothing more can be written, not even a row
        ja = i18n.gettext(DISK_FULL, "ja")
        for lang, accept, message in (("en", "en", DISK_FULL), ("ja", "ja,en;q=0.5", ja)):
            r = _lti_login(server, lms, {}, **{"Accept-Language": accept})
            assert (r.status_code, message in html.unescape(r.text)) == (507, True), r.text[-800:]
            assert 'data-check="disk"' in r.text
            r = httpx.post(server.url + "/lti/launch", data=forms[lang],
                           headers={"Cookie": _cookie_header(pending[lang]), "Accept-Language": accept})
            assert (r.status_code, message in html.unescape(r.text)) == (507, True), r.text[-800:]
            assert "grader_session" not in r.headers.get("set-cookie", "")
        r = httpx.get(server.url + enter, headers={"Cookie": _cookie_header(entered), "Accept-Language": "ja"})
        assert (r.status_code, ja in r.text) == (507, True), r.text[-800:]
        assert "grader_session" not in r.headers.get("set-cookie", "")

        ballast.unlink()  # room again: the same launch, and the same entry code, go through
        r = httpx.post(server.url + "/lti/launch", data=forms["en"], headers={"Cookie": _cookie_header(pending["en"])})
        assert r.status_code == 200 and 'http-equiv="refresh"' in r.text, r.text[-800:]
        r = httpx.get(server.url + enter, headers={"Cookie": _cookie_header(entered)})
        assert r.status_code == 303 and r.headers["location"] == "/?assignment=ggsample09"
        assert "grader_session=" in r.headers.get("set-cookie", "")
        assert _lti_login(server, lms, {}).status_code == 302
    finally:
        server.stop()
        lms.stop()
