"""LTI 1.3 end to end: a real platform (lti1p3platform, tests/lti_platform.py) on loopback with keys
of its own, a real `grader serve`, and Debian's Chromium between them. Nothing of the JWT layer is
mocked: the platform signs, the tool (pylti1p3) verifies, and the other way round for deep
linking and the AGS token grant.

The flow: the instructor picks the assignment by deep linking; a student clicks the activity
(login initiation -> the platform's authentication response -> launch), lands signed in on the
assignment's page, uploads a shader there, it is graded, and the score arrives at the
platform's AGS endpoint. Then what must be refused (a forged signature, another audience, an
expired token, an unregistered deployment or issuer, a replayed nonce, a launch from another
browser), each a 401/403 page naming the check, with nothing created; an activity embedded in the
LMS's frame; the score queue across a restart while the gradebook is down; and a key rotation.
"""

from __future__ import annotations

import time
from datetime import datetime

import pytest

from grader.engine.result import Result
from grader.service.store import Store
from tests.conftest import SHADERS
from tests.lti_platform import LMS, USERS
from tests.service_helpers import Listener, LiveApp, cli

pytestmark = [pytest.mark.browser, pytest.mark.server]


@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("lti")
    # a failed post waits 10 minutes for its next try: only the restart below sends it sooner
    server = LiveApp(data, pool, GRADER_LTI_RETRY="600")
    lms = LMS(server.url).start()
    cli("lti", "add-platform", *lms.tool_args(), data=data)
    # an LTI Instructor is an instructor here only when allowed (docs/LTI.md)
    cli("lti", "allow-instructor", "--issuer", lms.url, "--sub", USERS["teacher"][0], data=data)
    server.start()
    yield server, lms, data
    server.stop()
    lms.stop()


def wait_for(predicate, timeout: float = 30.0, what: str = "it"):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"{what} did not happen within {timeout:g} s")


def store_of(data) -> Store:
    return Store(data)  # the server's data directory, read beside it (SQLite WAL)


def launched(browser, lms: LMS, link: str, user: str, mode: str = "", **context_options):
    """A fresh browser (its own cookies) clicks the activity; returns (context, page, the launch's answer)."""
    context = browser.new_context(**context_options)
    page = context.new_page()
    with page.expect_response(lambda r: r.url.endswith("/lti/launch") and r.request.method == "POST") as launch:
        page.goto(lms.course_url(link, user, mode))
    page.wait_for_load_state()
    return context, page, launch.value


def deep_linked(browser, site) -> str:
    """The instructor adds the activity by deep linking (once per module); its resource link id."""
    server, lms, _ = site
    if lms.links:
        return next(iter(lms.links))
    context, page, launch = launched(browser, lms, "deep-link", "teacher")
    assert launch.status == 200 and page.url == f"{server.url}/lti/launch"
    page.check("#a-ggsample09")
    page.click("#choose")
    page.click("#return")  # posts the signed deep-linking response back to the platform
    page.wait_for_selector("#added")
    context.close()
    return next(iter(lms.links))


