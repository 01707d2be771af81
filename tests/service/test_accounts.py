"""Accounts keep their data: roster re-import, token rotation, page sessions, CSRF.

The CLI runs as a user runs it (a subprocess on a real data directory); the page runs on a real
`grader serve` on loopback, with real SQLite read back to check what the server kept.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from http.cookies import SimpleCookie

import httpx
import pytest

from grader.service.store import Store
from tests.conftest import ROOT
from tests.service_helpers import LiveApp, cli, new_token, roster

COOKIE = "grader_session"


def grader(*args: str, data) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "grader.cli", *args, "--data", str(data)], cwd=ROOT,
                          capture_output=True, text=True)


def tokens_of(stdout: str) -> dict[str, str]:
    return dict(line.split("\t") for line in stdout.strip().splitlines())


def write_roster(path, rows: list[tuple[str, str, str]]):
    path.write_text("student_id,name,email\n" + "".join(f"{s},{n},{e}\n" for s, n, e in rows), encoding="utf-8")
    return path


# --- roster and tokens ----------------------------------------------------------------------------


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_reimport_issues_tokens_only_for_new_students_and_keeps_everyone_elses(tmp_path):
    """Adding one late student to the roster file and importing it again must not lock the rest
    of the class out: only the new student gets (and is printed) a token. A row with an empty
    name or email keeps what was stored; a non-empty one updates it."""
    data = tmp_path / "data"
    first = tokens_of(cli("roster", "import", str(write_roster(tmp_path / "r1.csv", [
        ("s1", "Alice Smith", "alice@example.org"), ("s2", "Bob Jones", "bob@example.org")])), data=data))
    assert sorted(first) == ["s1", "s2"]
    again = cli("roster", "import", str(write_roster(tmp_path / "r2.csv", [
        ("s1", "", ""), ("s2", "Robert Jones", ""), ("s3", "Carol King", "carol@example.org")])), data=data)
    assert again.count("\n") == 1 and again.startswith("s3\t")
    late = tokens_of(again)["s3"]
    store = Store(data)
    try:
        assert [store.user_for_token(first[s]).student_id for s in ("s1", "s2")] == ["s1", "s2"]
        assert store.user_for_token(late).student_id == "s3"
        people = {u.student_id: (u.name, u.email) for u in store.users()}
        assert people == {"s1": ("Alice Smith", "alice@example.org"), "s2": ("Robert Jones", "bob@example.org"),
                          "s3": ("Carol King", "carol@example.org")}
    finally:
        store.close()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_rotate_replaces_the_token_of_every_row_in_the_file_and_no_other(tmp_path):
    """`--rotate` is the explicit way to reissue: every row in the file gets a new token and its
    old one stops working; a student who is not in the file keeps theirs."""
    data = tmp_path / "data"
    roster = write_roster(tmp_path / "r.csv", [("s1", "Alice Smith", ""), ("s2", "Bob Jones", "")])
    old = tokens_of(cli("roster", "import", str(roster), data=data))
    outsider = new_token("--student", "s9", data=data)
    new = tokens_of(cli("roster", "import", str(roster), "--rotate", data=data))
    assert sorted(new) == ["s1", "s2"] and set(new.values()).isdisjoint(old.values())
    store = Store(data)
    try:
        assert [store.user_for_token(t) for t in old.values()] == [None, None]
        assert [store.user_for_token(new[s]).student_id for s in ("s1", "s2")] == ["s1", "s2"]
        assert store.user_for_token(outsider).student_id == "s9"
    finally:
        store.close()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_token_create_keeps_name_and_email_and_rotates_only_when_asked(tmp_path):
    """`grader token create --student ID` used to blank the student's name and email and
    silently revoke their token. Now it keeps the stored name and email, refuses to replace an
    existing token without --rotate, and with --rotate ends the old token and its page sessions."""
    data = tmp_path / "data"
    old = tokens_of(cli("roster", "import", str(write_roster(tmp_path / "r.csv", [
        ("s1", "Alice Smith", "alice@example.org")])), data=data))["s1"]
    refused = grader("token", "create", "--student", "s1", data=data)
    assert refused.returncode == 2 and refused.stdout == ""
    assert "s1 already has a token; --rotate replaces it (the old one stops working)" in refused.stderr
    store = Store(data)
    try:
        assert store.user_for_token(old).student_id == "s1"
        session = store.create_session(store.user_for_token(old), 3600)
        rotated = grader("token", "create", "--student", "s1", "--rotate", data=data)
        assert rotated.returncode == 0, rotated.stderr
        new = rotated.stdout.strip().splitlines()[-1]
        assert store.user_for_token(old) is None and store.user_for_session(session) is None
        user = store.user_for_token(new)
        assert (user.student_id, user.name, user.email, user.role) == ("s1", "Alice Smith", "alice@example.org", "student")
    finally:
        store.close()


# --- page sessions ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("accounts")
    tokens = roster(data, [(f"p{i}", f"Page Student {i}", "") for i in range(4)])
    server = LiveApp(data, pool).start()
    yield server, tokens
    server.stop()


def browser_like(server: LiveApp, **kw) -> httpx.Client:
    return httpx.Client(base_url=server.url, follow_redirects=False, timeout=60, **kw)


def login(server: LiveApp, token: str, **headers: str) -> httpx.Response:
    with browser_like(server) as c:
        return c.post("/login", data={"token": token}, headers=headers)


def session_cookie(r: httpx.Response):
    cookie = SimpleCookie()
    cookie.load(r.headers["set-cookie"])
    return cookie[COOKIE]


def sessions_of(server: LiveApp, student_id: str) -> list[tuple[float, float]]:
    with sqlite3.connect(server.data / "grader.db") as db:
        return db.execute("SELECT x.created_at, x.expires_at FROM sessions x JOIN users u ON u.id = x.user_id "
                          "WHERE u.student_id = ?", (student_id,)).fetchall()


@pytest.mark.server
def test_login_cookie_holds_a_session_id_not_the_token(site):
    """The cookie must not be the token itself: a session id, stored only as a hash, that the
    server can revoke. HttpOnly and SameSite=Strict stay; Secure only over HTTPS."""
    server, tokens = site
    r = login(server, tokens["p0"])
    assert r.status_code == 303 and r.headers["location"] == "/"
    morsel = session_cookie(r)
    assert morsel.value != tokens["p0"] and len(morsel.value) == 43
    assert (morsel["httponly"], morsel["samesite"], morsel["secure"], morsel["path"], morsel["max-age"]) == \
        (True, "strict", "", "/", "2592000")
    assert morsel.value.encode() not in (server.data / "grader.db").read_bytes()
    [(created, expires)] = sessions_of(server, "p0")
    assert round(expires - created) == 30 * 24 * 3600
    with browser_like(server, cookies={COOKIE: morsel.value}) as c:
        assert c.get("/api/v1/submissions").json() == {"submissions": []}
        assert "Submit a shader" in c.get("/").text
    with browser_like(server, cookies={COOKIE: tokens["p0"]}) as c:  # the token is no cookie
        assert c.get("/api/v1/submissions").status_code == 401


@pytest.mark.server
def test_logout_revokes_the_session_so_a_copied_cookie_stops_working(site):
    """Logging out on a shared lab PC must end that session on the server: a copy of the cookie
    taken before is refused afterwards. The student's API token is unaffected."""
    server, tokens = site
    value = session_cookie(login(server, tokens["p1"])).value
    with browser_like(server, cookies={COOKIE: value}) as copy:
        assert copy.get("/api/v1/submissions").status_code == 200
        with browser_like(server, cookies={COOKIE: value}) as c:
            r = c.post("/logout")
        assert r.status_code == 303 and r.headers["location"] == "/"
        gone = session_cookie(r)
        assert gone.value == "" and gone["max-age"] == "0"
        assert sessions_of(server, "p1") == []
        assert copy.get("/api/v1/submissions").status_code == 401
        assert 'action="/login"' in copy.get("/").text
    with server.client(tokens["p1"]) as api:
        assert api.get("/api/v1/submissions").status_code == 200


