"""LTI 1.3 in process (the fast set: no GL, no `grader serve`, no browser): the tool's key file,
platform registration and `grader lti`, the store's LTI tables and score queue, and the launch's
checks against the real platform (tests/lti_platform.py, uvicorn in a thread on 127.0.0.1), hop
by hop with an HTTP client that keeps the tool's cookies as a browser would.

The full flow in Chromium, deep linking and the score reaching the platform are in test_lti.py.
"""

from __future__ import annotations

import json
import os
import re
import stat
import time
from urllib.parse import urlsplit

import httpx
import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from grader.cli import app as cli_app
from grader.service.app import create_app
from grader.service.lti.config import (
    Platform,
    add_platform,
    load_platforms,
    public_jwk,
    tool_keys,
)
from grader.service.lti.launch import JwksCache
from grader.service.lti.scores import ags_url_refusal
from grader.service.lti.tool import LtiTool
from grader.service.store import Store
from grader.settings import Settings
from tests.lti_platform import LMS, USERS
from tests.service_helpers import Listener

TOOL = "https://testserver"  # the in-process tool's address (https: its Secure cookies travel)


# --- keys, platforms, the CLI ----------------------------------------------------------------------

def test_the_tool_key_is_made_once_with_mode_0600(tmp_path):
    private, public = tool_keys(tmp_path)
    path = tmp_path / "lti" / "tool-key.pem"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and "PRIVATE KEY" in private
    os.chmod(path, 0o644)
    assert tool_keys(tmp_path) == (private, public)  # the same key, narrowed to 0600 again
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    jwk = public_jwk(public)
    assert jwk["kty"] == "RSA" and jwk["alg"] == "RS256" and jwk["use"] == "sig" and jwk["kid"]
    assert list(tmp_path.joinpath("lti").iterdir()) == [path]  # no temporary file left


def test_grader_lti_add_platform_and_show(tmp_path):
    runner = CliRunner()
    args = ["lti", "add-platform", "--issuer", "https://moodle.example.edu", "--client-id", "abc123",
            "--deployment-id", "1", "--auth-url", "https://moodle.example.edu/mod/lti/auth.php",
            "--token-url", "https://moodle.example.edu/mod/lti/token.php",
            "--jwks-url", "https://moodle.example.edu/mod/lti/certs.php", "--data", str(tmp_path)]
    r = runner.invoke(cli_app, args)
    assert r.exit_code == 0, r.output
    assert "registered https://moodle.example.edu" in r.output
    r = runner.invoke(cli_app, [*args[:6], "--deployment-id", "7", *args[8:]])  # a second deployment
    assert r.exit_code == 0 and "updated" in r.output
    (p,) = load_platforms(tmp_path)
    assert (p.issuer, p.client_id, p.deployment_ids) == ("https://moodle.example.edu", "abc123", ["1", "7"])
    assert stat.S_IMODE((tmp_path / "lti" / "tool-key.pem").stat().st_mode) == 0o600
    r = runner.invoke(cli_app, ["lti", "show", "--url", "https://grader.example.edu/", "--data", str(tmp_path)])
    assert r.exit_code == 0, r.output
    for line in ("Tool URL: https://grader.example.edu/lti/launch", "Initiate login URL: https://grader.example.edu/lti/login",
                 "Redirection URI(s): https://grader.example.edu/lti/launch",
                 "Public keyset: https://grader.example.edu/lti/jwks.json", "-----BEGIN PUBLIC KEY-----",
                 f"Key id (kid): {public_jwk(tool_keys(tmp_path)[1])['kid']}", "Registered platforms: 1"):
        assert line in r.output, line
    bad = runner.invoke(cli_app, [*args[:10], "--token-url", "token.php", *args[12:]])
    assert bad.exit_code == 2 and "--token-url must be an http(s) URL" in bad.output
    assert runner.invoke(cli_app, ["lti", "score-policy", "ggsample09", "best", "--data", str(tmp_path)]).exit_code == 0
    assert Store(tmp_path).lti_policy("ggsample09") == "best"
    assert runner.invoke(cli_app, ["lti", "score-policy", "ggsample09", "worst", "--data", str(tmp_path)]).exit_code == 2


# --- the store ------------------------------------------------------------------------------------

def test_a_launch_never_takes_over_an_account_it_did_not_create(tmp_path):
    store = Store(tmp_path)
    roster = store.upsert_user("s1001", "Roster Alice")
    store.issue_token(roster)
    a = store.lti_upsert_user("https://lms.example.edu", "sub-1", hint="s1001", name="Alice L", email="a@x", role="student")
    assert a.student_id == "s1001@lms.example.edu" and a.id != roster.id
    again = store.lti_upsert_user("https://lms.example.edu", "sub-1", hint="whatever", name="Alice Liddell", email="",
                                  role="instructor")
    assert (again.id, again.student_id, again.name, again.email, again.role) == \
        (a.id, "s1001@lms.example.edu", "Alice Liddell", "a@x", "instructor")
    other = store.lti_upsert_user("https://other.example.edu", "sub-1", hint="", name="", email="", role="student")
    assert other.id != a.id and other.student_id.startswith("lti-")
    assert store.user("s1001").name == "Roster Alice" and store.user_for_token("nope") is None


