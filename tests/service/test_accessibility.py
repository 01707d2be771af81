"""Accessibility of every page a person reads, checked by axe-core (axe-playwright-python) in a
real headless Chromium against a real ``grader serve``, in English and in Japanese: the login
page, a student's history (home), a graded result, a compile error, the instructor's class page,
a student's page for the instructor and a student's result as the instructor sees it. No serious
or critical violation is allowed (the moderate and minor ones are advice, not failures).

The check is general on purpose (axe over the whole page, no selectors of this test's own), so it
keeps holding as the pages change."""

from __future__ import annotations

import httpx
import pytest
from playwright.sync_api import expect

from tests.conftest import SHADERS
from tests.service_helpers import Server, new_token

pytestmark = [pytest.mark.browser, pytest.mark.server]

BROKEN = (SHADERS / "reference.frag").read_text().replace("normalize(h)", "normalize(nm)")  # 'nm' undeclared
BLOCKING = ("serious", "critical")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A student who submitted a good shader and a broken one, and an instructor."""
    data = tmp_path_factory.mktemp("a11y")
    student = new_token("--student", "x1", "--name", "山田 花子", data=data)
    teacher = new_token("--instructor", data=data)
    server = Server(data).start()
    ids = {}
    for kind, source in (("graded", (SHADERS / "reference.frag").read_bytes()), ("compile_error", BROKEN.encode())):
        r = httpx.post(f"{server.url}/api/v1/assignments/ggsample09/submissions?wait=true", content=source,
                       headers={"Authorization": f"Bearer {student}"}, timeout=120)
        assert r.status_code == 200 and r.json()["status"] == kind, r.text
        ids[kind] = r.json()["id"]
    yield server, student, teacher, ids
    server.stop()


def _axe():
    from axe_playwright_python.sync_playwright import Axe

    return Axe()


def blocking(page) -> list[str]:
    """axe's serious and critical violations on the page as it is, one line each (rule, impact,
    what it asks, the elements)."""
    page.wait_for_load_state("load")
    results = _axe().run(page)
    return [f"{v['id']} ({v['impact']}): {v['help']} at {[n['target'] for n in v['nodes']][:5]}"
            for v in results.response["violations"] if v["impact"] in BLOCKING]


def _signed_in(browser, server, token: str, lang: str):
    context = browser.new_context(extra_http_headers={"Accept-Language": lang})
    page = context.new_page()
    page.goto(server.url + "/")
    assert blocking(page) == [], "login page"
    page.fill("input[name=token]", token)
    _submit(page, "button[type=submit]")
    return page


def _submit(page, selector: str) -> None:
    """Clicks a form's button and waits for the page it leads to to load: Playwright's click waits
    only until the navigation commits, and a count read then may see a document not yet parsed (so
    CI's slower, busier machine once read 0 audit rows where there were 3)."""
    page.click(selector)
    page.wait_for_load_state("load")


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_student_pages_have_no_serious_violation(site, browser, lang):
    server, student, _, ids = site
    page = _signed_in(browser, server, student, lang)  # the login page is checked on the way in
    assert page.get_attribute("html", "lang") == lang
    assert blocking(page) == [], "history (home)"
    for kind, sid in ids.items():
        page.goto(f"{server.url}/s/{sid}")
        assert blocking(page) == [], kind
    page.context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_instructor_pages_have_no_serious_violation(site, browser, lang):
    server, _, teacher, ids = site
    page = _signed_in(browser, server, teacher, lang)
    page.goto(server.url + "/instructor?assignment=ggsample09")
    assert page.get_attribute("html", "lang") == lang
    # with something in every box: a schedule, an extension, an override and their audit entries
    rows = page.locator("#audit tbody tr")
    entries = rows.count()
    page.fill("#schedule-form input[name=due]", "2027-01-15T23:59")
    _submit(page, "#set-schedule")
    expect(rows).to_have_count(entries + 1, timeout=30_000)  # each change shown before the next form is filled
    page.fill("#grant-extension input[name=due]", "2027-01-20T23:59")
    _submit(page, "#grant")
    expect(rows).to_have_count(entries + 2, timeout=30_000)
    page.fill("#set-override input[name=score]", "80")
    page.fill("#set-override input[name=reason]", "oral exam")
    _submit(page, "#override")
    expect(rows).to_have_count(entries + 3, timeout=30_000)
    assert blocking(page) == [], "instructor page"
    page.goto(server.url + "/instructor/students/x1?assignment=ggsample09")
    assert blocking(page) == [], "a student's page"
    for kind, sid in ids.items():
        page.goto(f"{server.url}/s/{sid}")
        assert blocking(page) == [], f"{kind} as the instructor sees it"
    page.context.close()
