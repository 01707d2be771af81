"""The grading service over HTTP: a real uvicorn server on loopback, real workers, real SQLite."""

from __future__ import annotations

import io
import sqlite3

import pytest
from PIL import Image

from grader.sandbox import PoolConfig, WorkerPool
from tests.conftest import ENDLESS, shader, variant
from tests.service_helpers import LiveApp, Server, instructor_token, new_token, roster, wait_done

SUBMIT = "/api/v1/assignments/ggsample09/submissions"


@pytest.fixture(scope="module")
def env(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("data")
    tokens = roster(data, 6)
    teacher = instructor_token(data)
    server = LiveApp(data, pool, GRADER_RATE_LIMIT="4").start()
    yield server, tokens, teacher
    server.stop()


@pytest.mark.server
def test_roster_tokens_are_one_per_student_and_hashed(env):
    server, tokens, teacher = env
    assert len(tokens) == 6 and len(set(tokens.values())) == 6
    db = (server.data / "grader.db").read_bytes()
    for t in [*tokens.values(), teacher]:
        assert t.encode() not in db


@pytest.mark.server
def test_upload_multipart_wait_returns_the_result(env):
    server, tokens, _ = env
    with server.client(tokens["s0"]) as c:
        r = c.post(SUBMIT + "?wait=true", files={"file": ("ggsample09.frag", shader("reference.frag"))})
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["id"] and body["state"] == "done" and body["score"] == 100
        res = body["result"]
        assert res["status"] == "graded" and res["assets"] == "builtin" and res["score"] == res["max_score"]
        hidden = [c_ for c_ in res["cases"] if not c_["visible"]]
        assert hidden and all(h["ssim"] is None for h in hidden)
        assert r.headers["location"].endswith(body["id"])
        # a visible case has JPEG renders and a PNG difference map; a hidden case has no pictures
        case = next(c_["name"] for c_ in res["cases"] if c_["visible"])
        for kind, magic, media in (("student", b"\xff\xd8\xff", "image/jpeg"), ("reference", b"\xff\xd8\xff", "image/jpeg"),
                                   ("diff", b"\x89PNG", "image/png")):
            img = c.get(body["images"][case][kind])
            assert img.status_code == 200 and img.content.startswith(magic)
            assert img.headers["content-type"] == media
            assert Image.open(io.BytesIO(img.content)).size == (400, 400)
        assert c.get(f"/api/v1/submissions/{body['id']}/images/{hidden[0]['name']}/student").status_code == 404


@pytest.mark.server
def test_raw_body_answers_202_then_grades(env):
    server, tokens, _ = env
    with server.client(tokens["s1"]) as c:
        r = c.post(SUBMIT, content=variant("vec3 nl = normalize(l);", "vec3 nl = normalize(l)"))
        assert r.status_code == 202 and r.json()["id"]
        body = wait_done(c, r.json()["id"])
        assert body["status"] == "compile_error"
        assert body["result"]["diagnostics"][0]["line"] == 30
        assert "missing ';'" in body["result"]["diagnostics"][0]["message"]


@pytest.mark.server
def test_hostile_shader_gets_timeout_and_service_keeps_going(env):
    server, tokens, _ = env
    loop = ENDLESS
    with server.client(tokens["s2"]) as c:
        r = c.post(SUBMIT + "?wait=true", content=loop)
        assert r.status_code == 200 and r.json()["status"] == "timeout"
        r = c.post(SUBMIT + "?wait=true", content=shader("starter.frag"))
        assert r.json()["status"] == "graded" and r.json()["score"] <= 5


@pytest.mark.server
def test_students_are_isolated_and_instructor_sees_all(env):
    server, tokens, teacher = env
    with server.client(tokens["s5"]) as a, server.client(tokens["s0"]) as b, server.client(teacher) as t, server.client() as anon:
        sid = a.post(SUBMIT + "?wait=true", content=shader("calibration/bad/b02_no_remap.frag")).json()["id"]
        assert b.get(f"/api/v1/submissions/{sid}").status_code == 404
        assert b.get(f"/api/v1/submissions/{sid}/images/front/student").status_code == 404
        assert sid not in [s["id"] for s in b.get("/api/v1/submissions").json()["submissions"]]
        assert b.get("/api/v1/assignments/ggsample09/submissions").status_code == 404
        assert b.get("/api/v1/assignments/ggsample09/grades.csv").status_code == 404
        assert b.post(f"/api/v1/submissions/{sid}/regrade").status_code == 404
        assert anon.get(f"/api/v1/submissions/{sid}").status_code == 401
        assert b.get("/api/v1/submissions/not-a-real-id").status_code == 404
        # the instructor sees everything, with hidden cases in full
        full = t.get(f"/api/v1/submissions/{sid}").json()
        assert all(c_["ssim"] is not None for c_ in full["result"]["cases"])
        csv_text = t.get("/api/v1/assignments/ggsample09/grades.csv").text
        assert "s5,Student 5,ggsample09," in csv_text and sid in csv_text
        assert sid in [s["id"] for s in t.get("/api/v1/assignments/ggsample09/submissions").json()["submissions"]]
        r = t.post(f"/api/v1/submissions/{sid}/regrade")
        assert r.status_code == 202
        assert wait_done(t, sid)["score"] == full["score"]


@pytest.mark.server
def test_probes_and_openapi(env):
    server, _, _ = env
    with server.client() as c:
        assert c.get("/healthz").json() == {"status": "ok"}
        ready = c.get("/readyz").json()
        assert ready["ready"] and ready["workers"] == 2
        paths = c.get("/openapi.json").json()["paths"]
        assert "/api/v1/assignments/{assignment}/submissions" in paths and "/api/v1/submissions/{sid}" in paths


@pytest.mark.server
def test_kill_9_mid_grading_loses_nothing(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    token = new_token("--student", "k1", data=data)
    server = Server(data).start()
    slow = ENDLESS
    payloads = [slow, shader("reference.frag"), shader("starter.frag"), slow,
                shader("calibration/bad/b05_flipped_y.frag"), shader("calibration/good/g03_helper.frag")]
    with server.client(token) as c:
        ids = [c.post(SUBMIT, content=p).json()["id"] for p in payloads]
    server.kill9()  # mid-grading: the endless loops hold both workers for 3 s
    server = Server(data).start()
    try:
        with server.client(token) as c:
            done = [wait_done(c, sid) for sid in ids]
            listed = c.get("/api/v1/submissions").json()["submissions"]
    finally:
        server.stop()
    assert [d["status"] for d in done] == ["timeout", "graded", "graded", "timeout", "graded", "graded"]
    assert done[1]["score"] == 100 and done[5]["score"] == 100
    assert sorted(s["id"] for s in listed) == sorted(ids)
    # each with the score it gets alone, and graded once: only what the kill interrupted on the
    # two workers was started a second time
    with WorkerPool(PoolConfig(workers=2, timeout_s=3.0)) as pool:  # a fresh pool, nothing else on it (two at a time)
        graded = dict(pool.grade_many(enumerate(payloads)))
        alone = [(r.status.value, r.score) for r in (graded[i].result for i in range(len(payloads)))]
    assert [(d["status"], d["score"]) for d in done] == alone
    db = sqlite3.connect(f"file:{data / 'grader.db'}?mode=ro", uri=True)
    attempts = dict(db.execute("SELECT id, attempts FROM submissions").fetchall())
    db.close()
    assert all(attempts[sid] in (1, 2) for sid in ids) and sum(attempts[sid] - 1 for sid in ids) <= 2


@pytest.mark.egl
def test_pictures_are_stored_once_however_many_submissions_show_them(pool, tmp_path):
    """Real grading pictures through the real store: the reference's pictures, and a perfect
    render (byte-identical to the reference's), are one file on disk, hard-linked."""
    from grader.service.store import Store

    store = Store(tmp_path / "data")
    user = store.upsert_user("pics")
    ids = []
    for data in (shader("reference.frag"), shader("calibration/bad/b05_flipped_y.frag")):
        out = pool.grade(data, images=True, image_format="jpeg")
        sub = store.create_submission(user, "ggsample09", data)
        store.finish(sub.id, out.result.model_dump_json(), out.result.status.value, out.result.score,
                     out.result.elapsed_s, out.images)
        ids.append(sub.id)
    case = "sea-highlight"
    ref_a, ref_b = (store.image_path(i, case, "reference") for i in ids)
    assert ref_a.read_bytes() == ref_b.read_bytes() and ref_a.stat().st_ino == ref_b.stat().st_ino
    perfect, flawed = (store.image_path(i, case, "student") for i in ids)
    assert perfect.stat().st_ino == ref_a.stat().st_ino  # the perfect render is the reference picture
    assert flawed.stat().st_ino != ref_a.stat().st_ino
    assert store.image_path(ids[1], case, "diff").suffix == ".png"
    store.close()