def test_the_score_queue_keeps_the_newest_score_once(tmp_path):
    store = Store(tmp_path)
    user = store.lti_upsert_user("https://lms", "u1", hint="s1", name="S", email="", role="student")
    link = store.lti_upsert_link(user, "ggsample09", iss="https://lms", client_id="c", deployment_id="d", sub="u1",
                                 resource_link_id="rl", lineitem="https://lms/li/1", scopes="score")
    assert store.lti_upsert_link(user, "ggsample09", iss="https://lms", client_id="c", deployment_id="d", sub="u1",
                                 resource_link_id="rl", lineitem="https://lms/li/2").id == link.id  # refreshed
    store.lti_queue_score(link.id, "sub-a", 40, 100, "40.0 / 100", "t1")
    (sending,) = store.lti_due_scores()
    store.lti_queue_score(link.id, "sub-b", 70, 100, "70.0 / 100", "t2")  # a newer score while the first is sent
    assert not store.lti_score_done(sending)  # the older one is not marked posted ...
    (due,) = store.lti_due_scores()
    assert (due.id, due.score_given, due.rev, due.lineitem) == (sending.id, 70, 1, "https://lms/li/2")  # ... the newer waits
    assert store.lti_score_done(due, error="HTTP 503", retry_at=time.time() + 600)
    assert store.lti_due_scores() == [] and store.lti_next_due() > time.time() + 500
    (open_,) = store.lti_open_scores("ggsample09")
    assert (open_.state, open_.attempts, open_.last_error, open_.student_id) == ("pending", 1, "HTTP 503", "s1")
    assert store.lti_due_now() == 1  # at start-up
    (due,) = store.lti_due_scores()
    assert store.lti_score_done(due, error="HTTP 404: line item gone")  # no retry_at: failed for good
    assert [p.state for p in store.lti_open_scores()] == ["failed"]
    assert store.lti_retry_failed("ggsample09") == 1
    (due,) = store.lti_due_scores()
    assert store.lti_score_done(due)
    assert store.lti_open_scores() == [] and store.lti_last_score(link.id).state == "posted"


def test_no_score_is_queued_while_the_student_has_a_submission_being_graded(tmp_path):
    """A class regrade queues a student's submissions together: under "best" the newest is
    regraded first, and queueing each finish would send its (lower) score before the best one's.
    While any of them waits, nothing is queued; the last to finish queues the one that counts."""
    from grader.engine.result import Result, Status
    from grader.service.lti.scores import ScorePoster

    store = Store(tmp_path)
    user = store.lti_upsert_user("https://lms", "u1", hint="s1", name="S", email="", role="student")
    link = store.lti_upsert_link(user, "ggsample09", iss="https://lms", client_id="c", deployment_id="d", sub="u1",
                                 resource_link_id="rl", lineitem="https://lms/li/1", scopes="score")
    store.set_lti_policy("ggsample09", "best")
    poster = ScorePoster(Settings(data_dir=tmp_path), store, conf=lambda: None)  # not started: nothing is sent

    def finish(sid, score):
        assert store.mark_running(sid) is not None
        msg = Result(assignment="ggsample09", status=Status.graded, score=score, message=f"{score:g} / 100")
        assert store.finish(sid, msg.model_dump_json(), "graded", score, 0.1)

    best = store.create_submission(user, "ggsample09", b"void main() {}").id
    newest = store.create_submission(user, "ggsample09", b"void main() { }").id
    finish(best, 90.0)
    finish(newest, 60.0)
    assert poster.queue_link(link) and store.lti_last_score(link.id).score_given == 90.0
    assert store.requeue_assignment("ggsample09") == [best, newest]  # oldest first, in one transaction
    finish(newest, 61.0)  # regraded first (say): best is still queued
    assert store.has_unfinished(user.id, "ggsample09") and not poster.queue_link(link)
    assert store.lti_last_score(link.id).score_given == 90.0  # the 61 was never queued
    finish(best, 91.0)
    assert not store.has_unfinished(user.id, "ggsample09")
    assert poster.queue_link(link) and store.lti_last_score(link.id).score_given == 91.0
    store.close()


def test_short_lived_values_are_taken_once(tmp_path):
    store = Store(tmp_path)
    assert store.kv_add("nonce-used:n", "1", 60) and not store.kv_add("nonce-used:n", "1", 60)
    store.kv_put("entry:x", "v", 60)
    assert store.kv_pop("entry:x") == "v" and store.kv_pop("entry:x") is None
    store.kv_put("gone", "v", -1)
    assert store.kv_get("gone") is None and store.kv_add("gone", "w", 60)


# --- launches against the real platform, hop by hop ----------------------------------------------

class Tool:
    """The app in process (no workers: nothing here grades) with a browser-like cookie jar."""

    def __init__(self, tmp_path, lms: LMS):
        self.settings = Settings(data_dir=tmp_path / "data")
        self.store = Store(self.settings.data_dir)
        self.app = create_app(self.settings)
        self.app.state.settings, self.app.state.store = self.settings, self.store
        self.app.state.lti = LtiTool(self.settings, self.store)  # its poster is not started
        self.lms = lms
        # the platform cannot reach this in-process tool's keyset URL: its keys are given by hand
        lms.tool_key_set = {"keys": [public_jwk(tool_keys(self.settings.data_dir)[1])]}
        add_platform(self.settings.data_dir, Platform(
            issuer=lms.url, client_id=lms.client_id, deployment_ids=[lms.deployment_id], auth_url=f"{lms.url}/auth",
            token_url=f"{lms.url}/token", jwks_url=f"{lms.url}/jwks"))

    def browser(self) -> TestClient:
        return TestClient(self.app, base_url=TOOL, follow_redirects=False)

    def launch_form(self, client: TestClient, link: str, user: str, mode: str = "") -> dict:
        """Click the activity and follow the hops up to the platform's auto-posting form."""
        r = httpx.get(self.lms.course_url(link, user, mode))  # the LMS: login initiation at the tool
        assert r.status_code in (302, 307) and r.headers["location"].startswith(f"{TOOL}/lti/login?")
        r = client.get(r.headers["location"])  # the tool: state + session cookies, on to the LMS's auth URL
        assert r.status_code == 302 and r.headers["location"].startswith(f"{self.lms.url}/auth?")
        r = httpx.get(r.headers["location"])  # the LMS: the signed id_token in a form
        assert r.status_code == 200
        fields = dict(re.findall(r'name="(id_token|state)" value="([^"]*)"', r.text))
        assert set(fields) == {"id_token", "state"}
        return fields

    def launch(self, client: TestClient, link: str, user: str, mode: str = ""):
        return client.post("/lti/launch", data=self.launch_form(client, link, user, mode))


