"""The API's status codes, in process: FastAPI's TestClient on the real app, routes, store and
dependencies, with ``app.dependency_overrides`` supplying the settings, a store on a temporary
data directory and a grading service that is never started (no route here grades, so no worker
and no GL; the client is not entered, so the lifespan that would start workers does not run).
What needs a real server (kill -9, load, a browser, request-head timeouts) stays in the
real-server tests."""

from __future__ import annotations

import csv
import io
from datetime import UTC, datetime

import pytest
from fastapi.testclient import TestClient

from grader.course import settings as course_settings
from grader.course.clock import FixedClock
from grader.service.app import create_app
from grader.service.deps import get_service, get_settings, get_store
from grader.service.dispatcher import GradingService
from grader.service.store import Store
from grader.settings import Settings
from tests.conftest import shader

SUBMIT = "/api/v1/assignments/{}/submissions"
NO_TOKEN = {"detail": "a valid token is required (Authorization: Bearer TOKEN)"}


class Api:
    def __init__(self, tmp_path):
        self.settings = Settings(data_dir=tmp_path / "data", rate_limit=3, rate_limit_total=5)
        self.store = Store(self.settings.data_dir)
        self.service = GradingService(self.settings, self.store)  # accepts and queues; nothing grades
        self.app = create_app(self.settings)
        self.app.dependency_overrides.update({get_settings: lambda: self.settings, get_store: lambda: self.store,
                                              get_service: lambda: self.service})
        self.http = TestClient(self.app)
        self.tokens = {}
        for sid, role in (("s1", "student"), ("s2", "student"), ("teacher", "instructor")):
            self.tokens[sid] = self.store.issue_token(self.store.upsert_user(sid, f"Name {sid}", role=role))

    def as_(self, who: str | None) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[who]}"} if who else {}

    def get(self, url: str, who: str | None = None, **kw):
        return self.http.get(url, headers=self.as_(who), **kw)

    def post(self, url: str, who: str | None = None, **kw):
        return self.http.post(url, headers={**self.as_(who), **kw.pop("headers", {})}, **kw)

    def submit(self, who: str, data: bytes = b"", assignment: str = "ggsample09", **kw):
        return self.post(SUBMIT.format(assignment), who, content=data or shader("starter.frag"), **kw)

    def stored(self) -> int:
        return len(self.store.for_assignment("ggsample09"))


@pytest.fixture
def api(tmp_path):
    a = Api(tmp_path)
    yield a
    a.store.close()


def test_healthz_is_200_and_readyz_503_until_workers_start(api):
    assert (api.get("/healthz").status_code, api.get("/healthz").json()) == (200, {"status": "ok"})
    r = api.get("/readyz")
    assert r.status_code == 503 and r.json() == {"ready": False, "workers": 0, "queued": 0, "detail": "workers starting"}


def test_without_a_valid_token_every_api_call_is_401(api):
    sid = api.submit("s1").json()["id"]
    calls = [("get", "/api/v1/submissions"), ("get", f"/api/v1/submissions/{sid}"),
             ("get", f"/api/v1/submissions/{sid}/images/sea-highlight/student"), ("post", SUBMIT.format("ggsample09")),
             ("get", "/api/v1/assignments/ggsample09/rate"), ("get", SUBMIT.format("ggsample09")),
             ("get", "/api/v1/assignments/ggsample09/grades.csv"), ("post", f"/api/v1/submissions/{sid}/regrade")]
    for method, url in calls:
        for headers in ({}, {"Authorization": "Bearer not-a-token"}, {"Authorization": "Basic czE6eA=="}):
            r = getattr(api.http, method)(url, headers=headers)
            assert (r.status_code, r.json()) == (401, NO_TOKEN), (method, url, headers)
            assert r.headers["www-authenticate"] == "Bearer"
    assert api.stored() == 1


def test_another_students_submission_is_404_like_one_that_does_not_exist(api):
    r = api.submit("s1", shader("reference.frag"))
    assert r.status_code == 202 and r.headers["location"] == f"/api/v1/submissions/{r.json()['id']}"
    sid = r.json()["id"]
    mine = api.get(f"/api/v1/submissions/{sid}", "s1")
    assert mine.status_code == 200 and mine.json()["state"] == "queued" and mine.json()["student_id"] == "s1"
    for url in (f"/api/v1/submissions/{sid}", "/api/v1/submissions/not-a-real-id"):
        r = api.get(url, "s2")
        assert (r.status_code, r.json()) == (404, {"detail": "no such submission"}), url
    assert api.get(f"/api/v1/submissions/{sid}/images/sea-highlight/student", "s2").status_code == 404
    assert api.get("/api/v1/submissions", "s2").json() == {"submissions": []}
    assert api.get(f"/api/v1/submissions/{sid}", "teacher").status_code == 200  # instructors see everyone's