@pytest.mark.server
def test_cookie_is_secure_behind_an_https_proxy(site):
    """Behind a TLS-terminating proxy on this host (uvicorn trusts X-Forwarded-Proto from
    127.0.0.1), the request's scheme is https and the cookie gets Secure."""
    server, tokens = site
    r = login(server, tokens["p2"], **{"X-Forwarded-Proto": "https"})
    assert r.status_code == 303
    assert session_cookie(r)["secure"] is True


@pytest.mark.server
def test_forms_posted_from_another_site_are_refused(site):
    """Login CSRF: a foreign page could log a victim in as the attacker (and then read what the
    victim submits). Every page form checks Origin, else Referer, against the server's own
    origin; a request with neither (curl, a script) carries no victim's cookie and passes."""
    server, tokens = site
    token = tokens["p3"]
    before = len(sessions_of(server, "p3"))
    for headers, shown in [({"Origin": "http://evil.example"}, "the Origin 'http://evil.example'"),
                           ({"Origin": "null"}, "the Origin 'null'"),
                           ({"Origin": f"http://127.0.0.1:{server.port + 1}"}, f"the Origin 'http://127.0.0.1:{server.port + 1}'"),
                           ({"Referer": "http://evil.example/form.html"}, "the Referer 'http://evil.example/form.html'")]:
        r = login(server, token, **headers)
        assert r.status_code == 403, headers
        assert r.json() == {"detail": f"cross-site form refused: {shown} is not this site ({server.url}); "
                                      f"open {server.url}/ and submit the form there"}
        assert "set-cookie" not in r.headers
    assert len(sessions_of(server, "p3")) == before
    assert login(server, token, Origin=server.url).status_code == 303
    assert login(server, token, Referer=server.url + "/").status_code == 303
    value = session_cookie(login(server, token)).value  # neither header: not a browser's form
    with browser_like(server, cookies={COOKIE: value}) as c:
        r = c.post("/submit", data={"assignment": "ggsample09", "source": "void main() {}"},
                   files={"file": ("", b"")}, headers={"Origin": "http://evil.example"})
        assert r.status_code == 403
        assert c.post("/logout", headers={"Origin": "http://evil.example"}).status_code == 403
        assert c.get("/api/v1/submissions").json() == {"submissions": []}  # nothing stored, still logged in