@pytest.fixture(scope="module")
def lms():
    platform = LMS(TOOL).start()
    platform.links["rl-1"] = {"title": "Normal mapping", "custom": {"assignment": "ggsample09"}, "lineitem": "li-1"}
    yield platform
    platform.stop()


@pytest.fixture
def tool(tmp_path, lms):
    t = Tool(tmp_path, lms)
    yield t
    t.store.close()


def _check(r) -> str:
    return re.search(r'data-check="([^"]+)"', r.text).group(1)


def test_a_launch_signs_the_student_in_without_a_token(tool):
    client = tool.browser()
    r = tool.launch(client, "rl-1", "alice")
    assert r.status_code == 200 and 'http-equiv="refresh"' in r.text
    enter = re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1)
    assert r.headers["cache-control"] == "no-store"
    state_cookies = [h for h in r.headers.get_list("set-cookie") if h.startswith("lti1p3-state-")]
    assert state_cookies and all("Max-Age=0" in h for h in state_cookies)  # the used state cookie is dropped
    alice = tool.store.lti_user(tool.lms.url, USERS["alice"][0])
    assert (alice.student_id, alice.name, alice.email, alice.role) == ("s1001", "Alice Liddell", "alice@example.edu",
                                                                       "student")
    (link,) = tool.store.lti_links(alice.id, "ggsample09")
    assert link.lineitem == f"{tool.lms.url}/ags/lineitems/li-1" and "lti-ags/scope/score" in link.scopes
    r = client.get(enter)
    assert r.status_code == 303 and r.headers["location"] == "/?assignment=ggsample09"
    cookie = next(h for h in r.headers.get_list("set-cookie") if h.startswith("grader_session="))
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Secure" in cookie
    page = client.get("/?assignment=ggsample09")
    assert "Submit a shader" in page.text and 'name="token"' not in page.text and "Alice Liddell" in page.text
    assert not tool.store.has_token(alice)
    assert client.get(enter).status_code == 401  # the entry code works once
    tool.store.lti_allow_instructor(tool.lms.url, USERS["teacher"][0])  # grader lti allow-instructor
    teacher = tool.browser()
    r = tool.launch(teacher, "rl-1", "teacher")  # an allowed instructor lands on the class page
    r = teacher.get(re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1))
    assert r.headers["location"] == "/instructor?assignment=ggsample09"
    assert tool.store.lti_user(tool.lms.url, USERS["teacher"][0]).role == "instructor"


def test_an_entry_code_works_only_in_the_browser_that_launched(tool):
    """Login CSRF: the attacker's own launch code, opened by a victim's browser, signs no one in."""
    attacker = tool.browser()
    r = tool.launch(attacker, "rl-1", "mallory")
    enter = re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1)
    binding = [h for h in r.headers.get_list("set-cookie") if h.startswith("lti1p3-entry-")]
    assert len(binding) == 1 and all(x in binding[0] for x in ("HttpOnly", "Secure", "SameSite=none", "Path=/lti/"))
    sessions = tool.store._query("SELECT COUNT(*) FROM sessions")[0][0]
    victim = tool.browser()
    r = victim.get(enter)
    assert (r.status_code, _check(r)) == (403, "browser")
    assert "grader_session" not in r.headers.get("set-cookie", "") and "grader_session" not in victim.cookies
    assert tool.store._query("SELECT COUNT(*) FROM sessions")[0][0] == sessions
    assert attacker.get(enter).status_code == 401  # consumed by the refused try as well
    assert tool.store._query("SELECT COUNT(*) FROM sessions")[0][0] == sessions
    japanese = tool.browser()  # a student whose browser asks for Japanese reads what happened in it
    japanese.headers["Accept-Language"] = "ja,en;q=0.5"
    r = japanese.get(enter)
    assert (r.status_code, _check(r)) == (401, "entry")
    assert "この起動リンクはすでに使われたか、期限切れです。" in r.text and "コースからの起動が拒否されました" in r.text


def test_every_refusal_says_what_it_means_in_japanese_and_english():
    """Each check a launch can fail (every name raised in the LTI code) has a sentence for the
    student, and it is translated: a new check without one fails here."""
    import pathlib

    from grader import i18n
    from grader.service.lti import routes

    src = "".join(p.read_text() for p in pathlib.Path(routes.__file__).parent.glob("*.py"))
    names = set(re.findall(r'LaunchRefused\("([a-z-]+)"', src)) | set(re.findall(r'refused\(request, "([a-z-]+)"', src))
    names |= set(re.findall(r'_check\("([a-z-]+)"', src))
    assert names and names <= set(routes.MEANING), names - set(routes.MEANING)
    ja = i18n.translator("ja")
    assert all(ja(text) != text and ja(text) for text in routes.MEANING.values())