def test_unknown_assignment_is_404(api):
    for who in ("s1", "teacher"):
        r = api.submit(who, assignment="nope")
        assert (r.status_code, r.json()) == (404, {"detail": "no assignment 'nope'"})
        assert api.get("/api/v1/assignments/nope/rate", who).status_code == 404
    for url in (SUBMIT.format("nope"), "/api/v1/assignments/nope/grades.csv"):
        assert api.get(url, "teacher").status_code == 404
    assert api.stored() == 0 and len(api.store.for_assignment("nope")) == 0


def test_a_body_over_the_limit_is_413_and_nothing_is_kept(api):
    big = b"// x\n" * 14000  # 70,000 bytes; the limit is 65,536
    r = api.submit("s1", big)
    assert (r.status_code, r.json()) == (413, {"detail": "the file is over the limit of 65,536 bytes (64 KiB)"})
    r = api.post(SUBMIT.format("ggsample09"), "s1", files={"file": ("ggsample09.frag", big)})
    assert (r.status_code, r.json()) == (413, {"detail": "the file is 70,000 bytes; the limit is 65,536 bytes (64 KiB)"})
    huge = b"// x\n" * 20000  # 100,000 bytes: over the body's cap too, and still the file's limit is named
    r = api.post(SUBMIT.format("ggsample09"), "s1", files={"file": ("ggsample09.frag", huge)})
    assert (r.status_code, r.json()) == (413, {"detail": "the file is over the limit of 65,536 bytes (64 KiB)"})
    assert api.stored() == 0 and not any((api.settings.data_dir / "sources").iterdir())


PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 400  # 102,416 bytes: over the limit, and an image


def test_an_image_is_not_a_shader_whatever_its_size(api):
    """A PNG picked instead of the shader is told that it is not a shader (422), not that it is
    too big: the first bytes say what it is, in a raw body and inside a form alike."""
    said = "this is not a shader: the file is a PNG image, not GLSL source text; upload your shader's source (the .frag file)"
    for send in ({"content": PNG}, {"files": {"file": ("render.png", PNG)}}, {"files": {"file": ("small.png", PNG[:3000])}}):
        r = api.post(SUBMIT.format("ggsample09"), "s1", **send)
        assert (r.status_code, r.json()) == (422, {"detail": said}), send.keys()
    assert api.stored() == 0


@pytest.mark.parametrize("send,detail", [
    ({"content": b"#version 410 core\x00"}, "NUL"),
    ({"content": b"\xff\xfe\x80\x81 not text \xfd"}, "not UTF-8"),
    ({"content": b"", "headers": {"Content-Type": "text/plain"}}, ""),
    ({"files": {"file": ("x.frag", bytes(range(256)) * 4)}}, ""),
    ({"files": {"other": ("x.frag", b"void main() {}")}}, "multipart upload needs a 'file' file field"),
])
def test_binary_or_empty_uploads_are_422_and_nothing_is_kept(api, send, detail):
    r = api.post(SUBMIT.format("ggsample09"), "s1", **send)
    assert r.status_code == 422, r.text
    assert detail in r.json()["detail"] and r.json()["detail"]
    assert api.stored() == 0


def test_over_the_hourly_limit_is_429_with_retry_after(api):
    """The student is told when they may submit again as a clock time in the course's zone
    (rounded up to the minute), not as seconds; Retry-After keeps the seconds."""
    api.store.clock = FixedClock(datetime(2027, 1, 15, 4, 20, 30, tzinfo=UTC))  # 13:20:30 JST
    for left in (2, 1, 0):  # rate_limit 3 per assignment
        r = api.submit("s1")
        assert r.status_code == 202 and r.headers["x-ratelimit-remaining"] == str(left)
    assert api.get("/api/v1/assignments/ggsample09/rate", "s1").json()["remaining"] == 0
    r = api.submit("s1")
    assert r.status_code == 429 and r.headers["retry-after"] == "3600"
    assert r.json()["detail"] == "limit of 3 submissions per hour reached; you can submit again from 2027-01-15 14:21 JST"
    ja = api.submit("s1", headers={"Accept-Language": "ja"}).json()["detail"]
    assert "2027-01-15 14:21 JST" in ja and "limit" not in ja
    # the total across assignments (5): two more elsewhere, then that cap answers
    assert [api.submit("s1", assignment="phong").status_code for _ in range(2)] == [202, 202]
    r = api.submit("s1", assignment="decal")
    assert r.status_code == 429 and "across all assignments" in r.json()["detail"] and int(r.headers["retry-after"]) > 3000
    assert api.submit("s2").status_code == 202  # another student has their own count
    assert all(api.submit("teacher").status_code == 202 for _ in range(6))  # instructors have no cap