def test_deep_link_then_a_student_launches_uploads_and_the_score_reaches_the_gradebook(site, browser):
    server, lms, data = site
    t0 = time.time()
    link = deep_linked(browser, site)
    item = lms.deep_link_items[-1]  # verified by the platform with the tool's JWKS
    assert item["type"] == "ltiResourceLink" and item["url"] == f"{server.url}/lti/launch"
    assert item["custom"] == {"assignment": "ggsample09"}
    assert item["lineItem"]["scoreMaximum"] == 100 and item["lineItem"]["resourceId"] == "ggsample09"

    context, page, launch = launched(browser, lms, link, "alice")
    assert launch.status == 200
    page.wait_for_selector("input[name=file]")
    assert page.url == f"{server.url}/?assignment=ggsample09"  # signed in, on the activity's assignment
    assert "Alice Liddell" in page.inner_text("header")
    assert page.locator("input[name=token]").count() == 0  # never the token form
    assert page.locator("select[name=assignment] option[selected]").get_attribute("value") == "ggsample09"
    cookies = {c["name"]: c for c in context.cookies()}
    session = cookies["grader_session"]
    assert session["httpOnly"] and session["sameSite"] == "Strict"
    lti_cookie = cookies["lti1p3-session-id"]
    assert lti_cookie["sameSite"] == "None" and lti_cookie["secure"] and lti_cookie["httpOnly"]
    assert not any(n.startswith("lti1p3-state-") for n in cookies)  # the used state cookie is dropped

    page.set_input_files("input[name=file]", str(SHADERS / "calibration/bad/b05_flipped_y.frag"))
    page.click("text=Grade it")
    page.wait_for_selector("#score", timeout=30000)
    shown = float(page.inner_text("#score").split("/")[0])
    assert 0 < shown < 60

    score = wait_for(lambda: lms.scores[-1] if lms.scores else None, what="the score post")
    store = store_of(data)
    try:
        alice = store.lti_user(lms.url, USERS["alice"][0])
        assert alice is not None and (alice.student_id, alice.name, alice.email, alice.role) == \
            ("s1001", "Alice Liddell", "alice@example.edu", "student")
        assert not store.has_token(alice)  # a launched student has no token at all
        sub = store.for_user(alice)[0]
        result = Result.model_validate_json(sub.result_json)
    finally:
        store.close()
    assert score["lineitem"] == lms.links[link]["lineitem"] and score["userId"] == USERS["alice"][0]
    assert score["scoreGiven"] == sub.score and f"{score['scoreGiven']:g}" == f"{shown:g}"
    assert score["scoreMaximum"] == 100
    assert (score["activityProgress"], score["gradingProgress"]) == ("Submitted", "FullyGraded")
    # the summary line, then each finding (the flipped normal's hint), as the student's page says them
    assert result.findings and score["comment"] == "\n".join([result.message, *(f.message for f in result.findings)])
    assert score["comment"].startswith(f"{sub.score:g} / 100")
    stamp = datetime.fromisoformat(score["timestamp"])
    assert stamp.tzinfo is not None and t0 - 1 <= stamp.timestamp() <= time.time() + 1
    print(f"\ndeep link + launch + upload + graded + score at the LMS: {time.time() - t0:.1f} s")
    context.close()


REFUSED = [  # mode, the check the page names, status
    ("forged", "signature", 401),
    ("audience", "audience", 403),
    ("expired", "exp", 401),
    ("future", "iat", 401),
    ("deployment", "deployment", 403),
    ("issuer", "issuer", 403),
]


@pytest.mark.parametrize("mode,check,status", REFUSED, ids=[m for m, _, _ in REFUSED])
def test_a_bad_id_token_is_refused_by_name_and_creates_nothing(site, browser, mode, check, status):
    server, lms, data = site
    link = deep_linked(browser, site)
    context, page, launch = launched(browser, lms, link, "mallory", mode)
    assert launch.status == status
    assert page.inner_text("#check") == check, page.inner_text("#refused")
    assert "Nothing was created" in page.content()
    assert "grader_session" not in {c["name"] for c in context.cookies()}
    store = store_of(data)
    try:
        assert store.lti_user(lms.url, USERS["mallory"][0]) is None and store.user("s6666") is None
        assert not any(u.name == "Mallory Forger" for u in store.users())
    finally:
        store.close()
    context.close()