def test_an_instructor_launch_the_operator_did_not_allow_is_a_student(tool):
    """An Instructor of any course on the LMS (anyone can make a course) is no instructor here."""
    client = tool.browser()
    r = tool.launch(client, "rl-1", "teacher")
    r = client.get(re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1))
    assert r.status_code == 303 and r.headers["location"] == "/?assignment=ggsample09"
    teacher = tool.store.lti_user(tool.lms.url, USERS["teacher"][0])
    assert teacher.role == "student" and not teacher.is_instructor
    assert client.get("/instructor?assignment=ggsample09").status_code == 404
    assert tool.store.lti_links(teacher.id) == []  # course staff: no score of theirs goes to the gradebook
    assert tool.store.lti_allow_instructor(tool.lms.url, USERS["teacher"][0])
    assert not tool.store.lti_allow_instructor(tool.lms.url, USERS["teacher"][0])  # once
    r = tool.launch(client, "rl-1", "teacher")  # allowed: the next launch makes them an instructor
    r = client.get(re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1))
    assert r.headers["location"] == "/instructor?assignment=ggsample09"
    assert client.get("/instructor?assignment=ggsample09").status_code == 200


@pytest.mark.parametrize("mode,check,status", [
    ("forged", "signature", 401), ("audience", "audience", 403), ("expired", "exp", 401), ("future", "iat", 401),
    ("deployment", "deployment", 403), ("issuer", "issuer", 403)])
def test_each_bad_id_token_is_refused_by_its_check_and_creates_nothing(tool, mode, check, status):
    users = len(tool.store.users())
    r = tool.launch(tool.browser(), "rl-1", "mallory", mode)
    assert (r.status_code, _check(r)) == (status, check), r.text
    assert "grader_session" not in r.headers.get("set-cookie", "")
    assert len(tool.store.users()) == users and tool.store.lti_links() == []


def test_replays_and_foreign_browsers_are_refused(tool):
    client = tool.browser()
    form = tool.launch_form(client, "rl-1", "bob")
    assert client.post("/lti/launch", data=form).status_code == 200
    again = client.post("/lti/launch", data=form)  # the same id_token and state, same browser
    assert (again.status_code, _check(again)) == (401, "nonce") and "already" in again.text
    elsewhere = tool.browser().post("/lti/launch", data=form)  # another browser: no cookies at all
    assert (elsewhere.status_code, _check(elsewhere)) == (401, "state")
    # a browser that started its own login cannot use someone else's id_token: its state cookie differs
    victim = tool.browser()
    tool.launch_form(victim, "rl-1", "alice")
    stolen = victim.post("/lti/launch", data=form)
    assert (stolen.status_code, _check(stolen)) == (401, "state")
    tampered = tool.browser()
    own = tool.launch_form(tampered, "rl-1", "alice")
    head, body, sig = own["id_token"].split(".")
    claims = json.loads(_b64d(body))
    claims["sub"] = USERS["teacher"][0]  # promote oneself: the signature no longer matches
    r = tampered.post("/lti/launch", data={**own, "id_token": ".".join([head, _b64e(json.dumps(claims)), sig])})
    assert (r.status_code, _check(r)) == (401, "signature")
    assert len([u for u in tool.store.users() if u.name == "Bob Builder"]) == 1


def test_login_initiation_refuses_an_unknown_platform(tool):
    r = tool.browser().get("/lti/login", params={"iss": "https://evil.example", "login_hint": "x"})
    assert (r.status_code, _check(r)) == (403, "issuer")
    r = tool.browser().post("/lti/login", data={"iss": tool.lms.url})  # no login_hint
    assert (r.status_code, _check(r)) == (400, "login")
    r = tool.browser().post("/lti/login", data={"iss": tool.lms.url, "login_hint": "alice", "client_id": tool.lms.client_id})
    assert r.status_code == 302 and "nonce=" in r.headers["location"]  # POST works as GET does


def test_a_login_inside_a_frame_probes_for_cookies_and_else_offers_a_new_window(tool):
    start = {"iss": tool.lms.url, "login_hint": "alice", "client_id": tool.lms.client_id, "lti_message_hint": "h"}
    frame = {"Sec-Fetch-Dest": "iframe"}
    keeps = tool.browser()  # a browser that keeps third-party cookies: the login goes on in the frame
    r = keeps.get("/lti/login", params=start, headers=frame)
    assert r.status_code == 302 and "lti1p3_probe=1" in r.headers["location"] and "lti1p3-probe=1" in r.headers["set-cookie"]
    r = keeps.get(r.headers["location"], headers=frame)
    assert r.status_code == 302 and r.headers["location"].startswith(f"{tool.lms.url}/auth?")
    blocks = tool.browser()  # one that keeps none: the cookie does not come back
    r = blocks.get("/lti/login", params={**start, "lti1p3_probe": "1"}, headers=frame)
    assert r.status_code == 200 and 'target="_blank"' in r.text
    href = re.search(r'id="new-window" href="([^"]+)"', r.text).group(1).replace("&amp;", "&")
    assert "lti1p3_new_window=1" in href and "lti1p3_probe" not in href
    r = blocks.get(href)  # the new window (a top-level request): the login proper
    assert r.status_code == 302 and r.headers["location"].startswith(f"{tool.lms.url}/auth?")


def test_jwks_serves_the_tool_key(tool):
    keys = tool.browser().get("/lti/jwks.json").json()["keys"]
    assert [k["kid"] for k in keys] == [public_jwk(tool_keys(tool.settings.data_dir)[1])["kid"]]
    assert all("d" not in k for k in keys)  # public parts only