def test_students_get_404_on_instructor_endpoints(api):
    sid = api.submit("s1").json()["id"]
    for method, url in (("get", SUBMIT.format("ggsample09")), ("get", "/api/v1/assignments/ggsample09/grades.csv"),
                        ("post", f"/api/v1/submissions/{sid}/regrade"), ("post", "/api/v1/assignments/ggsample09/regrade")):
        r = getattr(api, method)(url, "s1")
        assert (r.status_code, r.json()) == (404, {"detail": "not found"}), url
    page = api.http.get("/instructor", headers=api.as_("s1"))  # the page uses the same dependency
    assert page.status_code == 404
    assert api.http.get("/instructor").status_code == 401
    listed = api.get(SUBMIT.format("ggsample09"), "teacher")
    assert listed.status_code == 200 and [s["id"] for s in listed.json()["submissions"]] == [sid]
    csv = api.get("/api/v1/assignments/ggsample09/grades.csv", "teacher")
    assert csv.status_code == 200 and csv.text.startswith("\ufeffstudent_id,name,")
    assert api.post(f"/api/v1/submissions/{sid}/regrade", "teacher").status_code == 202
    assert api.http.get("/instructor", headers=api.as_("teacher")).status_code == 200


def test_an_assignment_regrade_queues_every_finished_submission_once(api):
    """After a spec or rule change an instructor regrades the class in one call: every finished
    submission is queued again, one still queued is left to its one grading, another
    assignment's are untouched, and an unknown assignment is a 404. (Nothing grades here: the
    store's own finish() stands in for the workers that would have finished them.)"""
    done = [api.submit(who).json()["id"] for who in ("s1", "s2")]
    waiting = api.submit("s1").json()["id"]
    other = api.submit("s2", assignment="phong").json()["id"]
    for sid in (*done, other):
        assert api.store.mark_running(sid) == 1
        assert api.store.finish(sid, "{}", "graded", 50.0, 0.1, attempt=1)
    r = api.post("/api/v1/assignments/ggsample09/regrade", "teacher")
    assert (r.status_code, r.json()) == (202, {"assignment": "ggsample09", "requeued": 2, "unfinished": 1})
    assert [api.store.get(s).state for s in (*done, waiting, other)] == ["queued", "queued", "queued", "done"]
    assert api.store.get(done[0]).score is None and api.store.get(other).score == 50.0
    r = api.post("/api/v1/assignments/ggsample09/regrade", "teacher")  # a double click: nothing finished to queue
    assert r.json() == {"assignment": "ggsample09", "requeued": 0, "unfinished": 3}
    r = api.post("/api/v1/assignments/nonexistent/regrade", "teacher")
    assert r.status_code == 404
    r = api.http.post("/api/v1/assignments/ggsample09/regrade")
    assert (r.status_code, r.json()) == (401, NO_TOKEN)


def test_state_changing_calls_take_a_bearer_token_not_the_page_session(api):
    """A cross-site form post carries the page's session cookie; the API has no CSRF check, so its
    POSTs refuse the cookie (the pages' own /submit has the Origin check). GETs still take it."""
    teacher = api.store.user("teacher")
    cookie = {"grader_session": api.store.create_session(teacher, 3600)}
    sid = api.submit("s1").json()["id"]
    api.http.cookies.update(cookie)
    r = api.http.post(SUBMIT.format("ggsample09"), content=shader("starter.frag"))
    assert (r.status_code, r.json()) == (401, NO_TOKEN)
    r = api.http.post(f"/api/v1/submissions/{sid}/regrade")
    assert (r.status_code, r.json()) == (401, NO_TOKEN)
    r = api.http.post("/api/v1/assignments/ggsample09/regrade")
    assert (r.status_code, r.json()) == (401, NO_TOKEN)
    assert api.http.get(f"/api/v1/submissions/{sid}").status_code == 200  # the page's reads
    assert api.post(f"/api/v1/submissions/{sid}/regrade", "teacher").status_code == 202