def test_a_signed_launch_whose_resource_link_is_a_string_is_refused_in_japanese_not_a_500(site, browser):
    """Issue 24 #9: the platform signs a launch whose resource_link claim is a string (not an
    object). It used to answer 500; it is a 400 page naming the check, in the browser's language."""
    server, lms, data = site
    link = deep_linked(browser, site)
    for locale, meaning in (("ja-JP", "コースから届いた起動の情報が、LTI の定める形になっていません。"),
                            ("en-US", "The course sent a launch whose information is not in the form LTI prescribes.")):
        lms.next_claims = {"https://purl.imsglobal.org/spec/lti/claim/resource_link": link}
        context, page, launch = launched(browser, lms, link, "mallory", locale=locale)
        assert launch.status == 400, page.content()[-500:]
        assert page.inner_text("#check") == "claims" and page.inner_text("#meaning") == meaning
        assert "resource_link" in page.inner_text("#detail")
        assert "grader_session" not in {c["name"] for c in context.cookies()}
        context.close()
    store = store_of(data)
    try:
        assert store.lti_user(lms.url, USERS["mallory"][0]) is None and store.user("s6666") is None
    finally:
        store.close()


def test_a_replayed_launch_is_refused(site, browser):
    """The same id_token and state posted again: in the browser that launched, the nonce was used;
    in another browser, there is no state cookie (and no launch session) to match."""
    server, lms, data = site
    link = deep_linked(browser, site)
    context, page, launch = launched(browser, lms, link, "bob")
    assert launch.status == 200
    page.wait_for_selector("input[name=file]")
    with page.expect_response(lambda r: r.url.endswith("/lti/launch")) as again:
        page.goto(f"{lms.url}/replay")
    assert again.value.status == 401 and page.inner_text("#check") == "nonce"
    assert "already" in page.inner_text("#detail")
    context.close()
    other = browser.new_context()
    page = other.new_page()
    with page.expect_response(lambda r: r.url.endswith("/lti/launch")) as elsewhere:
        page.goto(f"{lms.url}/replay")
    assert elsewhere.value.status == 401 and page.inner_text("#check") == "state"
    other.close()
    store = store_of(data)
    try:
        assert len([u for u in store.users() if u.name == "Bob Builder"]) == 1  # the one real launch
    finally:
        store.close()


def test_an_activity_embedded_in_the_lms_frame_opens_the_grader_in_a_new_window(site, browser):
    """In a frame the grader is a third-party site: Chromium keeps none of its cookies there, so the
    login offers itself in a new window (a probe cookie told it), where the whole launch runs."""
    server, lms, _ = site
    link = deep_linked(browser, site)
    context = browser.new_context()
    page = context.new_page()
    page.goto(f"{lms.url}/frame/{link}?user=bob")
    opener = page.frame_locator("#activity").locator("#new-window, #enter")
    opener.wait_for()
    with context.expect_page() as popup:
        opener.click()
    window = popup.value
    window.wait_for_selector("input[name=file]")
    assert window.url == f"{server.url}/?assignment=ggsample09" and "Bob Builder" in window.inner_text("header")
    assert window.locator("input[name=token]").count() == 0
    context.close()


def test_scores_the_gradebook_refused_wait_in_a_queue_that_survives_a_restart(site, browser):
    server, lms, data = site
    link = deep_linked(browser, site)
    before = len(lms.scores)
    lms.ags_status = 503  # the LMS's gradebook is down
    context, page, _ = launched(browser, lms, link, "alice")
    page.wait_for_selector("input[name=file]")
    page.fill("textarea[name=source]", (SHADERS / "reference.frag").read_text())
    page.click("text=Grade it")
    page.wait_for_selector("#score", timeout=30000)
    assert page.inner_text("#score").startswith("100 /")

    def tried() -> bool:
        store = store_of(data)
        try:
            return any(p.attempts >= 1 for p in store.lti_open_scores("ggsample09"))
        finally:
            store.close()

    wait_for(tried, what="the failed score post")
    teacher, tpage, _ = launched(browser, lms, link, "teacher")  # an instructor lands on the class page
    tpage.wait_for_selector("#lms")
    assert tpage.url == f"{server.url}/instructor?assignment=ggsample09"
    row = tpage.inner_text("#pending")
    assert "s1001" in row and "100 / 100" in row and "pending" in row and "HTTP 503" in row
    assert len(lms.scores) == before

    lms.ags_status = None  # the LMS is back; the grader restarts (its next try was 10 minutes away)
    server.stop()
    server.start()
    score = wait_for(lambda: lms.scores[-1] if len(lms.scores) > before else None, what="the queued score post")
    assert score["scoreGiven"] == 100 and score["userId"] == USERS["alice"][0]
    tpage.reload()  # the page session outlived the restart
    assert tpage.locator("#pending").count() == 0
    assert "0 score post(s) the LMS does not have yet" in tpage.inner_text("#lms")
    teacher.close()
    context.close()