def test_scores_go_only_to_the_platforms_host(tool):
    """The platform's bearer token is sent only to https (http: loopback) URLs on its own host: a
    launch naming a line item elsewhere records no score link, and a post to one sends nothing."""
    tool.lms.links["rl-away"] = {"title": "Elsewhere", "custom": {"assignment": "ggsample09"},
                                 "lineitem": "https://evil.example/ags/lineitems/li-1"}
    try:
        r = tool.launch(tool.browser(), "rl-away", "alice")
    finally:
        del tool.lms.links["rl-away"]
    assert r.status_code == 200 and 'http-equiv="refresh"' in r.text  # the student gets in ...
    alice = tool.store.lti_user(tool.lms.url, USERS["alice"][0])
    assert tool.store.lti_links(alice.id) == []  # ... but no score goes to that URL
    here = tool.lms.url
    assert ags_url_refusal(f"{here}/ags/lineitems/li-1", f"{here}/token", here) is None
    assert ags_url_refusal("https://lms.example.edu/li/1", "https://lms.example.edu/token", "https://x.edu") is None
    assert "not an https URL" in ags_url_refusal("http://lms.example.edu/li/1", "https://lms.example.edu/token",
                                                 "https://lms.example.edu")
    assert "not on the platform's host" in ags_url_refusal("https://evil.example/li", f"{here}/token", here)
    # a link stored before (or by hand) with a foreign line item: its post is refused, nothing is sent
    link = tool.store.lti_upsert_link(alice, "ggsample09", iss=here, client_id=tool.lms.client_id,
                                      deployment_id=tool.lms.deployment_id, sub=USERS["alice"][0], resource_link_id="rl-x",
                                      lineitem="https://evil.example/ags/lineitems/li-1",
                                      scopes="https://purl.imsglobal.org/spec/lti-ags/scope/score")
    tool.store.lti_queue_score(link.id, "sub-a", 40, 100, "40.0 / 100", "2025-01-01T00:00:00.000+00:00")
    before = len(tool.lms.scores)
    (post,) = tool.store.lti_due_scores()
    tool.app.state.lti.poster._try(post)
    (row,) = tool.store.lti_open_scores("ggsample09")
    assert row.state == "failed" and "not on the platform's host" in row.last_error
    assert len(tool.lms.scores) == before


def test_a_deep_linking_choice_is_used_once(tool):
    client = tool.browser()
    r = tool.launch(client, "deep-link", "teacher")
    assert r.status_code == 200, r.text
    pick = re.search(r'name="pick" value="([^"]+)"', r.text).group(1)
    form = {"pick": pick, "assignment": "ggsample09"}
    r = client.post("/lti/deep-link", data=form, headers={"Origin": TOOL})
    assert r.status_code == 200 and 'name="JWT"' in r.text, r.text
    r = client.post("/lti/deep-link", data=form, headers={"Origin": TOOL})  # the same choice again: refused
    assert (r.status_code, _check(r)) == (401, "deep-link")


def test_an_unknown_kid_fetches_the_jwks_again_at_most_once_a_minute():
    fetched = []
    cache = JwksCache(refetch_s=60)
    fetch = lambda url: fetched.append(url) or {"keys": [{"kid": str(len(fetched))}]}  # noqa: E731
    assert cache.get("u", fetch) == ({"keys": [{"kid": "1"}]}, True)
    assert cache.get("u", fetch) == ({"keys": [{"kid": "1"}]}, False)  # cached
    assert cache.get("u", fetch, fresh=True) == ({"keys": [{"kid": "2"}]}, True)  # an unknown kid: once
    assert cache.get("u", fetch, fresh=True) == ({"keys": [{"kid": "2"}]}, False)  # again within a minute: no fetch
    assert cache.get("v", fetch, fresh=True)[1] and len(fetched) == 3  # per URL
    cache._refetched["u"] -= 61
    assert cache.get("u", fetch, fresh=True) == ({"keys": [{"kid": "4"}]}, True)  # a minute later: fetched


def _b64d(part: str) -> bytes:
    import base64

    return base64.urlsafe_b64decode(part + "=" * (-len(part) % 4))


def _b64e(text: str) -> str:
    import base64

    return base64.urlsafe_b64encode(text.encode()).rstrip(b"=").decode()


# --- malformed claims in a genuine (signed) launch -------------------------------------------------

LTI_CLAIM = "https://purl.imsglobal.org/spec/lti/claim/"
AGS_CLAIM = "https://purl.imsglobal.org/spec/lti-ags/claim/endpoint"
SCORE_SCOPE = "https://purl.imsglobal.org/spec/lti-ags/scope/score"
CLAIMS_MEANING = {"en": "The course sent a launch whose information is not in the form LTI prescribes.",
                  "ja": "コースから届いた起動の情報が、LTI の定める形になっていません。"}