def test_api_errors_answer_in_the_callers_language(api):
    """``Accept-Language: ja`` gives the 4xx details in Japanese (status and headers unchanged);
    without the header they stay English, as scripts expect."""
    big = b"// x\n" * 14000
    en = api.submit("s1", big)
    ja = api.submit("s1", big, headers={"Accept-Language": "ja"})
    assert en.status_code == ja.status_code == 413
    assert en.json()["detail"] == "the file is over the limit of 65,536 bytes (64 KiB)"
    assert ja.json()["detail"] != en.json()["detail"] and "65,536" in ja.json()["detail"]
    assert any("\u3040" <= ch <= "\u30ff" or "\u4e00" <= ch <= "\u9fff" for ch in ja.json()["detail"])
    unknown = api.submit("s1", assignment="nope", headers={"Accept-Language": "ja"})
    assert unknown.status_code == 404 and "nope" in unknown.json()["detail"]
    assert unknown.json()["detail"] != "no assignment 'nope'"


def test_an_assignment_whose_spec_does_not_load_refuses_uploads_and_keeps_grades(api, tmp_path, monkeypatch):
    """After a typo in an assignment.toml (and a restart), uploads to it are refused with 503
    and Retry-After, in the caller's language, nothing stored and no submission counted; a
    single regrade answers 422 like the class regrade and keeps the stored result (it used to
    answer 202, wipe the result and retry for ever). Other assignments are unaffected."""
    import shutil

    from grader.engine import assignment

    sid = api.submit("s1").json()["id"]
    assert api.store.mark_running(sid) == 1 and api.store.finish(sid, "{}", "graded", 77.0, 0.1, attempt=1)
    root = tmp_path / "override"
    shutil.copytree(assignment.load("ggsample09").folder, root / "ggsample09")
    spec = root / "ggsample09" / "assignment.toml"
    spec.write_text(spec.read_text().replace("[assignment]", "[assignment\n", 1))
    monkeypatch.setenv("GRADER_ASSIGNMENTS", str(root))
    before = api.stored()
    r = api.submit("s2")
    assert r.status_code == 503 and r.headers["Retry-After"] == "300"
    assert r.json() == {"detail": "ggsample09 cannot be graded right now: its specification has an error that the "
                                  "instructor must fix; your file was not accepted, try again later"}
    r = api.submit("s2", headers={"Accept-Language": "ja"})
    assert r.status_code == 503 and r.json()["detail"].startswith("ggsample09 は")
    assert api.stored() == before
    assert api.get("/api/v1/assignments/ggsample09/rate", "s2").json()["remaining"] == 3  # no upload counted
    r = api.post(f"/api/v1/submissions/{sid}/regrade", "teacher")
    assert r.status_code == 422 and r.json()["detail"].startswith("ggsample09 does not load, nothing was regraded: ")
    assert str(spec) in r.json()["detail"]
    kept = api.store.get(sid)
    assert (kept.state, kept.score) == ("done", 77.0)
    r = api.post("/api/v1/assignments/ggsample09/regrade", "teacher")
    assert r.status_code == 422 and api.store.get(sid).score == 77.0
    assert api.submit("s2", assignment="phong").status_code == 202
    listed = [a["name"] for a in api.get("/api/v1/assignments", "s2").json()["assignments"]]
    assert "ggsample09" not in listed and "phong" in listed  # the list leaves the broken one out, no 500
    monkeypatch.delenv("GRADER_ASSIGNMENTS")
    assert api.submit("s2").status_code == 202  # mended: accepted again