# --- accounts keep their origin ---------------------------------------------------------------------

OLD_ACCOUNTS = """
CREATE TABLE users (id INTEGER PRIMARY KEY, student_id TEXT NOT NULL UNIQUE, name TEXT NOT NULL DEFAULT '',
    email TEXT NOT NULL DEFAULT '', role TEXT NOT NULL CHECK (role IN ('student', 'instructor')),
    created_at REAL NOT NULL);
CREATE TABLE tokens (token_hash TEXT PRIMARY KEY, user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL);
CREATE TABLE lti_users (iss TEXT NOT NULL, sub TEXT NOT NULL, user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL, PRIMARY KEY (iss, sub));
INSERT INTO users VALUES (1, 's7', 'Launched Lee', 'lee@lms.example.edu', 'student', 0);
INSERT INTO lti_users VALUES ('https://lms.example.edu', 'sub-7', 1, 0);
INSERT INTO users VALUES (2, 'r1', 'Roster Ray', '', 'student', 0);
"""


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_data_directory_from_before_keeps_its_launched_accounts_apart_from_the_roster(tmp_path):
    """Issue 24 #1 on an existing data directory: its users table has no origin column; an account
    an LMS launch made there (it has an lti_users row) is known as one after the upgrade, so
    importing a roster row with its student id makes the roster student an account of their own
    (the launched one moves to ``id@lms-host``) instead of handing the launched one a token."""
    data = tmp_path / "data"
    data.mkdir()
    with sqlite3.connect(data / "grader.db") as db:
        db.executescript(OLD_ACCOUNTS)
    roster = write_roster(tmp_path / "r.csv", [("s7", "Roster Seven", "seven@example.org"), ("r1", "", "")])
    run = grader("roster", "import", str(roster), data=data)
    assert run.returncode == 0, run.stderr
    tokens = tokens_of(run.stdout)
    assert sorted(tokens) == ["r1", "s7"]
    store = Store(data)
    try:
        seven = store.user_for_token(tokens["s7"])
        assert seven.id != 1, "the roster's s7 was given the launched account"
        assert (seven.student_id, seven.name, seven.origin) == ("s7", "Roster Seven", "roster")
        launched = store.lti_user("https://lms.example.edu", "sub-7")
        assert (launched.id, launched.student_id, launched.name, launched.origin) == \
            (1, "s7@lms.example.edu", "Launched Lee", "lti")
        assert not store.has_token(launched)
        assert store.user_for_token(tokens["r1"]).id == 2  # a roster account from before stays itself
        assert store.user("r1").origin == "roster"
    finally:
        store.close()
    assert "s7: an account made by an LMS launch had this student id; it is now s7@lms.example.edu" in run.stderr
    again = grader("token", "create", "--student", "s7@lms.example.edu", data=data)  # a token for the moved id
    assert again.returncode == 0, again.stderr  # ... is a roster account of its own again
    store = Store(data)
    try:
        new = store.user_for_token(again.stdout.strip().splitlines()[-1])
        assert new.id not in (1, seven.id) and new.origin == "roster" and new.student_id == "s7@lms.example.edu"
        assert store.lti_user("https://lms.example.edu", "sub-7").student_id.startswith("lti-")
    finally:
        store.close()