MALFORMED = [  # id, link, the claims the platform signs instead of its own, the check, status
    ("resource_link-string", "rl-1", {LTI_CLAIM + "resource_link": "rl-1"}, "claims", 400),
    ("resource_link-list", "rl-1", {LTI_CLAIM + "resource_link": ["rl-1"]}, "claims", 400),
    ("resource_link-number", "rl-1", {LTI_CLAIM + "resource_link": 7}, "claims", 400),
    ("resource_link-null", "rl-1", {LTI_CLAIM + "resource_link": None}, "message", 401),
    ("resource_link-id-object", "rl-1", {LTI_CLAIM + "resource_link": {"id": {"rl": 1}}}, "claims", 400),
    ("context-string", "rl-1", {LTI_CLAIM + "context": "course-42"}, "claims", 400),
    ("context-title-list", "rl-1", {LTI_CLAIM + "context": {"id": "c", "title": ["GG"]}}, "claims", 400),
    ("roles-string", "rl-1", {LTI_CLAIM + "roles": "Learner"}, "claims", 400),
    ("roles-numbers", "rl-1", {LTI_CLAIM + "roles": [1, 2]}, "claims", 400),
    ("custom-string", "rl-1", {LTI_CLAIM + "custom": "assignment=ggsample09"}, "claims", 400),
    ("custom-assignment-list", "rl-1", {LTI_CLAIM + "custom": {"assignment": ["ggsample09"]}}, "claims", 400),
    ("ags-endpoint-string", "rl-1", {AGS_CLAIM: "https://lms.example/ags"}, "claims", 400),
    ("ags-scope-string", "rl-1", {AGS_CLAIM: {"scope": SCORE_SCOPE, "lineitem": "https://lms.example/li"}},
     "claims", 400),
    ("ags-lineitem-number", "rl-1", {AGS_CLAIM: {"scope": [SCORE_SCOPE], "lineitem": 5}}, "claims", 400),
    ("name-object", "rl-1", {"name": {"first": "Alice"}}, "claims", 400),
    ("given_name-number", "rl-1", {"given_name": 5, "name": None}, "claims", 400),
    ("email-list", "rl-1", {"email": ["alice@example.edu"]}, "claims", 400),
    ("lis-string", "rl-1", {LTI_CLAIM + "lis": "s1001"}, "claims", 400),
    ("lis-person-object", "rl-1", {LTI_CLAIM + "lis": {"person_sourcedid": {"id": "s1001"}}}, "claims", 400),
    ("ext-list", "rl-1", {LTI_CLAIM + "ext": ["alice"]}, "claims", 400),
    ("launch_presentation-string", "rl-1", {LTI_CLAIM + "launch_presentation": "window"}, "claims", 400),
    ("target_link_uri-number", "rl-1", {LTI_CLAIM + "target_link_uri": 5}, "claims", 400),
    ("deployment_id-number", "rl-1", {LTI_CLAIM + "deployment_id": 1}, "claims", 400),
    ("message_type-list", "rl-1", {LTI_CLAIM + "message_type": ["LtiResourceLinkRequest"]}, "claims", 400),
    ("sub-object", "rl-1", {"sub": {"id": "u-alice"}}, "claims", 400),
    ("nonce-number", "rl-1", {"nonce": 12345}, "nonce", 401),
    ("deep_linking_settings-string", "deep-link",
     {"https://purl.imsglobal.org/spec/lti-dl/claim/deep_linking_settings": "return here"}, "claims", 400),
]