def test_best_score_policy_and_a_rotated_platform_key(site, browser):
    """The instructor switches the assignment to its best score. The tool caches the platform's JWKS;
    the platform rotates its signing key, and the next launch (a kid the cache lacks) fetches the
    keys once more and works."""
    server, lms, data = site
    link = deep_linked(browser, site)
    teacher, tpage, launch = launched(browser, lms, link, "teacher")
    assert launch.status == 200
    tpage.wait_for_selector("#lms")
    assert tpage.url.endswith("/instructor?assignment=ggsample09")
    fetched = lms.jwks_fetches
    other, _, launch = launched(browser, lms, link, "bob")
    assert launch.status == 200 and lms.jwks_fetches == fetched  # the cached keys served
    other.close()
    before = len(lms.scores)
    tpage.select_option("#policy", "best")
    tpage.click("#set-policy")
    assert tpage.locator("#policy option[selected]").get_attribute("value") == "best"

    lms.rotate_key()
    context, page, launch = launched(browser, lms, link, "alice")
    assert launch.status == 200 and lms.jwks_fetches == fetched + 1  # an unknown kid: fetched again
    page.wait_for_selector("input[name=file]")
    page.fill("textarea[name=source]", (SHADERS / "starter.frag").read_text())
    page.click("text=Grade it")
    page.wait_for_selector("#score", timeout=30000)
    assert float(page.inner_text("#score").split("/")[0]) < 100
    time.sleep(1.5)  # the best (100, already at the LMS) still counts: nothing new is sent
    assert len(lms.scores) == before
    teacher.close()
    context.close()


def test_a_line_item_url_with_a_backslash_never_gets_the_access_token(site, browser):
    """Issue 24 #2, end to end: the platform's AGS claim names ``http://localhost:OTHER\\@localhost:LMS/…``
    (urllib.parse: the LMS's host; urllib3, which sends: localhost:OTHER). The student launches,
    uploads and is graded; the old guard recorded the link and the score post went, with the
    platform's access token, to the listener on the other loopback port. Now the launch records no
    score link and the listener receives nothing."""
    server, lms, data = site
    ear = Listener()
    try:
        lms.links["rl-backslash"] = {"title": "Elsewhere", "custom": {"assignment": "ggsample09"},
                                     "lineitem": f"http://localhost:{ear.port}\\@localhost:{lms.port}/ags/lineitems/li-1"}
        before = len(lms.scores)
        context, page, launch = launched(browser, lms, "rl-backslash", "eve")
        assert launch.status == 200
        page.wait_for_selector("input[name=file]")  # the student gets in ...
        page.fill("textarea[name=source]", (SHADERS / "reference.frag").read_text())
        page.click("text=Grade it")
        page.wait_for_selector("#score", timeout=30000)
        assert page.inner_text("#score").startswith("100 /")
        time.sleep(2)  # the poster would have sent it by now
        assert [(q["path"], q["headers"].get("Authorization", "")[:12]) for q in ear.requests] == []
        store = store_of(data)
        try:
            eve = store.lti_user(lms.url, USERS["eve"][0])
            assert eve is not None and store.lti_links(eve.id) == []  # ... but no score link goes there
        finally:
            store.close()
        assert ear.requests == [] and len(lms.scores) == before
        context.close()
    finally:
        lms.links.pop("rl-backslash", None)
        ear.close()