def test_pages_cannot_be_framed_outside_lti_and_nothing_personal_is_cached(api):
    """Every page outside /lti/ refuses framing (X-Frame-Options and CSP frame-ancestors, both,
    for old and new browsers); /lti/ may be framed by this site and the registered LMS only
    (Moodle's embedded launch); every personal answer (pages, API, pictures, CSV) is no-store,
    and what is the same for everyone (the tool's public key, the probes) keeps its own."""
    from grader.service.lti.config import Platform, add_platform
    from grader.service.lti.tool import LtiTool

    api.app.state.settings, api.app.state.lti = api.settings, LtiTool(api.settings, api.store)  # never started
    add_platform(api.settings.data_dir, Platform(issuer="https://moodle.example.edu", client_id="c1",
                                                 auth_url="https://moodle.example.edu/mod/lti/auth.php",
                                                 token_url="https://auth.example.edu:8443/token.php",
                                                 jwks_url="https://moodle.example.edu/mod/lti/certs.php",
                                                 deployment_ids=["1"]))
    student = api.store.user("s1")
    api.http.cookies.update({"grader_session": api.store.create_session(student, 3600)})
    sid = api.submit("s1").json()["id"]
    for url in ("/", f"/s/{sid}", "/api/v1/submissions", f"/api/v1/submissions/{sid}", "/login-not-a-page"):
        r = api.http.get(url)
        assert (r.headers["x-frame-options"], r.headers["content-security-policy"]) == ("DENY", "frame-ancestors 'none'"), url
        assert r.headers["cache-control"] == "no-store", url
    csv = api.get("/api/v1/assignments/ggsample09/grades.csv", "teacher")
    assert csv.status_code == 200 and csv.headers["cache-control"] == "no-store"
    lti = api.http.get("/lti/login", params={"iss": "https://unknown.example"})
    assert "x-frame-options" not in lti.headers
    assert lti.headers["content-security-policy"] == ("frame-ancestors 'self' https://moodle.example.edu "
                                                      "https://auth.example.edu:8443")
    keys = api.http.get("/lti/jwks.json")
    assert keys.status_code == 200 and keys.headers.get("cache-control") != "no-store"
    assert api.http.get("/healthz").headers.get("cache-control") is None


def test_grades_csv_refuses_to_mix_texture_sets_and_says_how_many(api):
    """Grades of one assignment graded with two texture sets (the course's textures were set
    between them) are not one class's grades: grades.csv answers 409 with the count of each set,
    in the caller's language, until the class is graded again or the instructor asks for
    ``allow_mixed``. (The store's own finish() stands in for the workers.)"""
    from grader.engine.result import Result, Status

    for who, assets, textures, score in (("s1", "builtin", "44ea1d03356be5c5", 30.34),
                                         ("s2", "course", "70db5538a749026f", 25.67)):
        sid = api.submit(who).json()["id"]
        assert api.store.mark_running(sid) == 1
        result = Result(assignment="ggsample09", status=Status.graded, score=score, assets=assets, textures=textures)
        assert api.store.finish(sid, result.model_dump_json(), "graded", score, 0.1, attempt=1)
    url = "/api/v1/assignments/ggsample09/grades.csv"
    refused = api.get(url, "teacher")
    assert refused.status_code == 409
    assert "1 builtin 44ea1d03356be5c5" in refused.json()["detail"] and "1 course 70db5538a749026f" in refused.json()["detail"]
    ja = api.http.get(url, headers={**api.as_("teacher"), "Accept-Language": "ja"})
    assert "テクスチャ" in ja.json()["detail"] and "1 course 70db5538a749026f" in ja.json()["detail"]
    allowed = api.get(url + "?allow_mixed=true", "teacher")
    assert allowed.status_code == 200 and "30.34" in allowed.text and "25.67" in allowed.text


def test_grades_csv_has_every_roster_student_and_times_in_the_course_zone(api):
    """Issue 33: submitted_at in the course's zone with its offset, as every page shows times;
    a roster student with no submission has a row (empty score, status in words)."""
    api.store.clock = FixedClock(datetime(2027, 1, 15, 15, 0, 34, tzinfo=UTC))  # 2027-01-16 00:00:34 in Tokyo
    api.submit("s1")
    got = {r["student_id"]: r for r in csv.DictReader(io.StringIO(
        api.get("/api/v1/assignments/ggsample09/grades.csv", "teacher").text.lstrip("\ufeff")))}
    assert set(got) == {"s1", "s2"}
    assert got["s1"]["submitted_at"] == "2027-01-16T00:00:34+09:00"
    assert (got["s2"]["name"], got["s2"]["score"], got["s2"]["status"], got["s2"]["submitted_at"],
            got["s2"]["submissions"]) == ("Name s2", "", "no submission", "", "0")
    course_settings.save(api.settings.data_dir, language="ja")  # grader course set --language ja
    ja = api.get("/api/v1/assignments/ggsample09/grades.csv", "teacher").text
    assert "s2,Name s2,ggsample09,,100,提出なし," in ja