@pytest.mark.parametrize("link,claims,check,status", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_a_signed_launch_with_a_malformed_claim_is_refused_in_the_students_language(tool, link, claims, check, status):
    """A genuine launch (the platform's own signature) whose claim has the wrong JSON type used to
    answer 500 (a resource_link string) or to go on with garbage (a name object shown as its repr).
    Each is refused by name, 400 (401 where the token does not prove who sent it), with the
    sentence for the student in Japanese and English, and nothing created."""
    users = len(tool.store.users())
    user = "teacher" if link == "deep-link" else "alice"
    for lang, accept in (("en", "en"), ("ja", "ja,en;q=0.5")):
        client = tool.browser()
        client.headers["Accept-Language"] = accept
        tool.lms.next_claims = dict(claims)
        form = tool.launch_form(client, link, user)  # the platform signs the malformed claim with its own key
        r = client.post("/lti/launch", data=form)
        assert (r.status_code, _check(r)) == (status, check), r.text[-600:]
        if check == "claims":
            assert CLAIMS_MEANING[lang] in r.text
        assert ("コースからの起動が拒否されました" in r.text) == (lang == "ja")
        assert "grader_session" not in r.headers.get("set-cookie", "")
    assert len(tool.store.users()) == users and tool.store.lti_links() == []


# --- the platform's access token goes to the platform's own origin only ---------------------------

@pytest.fixture
def listener():
    ear = Listener()
    yield ear
    ear.close()


def test_the_access_token_goes_only_to_the_platforms_own_origin(tool, listener):
    """Issue 24 #2: the guard read a line item URL with urllib.parse, requests sends it where
    urllib3 reads it. ``http://localhost:EVIL\\@localhost:LMS/...`` passed (urllib.parse: the host
    after the @) and the score post, bearer token and all, went to localhost:EVIL. Now the URL is
    read as requests sends it, compared by origin (scheme, host and port: another port on the
    platform's host is another site), and one with a backslash or user info is refused outright.
    The launch still signs the student in but records no score link, and a queued post to such a
    URL is marked failed: the listener on the other loopback port receives nothing at all."""
    lms, here = tool.lms, tool.lms.url
    evil = f"localhost:{listener.port}"
    urls = [f"http://{evil}\\@localhost:{lms.port}/ags/lineitems/li-1",  # the WHATWG backslash
            f"http://{evil}/ags/lineitems/li-1",  # the platform's host name, another port
            f"http://127.0.0.1:{listener.port}/ags/lineitems/li-1",
            f"http://{evil}#@localhost:{lms.port}/ags/lineitems/li-1",
            f"http://alice@localhost:{lms.port}/ags/lineitems/li-1"]  # user info: refused outright
    alice = None
    for i, url in enumerate(urls):
        lms.links[f"rl-away-{i}"] = {"title": "Elsewhere", "custom": {"assignment": "ggsample09"}, "lineitem": url}
        try:
            r = tool.launch(tool.browser(), f"rl-away-{i}", "alice")
        finally:
            del lms.links[f"rl-away-{i}"]
        assert r.status_code == 200 and 'http-equiv="refresh"' in r.text, url  # the student gets in ...
        alice = tool.store.lti_user(here, USERS["alice"][0])
        assert tool.store.lti_links(alice.id) == [], url  # ... but no score link goes to that URL
        assert ags_url_refusal(url, f"{here}/token", here) is not None, url
    before = len(lms.scores)
    for i, url in enumerate(urls):  # links stored before (or by hand) with those line items: nothing is sent
        link = tool.store.lti_upsert_link(alice, "ggsample09", iss=here, client_id=lms.client_id,
                                          deployment_id=lms.deployment_id, sub=USERS["alice"][0],
                                          resource_link_id=f"rl-x{i}", lineitem=url, scopes=SCORE_SCOPE)
        tool.store.lti_queue_score(link.id, f"sub-{i}", 40, 100, "40.0 / 100", "2025-01-01T00:00:00.000+00:00")
        (post,) = tool.store.lti_due_scores()
        tool.app.state.lti.poster._try(post)
        (row,) = [p for p in tool.store.lti_open_scores("ggsample09") if p.link_id == link.id]
        assert row.state == "failed" and "its access token is not sent there" in row.last_error, (url, row.last_error)
    assert listener.requests == [] and len(lms.scores) == before
    # the platform's own origin still gets its scores
    ok = tool.store.lti_upsert_link(alice, "ggsample09", iss=here, client_id=lms.client_id,
                                    deployment_id=lms.deployment_id, sub=USERS["alice"][0], resource_link_id="rl-ok",
                                    lineitem=f"{here}/ags/lineitems/li-1", scopes=SCORE_SCOPE)
    tool.store.lti_queue_score(ok.id, "sub-ok", 70, 100, "70.0 / 100", "2025-01-01T00:00:00.000+00:00")
    (post,) = tool.store.lti_due_scores()
    tool.app.state.lti.poster._try(post)
    assert tool.store.lti_last_score(ok.id).state == "posted" and lms.scores[-1]["scoreGiven"] == 70


def test_ags_urls_are_read_as_requests_sends_them():
    here, token = "https://moodle.example.edu", "https://moodle.example.edu/mod/lti/token.php"
    assert ags_url_refusal(f"{here}/mod/lti/services.php/2/lineitems/5/lineitem", token, here) is None
    assert ags_url_refusal("https://moodle.example.edu:443/li/5", token, here) is None  # the default port
    assert ags_url_refusal("https://MOODLE.example.edu/li/5", token, here) is None
    for url in ["https://evil.example\\@moodle.example.edu/li", "https://moodle.example.edu\\@evil.example/li",
                "https://moodle.example.edu/li\\5", "https://user:pw@moodle.example.edu/li",
                "https://@moodle.example.edu/li", "https://moodle.example.edu:8443/li", "https://moodle.example.edu./li",
                "https://moodle%2eexample.edu/li", "https://moodle.example.edu\t/li", "https://evil.example/li",
                "http://moodle.example.edu/li", "//moodle.example.edu/li", "moodle.example.edu/li", "https:///li", ""]:
        reason = ags_url_refusal(url, token, here)
        assert reason is not None and "its access token is not sent there" in reason, url


def test_a_redirect_in_the_platforms_answer_is_followed_only_within_its_origin():
    """A score post's redirect: requests follows one to any origin (it drops the Authorization
    header when the host or port changes, but the score and the student's LMS id still go there).
    The poster's session follows a redirect only within the origin it was sent to; to another
    origin, or to a Location that parsers read differently (a backslash), the post fails for good
    and the other listener receives nothing."""
    from grader.service.lti.scores import GuardedSession, Permanent

    foreign = Listener()
    tricks = [lambda h: f"http://127.0.0.1:{foreign.port}\\@127.0.0.1:{h.server.server_address[1]}/next",
              lambda h: f"http://127.0.0.1:{foreign.port}/next", lambda h: f"http://localhost:{foreign.port}/next"]
    platforms = [Listener(lambda h, where=where: (307, {"Location": where(h)})) for where in tricks]
    moved = Listener(lambda h: (307, {"Location": "/ags/moved"}) if h.path == "/ags" else (204, {}))
    try:
        for platform in platforms:
            with pytest.raises(Permanent, match="redirects to .* not followed"):
                GuardedSession().post(f"http://127.0.0.1:{platform.port}/ags", data="{score}",
                                      headers={"Authorization": "Bearer platform-token"})
            assert len(platform.requests) == 1
        assert foreign.requests == []
        r = GuardedSession().post(f"http://127.0.0.1:{moved.port}/ags", data="{score}",
                                  headers={"Authorization": "Bearer platform-token"})
        assert r.status_code == 204 and [q["path"] for q in moved.requests] == ["/ags", "/ags/moved"]
        assert moved.requests[1]["headers"]["Authorization"] == "Bearer platform-token"  # the same origin
        assert moved.requests[1]["body"] == b"{score}"
    finally:
        for ear in (foreign, moved, *platforms):
            ear.close()


# --- accounts keep their origin: a roster row never joins an account a launch made ---------------

def _entered(tool, client, link: str, user: str, *, enter: bool = True):
    """Launch (and enter, with the one-time code): the client holds the launched account's session."""
    r = tool.launch(client, link, user)
    code = re.search(r'href="(/lti/enter\?code=[^"]+)"', r.text).group(1)
    if enter:
        assert client.get(code).status_code == 303
    return code


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_roster_import_never_hands_an_account_a_launch_made_its_token(tool, tmp_path):
    """Issue 24 #1: an LMS user whose LMS id equals a roster student's id launches first; the
    account it makes has that student id. `grader roster import` (and `token create --student`)
    used to give that account the roster student's token: two people in one account, each seeing
    the other's submissions and grade. Now the launched account keeps its origin and moves to the
    id it would have had if the roster had come first (``id@lms-host``); the roster student is an
    account of their own; the import says so. A launch's one-time code still made before the
    import signs its own (launched) account in, not the roster one."""
    import subprocess
    import sys

    from tests.conftest import ROOT

    data = tool.settings.data_dir
    alice_lms = tool.browser()
    _entered(tool, alice_lms, "rl-1", "alice")  # the LMS's alice: person id s1001
    launched = tool.store.lti_user(tool.lms.url, USERS["alice"][0])
    assert launched.student_id == "s1001"
    bob_page = tool.browser()
    bob_code = _entered(tool, bob_page, "rl-1", "bob", enter=False)  # bob (s1002): launched, not entered yet
    bob_lms = tool.store.lti_user(tool.lms.url, USERS["bob"][0])
    mine = tool.store.create_submission(launched, "ggsample09", b"void main() { /* the LMS's alice */ }")

    roster = tmp_path / "roster.csv"
    roster.write_text("student_id,name,email\ns1001,Roster Person,roster@example.org\n", encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "grader.cli", "roster", "import", str(roster), "--data", str(data)],
                         cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    token = dict(line.split("\t") for line in run.stdout.strip().splitlines())["s1001"]
    host = urlsplit(tool.lms.url).hostname
    assert tool.store.user_for_token(token).id != launched.id, "the roster's token opens the launched account"
    created = subprocess.run([sys.executable, "-m", "grader.cli", "token", "create", "--student", "s1002", "--data",
                              str(data)], cwd=ROOT, capture_output=True, text=True)
    assert created.returncode == 0, created.stderr
    bob_token = created.stdout.strip().splitlines()[-1]
    assert f"s1002: an account made by an LMS launch had this student id; it is now s1002@{host}" in created.stderr
    assert f"s1001: an account made by an LMS launch had this student id; it is now s1001@{host}" in run.stderr

    rostered = tool.store.user_for_token(token)
    assert (rostered.student_id, rostered.name, rostered.origin) == ("s1001", "Roster Person", "roster")
    moved = tool.store.lti_user(tool.lms.url, USERS["alice"][0])
    assert rostered.id != launched.id and moved.id == launched.id and moved.origin == "lti"
    assert (moved.student_id, moved.name) == (f"s1001@{host}", "Alice Liddell") and not tool.store.has_token(moved)
    assert tool.store.user_for_token(bob_token).id != bob_lms.id
    assert tool.store.lti_user(tool.lms.url, USERS["bob"][0]).student_id == f"s1002@{host}"
    theirs = tool.store.create_submission(rostered, "ggsample09", b"void main() { /* the roster's s1001 */ }")

    api = tool.browser()
    seen = api.get("/api/v1/submissions", headers={"Authorization": f"Bearer {token}"}).json()["submissions"]
    assert [s["id"] for s in seen] == [theirs.id]  # the roster student sees only their own ...
    seen = alice_lms.get("/api/v1/submissions").json()["submissions"]
    assert [s["id"] for s in seen] == [mine.id]  # ... and the LMS's alice, signed in before, only hers
    r = bob_page.get(bob_code)  # bob's code, made before his id moved: it signs in the launched account
    assert r.status_code == 303
    assert bob_page.get("/api/v1/submissions").status_code == 200
    assert "Bob Builder" in bob_page.get("/").text
    session = next(c for c in bob_page.cookies.jar if c.name == "grader_session").value
    assert tool.store.user_for_session(session).id == bob_lms.id
    with pytest.raises(ValueError, match="made by an LMS launch"):
        tool.store.issue_token(moved)  # no token for a launched account, whoever asks
    again = _entered(tool, tool.browser(), "rl-1", "alice", enter=False)  # a later launch: the same account
    assert tool.store.lti_user(tool.lms.url, USERS["alice"][0]).id == launched.id and again


def test_the_gradebook_comment_is_in_the_course_language(tmp_path):
    """The LMS's comment is the result's summary in the course's language (GRADER_LANGUAGE or
    grader course set --language); a compile error's status in words, not its JSON name."""
    from grader.engine.result import Diagnostic, Result, Status
    from grader.service.lti.scores import comment_for

    store = Store(tmp_path)
    try:
        user = store.upsert_user("c1")
        sub = store.create_submission(user, "ggsample09", b"void main() {")
        assert store.mark_running(sub.id) is not None
        broken = Result(assignment="ggsample09", status=Status.compile_error, message="the shader does not compile",
                        diagnostics=[Diagnostic(line=3, message="syntax error")])
        assert store.finish(sub.id, broken.model_dump_json(), "compile_error", 0.0, 0.1, attempt=1)
        done = store.get(sub.id)
        assert comment_for(done) == (100.0, "compile error: the shader does not compile")
        assert comment_for(done, "ja")[1].startswith("コンパイルエラー: ")
    finally:
        store.close()


def test_the_gradebook_comment_says_what_the_shader_was_measured_to_compute(tmp_path):
    """Issue 35: a measured finding reaches the LMS's comment too, below the summary, in the
    course's language (the same sentence the result page shows)."""
    from grader.engine import findings, measure
    from grader.engine.result import Result, Status, summary_text
    from grader.service.lti.scores import comment_for

    shut = findings.finding("measured", measure._NOWHERE["color"], {"tag": "specular.region:nowhere", "value": "1"})
    store = Store(tmp_path)
    try:
        sub = store.create_submission(store.upsert_user("c2"), "ggsample09", b"// masked")
        assert store.mark_running(sub.id) is not None
        graded = Result(assignment="ggsample09", status=Status.graded, score=72.5, message=summary_text(72.5, 100, []),
                        findings=[shut])
        assert store.finish(sub.id, graded.model_dump_json(), "graded", 72.5, 0.1, attempt=1)
        done = store.get(sub.id)
        assert comment_for(done) == (100.0, "72.5 / 100\nThe highlight is masked out everywhere: the mask reads the colour "
                                            "map's alpha, which is 1 on the whole map.")
        ja = comment_for(done, "ja")[1].split("\n")
        assert len(ja) == 2 and ja[1] == shut.message_ja and ja[1] != shut.message
    finally:
        store.close()
