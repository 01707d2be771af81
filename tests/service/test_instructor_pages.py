"""The instructor's pages in a real headless Chromium against a real ``grader serve``, in English
and in Japanese: the class table (count, counting submission, lateness, penalty, final, best,
override, extension), a schedule set, an extension granted and revoked, an override set and
cleared through the forms, each seen in the table, the audit log and the student's own page;
whose submission /s/{id} is, its regrade button and the class regrade. The term's time comes
from a clock file (GRADER_CLOCK_FILE), so that a submission is late without any test waiting.
A page of another origin that posts each form in the instructor's browser (same site: the
SameSite=Strict cookie goes with it) is refused with 403 and changes nothing."""

from __future__ import annotations

import http.server
import threading

import httpx
import pytest

from tests.conftest import SHADERS
from tests.service_helpers import Server, new_token

pytestmark = [pytest.mark.browser, pytest.mark.server]

# Each language's flow has its own student: both run on one server.
STUDENTS = {"en": ("t-en", "Erin English"), "ja": ("t-ja", "山田 太郎")}
WORDS = {
    "en": {"schedule": "due 2027-01-15 23:59 JST · 10% per started day late, never below 50% · "
                       "the latest submission before close counts",
           "late": "12 h 1 min", "extension": "due 2027-01-17 23:59 JST", "what": ("schedule", "extension", "override"),
           "regraded": "submissions graded again", "owner": "Submission of {name} ({sid})", "render": "the student's",
           "revoke": "revoke", "clear": "clear", "none": "no schedule: always open, nothing is late", "counts": "counts", "regrade": "regrade"},
    "ja": {"schedule": "締め切り 2027-01-15 23:59 JST · 遅れ 1 日 ごとに 10% 減点（下限 50%） · 受付終了前の最新の提出を採用",
           "late": "12 時間 1 分", "extension": "締め切り 2027-01-17 23:59 JST", "what": ("日程", "延長", "成績の上書き"),
           "regraded": "件を再採点", "owner": "{name}（{sid}）の提出", "render": "学生の結果",
           "revoke": "取り消す", "clear": "解除する", "none": "日程なし: いつでも提出でき、遅れもありません", "counts": "採用", "regrade": "再採点"},
}


def _set_clock(path, when: str) -> None:
    path.write_text(when)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Two students who each submitted the starter (on time) and then the reference answer 12 h
    1 min after the due time the test will set; an instructor; the clock after both."""
    data = tmp_path_factory.mktemp("instructor")
    clock = data.parent / "clock.txt"
    tokens = {}
    for lang, (sid, name) in STUDENTS.items():
        tokens[lang] = new_token("--student", sid, "--name", name, data=data)
    teacher = new_token("--instructor", data=data)
    server = Server(data, GRADER_CLOCK_FILE=str(clock)).start()
    subs = {}
    for when, shader in (("2027-01-14T10:00:00+09:00", "starter.frag"), ("2027-01-16T12:00:00+09:00", "reference.frag")):
        _set_clock(clock, when)
        for lang, token in tokens.items():
            r = httpx.post(f"{server.url}/api/v1/assignments/ggsample09/submissions?wait=true", timeout=120,
                           headers={"Authorization": f"Bearer {token}"}, content=(SHADERS / shader).read_bytes())
            assert r.status_code == 200, r.text
            subs.setdefault(lang, []).append(r.json()["id"])
    _set_clock(clock, "2027-01-17T09:00:00+09:00")
    yield server, teacher, subs
    server.stop()


def _instructor(browser, server, token, lang):
    context = browser.new_context(extra_http_headers={"Accept-Language": lang})
    page = context.new_page()
    page.goto(server.url + "/")
    page.fill("input[name=token]", token)
    page.click("button[type=submit]")
    page.goto(server.url + "/instructor?assignment=ggsample09")
    return page


def _row(page, sid: str) -> dict:
    row = page.locator(f"#class tr[data-student='{sid}']")
    cells = {k: row.locator(f"td.{k}").inner_text().strip() for k in
             ("count", "raw", "late", "penalty", "final", "best", "override", "extension")}
    cells["late_s"] = row.locator("td.late").get_attribute("data-late")
    return cells


def _audit(page) -> list[str]:
    """The newest audit entry's what, student, before, after, reason."""
    top = page.locator("#audit tbody tr").first
    return [t.strip() for t in top.locator("td").all_inner_texts()[2:]]


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_schedule_extension_and_override_through_the_forms(site, browser, lang):
    server, teacher, subs = site
    sid, name = STUDENTS[lang]
    w = WORDS[lang]
    page = _instructor(browser, server, teacher, lang)
    assert page.get_attribute("html", "lang") == lang
    if page.locator("#remove-schedule").count():  # the other language's run set one: start without
        page.click("#remove-schedule")
    assert page.inner_text("#schedule-now") == w["none"]
    before = _row(page, sid)
    assert before["count"] == "2" and before["raw"] == "100" and before["late_s"] == "0" and before["final"] == "100"
    # the schedule: due before the second submission, 10 % a day, floor 50 %
    page.fill("#schedule-form input[name=due]", "2027-01-15T23:59")
    page.fill("#schedule-form input[name=late_penalty]", "10")
    page.fill("#schedule-form input[name=late_floor]", "50")
    page.select_option("#schedule-form select[name=per]", "day")
    page.fill("#schedule-form input[name=reason]", "as in the syllabus")
    page.click("#set-schedule")
    assert page.inner_text("#schedule-now") == w["schedule"]
    assert page.input_value("#schedule-form input[name=due]") == "2027-01-15T23:59"  # the form shows what is set
    late = _row(page, sid)
    assert (late["late"], late["late_s"], late["penalty"], late["final"], late["best"]) == (w["late"], "43260", "10", "90", "90")
    what, student, _, new, reason = _audit(page)
    assert (what, student, new, reason) == (w["what"][0], "", w["schedule"], "as in the syllabus")

    # an extension to after the late submission: on time again
    page.select_option("#grant-extension select[name=student_id]", sid)
    page.fill("#grant-extension input[name=due]", "2027-01-17T23:59")
    page.fill("#grant-extension input[name=reason]", "sick note")
    page.click("#grant")
    ext = _row(page, sid)
    # the class table's row gives the extension with its reason (issue 34)
    assert (ext["extension"], ext["late_s"], ext["penalty"], ext["final"]) == (w["extension"] + " (sick note)", "0", "", "100")
    assert _audit(page) == [w["what"][1], sid, "—", w["extension"], "sick note"]
    page.click(f"#class tr[data-student='{sid}'] a.student")  # the student's own page
    assert page.inner_text("#student") == f"{sid} — {name}"
    assert page.inner_text("#extension").startswith(w["extension"])
    assert page.inner_text("#final") == "100 / 100"
    rows = page.locator("#submissions tbody tr")
    assert rows.count() == 2 and [r.strip() for r in page.locator("#submissions td.counts").all_inner_texts()] == ["", w["counts"]]
    assert page.locator("#submissions tr.counting").get_attribute("data-id") == subs[lang][1]
    page.goto(server.url + "/instructor?assignment=ggsample09")
    page.fill(f"#extension-list tr[data-student='{sid}'] input[name=reason]", "granted in error")
    page.click(f"#extension-list tr[data-student='{sid}'] button:text-is('{w['revoke']}')")
    revoked = _row(page, sid)
    assert (revoked["extension"], revoked["late_s"], revoked["final"]) == ("", "43260", "90")
    assert _audit(page) == [w["what"][1], sid, w["extension"], "—", "granted in error"]

    # an override, then cleared (with a reason) from the student's page
    page.select_option("#set-override select[name=student_id]", sid)
    page.fill("#set-override input[name=score]", "95")
    page.fill("#set-override input[name=reason]", "oral exam")
    page.click("#override")
    over = _row(page, sid)
    assert (over["final"], over["override"], over["best"]) == ("95", "95 (oral exam)", "90")
    assert _audit(page) == [w["what"][2], sid, "—", "95", "oral exam"]
    page.goto(f"{server.url}/instructor/students/{sid}?assignment=ggsample09")
    assert page.inner_text("#final") == "95 / 100" and page.inner_text("#override-now").startswith("95 (oral exam)")
    page.fill("#override-now input[name=reason]", "entered by mistake")
    page.click(f"#override-now button:text-is('{w['clear']}')")
    assert page.url.endswith(f"/instructor/students/{sid}?assignment=ggsample09")
    assert page.inner_text("#final") == "90 / 100" and page.inner_text("#override-now") == "—"
    page.goto(server.url + "/instructor?assignment=ggsample09")
    assert _row(page, sid)["override"] == "" and _row(page, sid)["final"] == "90"
    assert _audit(page) == [w["what"][2], sid, "95", "—", "entered by mistake"]
    page.context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_whose_submission_it_is_and_the_regrade_buttons(site, browser, lang):
    server, teacher, subs = site
    sid, name = STUDENTS[lang]
    w = WORDS[lang]
    page = _instructor(browser, server, teacher, lang)
    page.goto(f"{server.url}/s/{subs[lang][1]}")
    assert page.inner_text("#owner").startswith(w["owner"].format(name=name, sid=sid))
    captions = page.locator("figcaption").all_inner_texts()
    assert [c.split(" · ")[0] for c in captions[0::3]] == [w["render"]] * 3  # each visible case: the student's render, not "yours"
    page.click("#regrade")
    assert page.url == f"{server.url}/s/{subs[lang][1]}"
    page.wait_for_selector("#score", timeout=60_000)  # graded again: the page refreshes until it is
    # the headline is the grade that counts here (issue 34): the reference, 12 h 1 min late since the
    # test before revoked the extension, scores 100 and earns 90 after the day's 10 points
    assert page.inner_text("#score") == "90 / 100"
    assert all(word in page.inner_text("#final") for word in {"en": ("score 100", "penalty 10 points"),
                                                             "ja": ("得点 100", "減点 10 点")}[lang])
    page.click("#owner-history")
    assert page.inner_text("#student").startswith(sid)
    page.goto(server.url + "/instructor?assignment=ggsample09")
    page.click("#regrade-all")
    page.click("#regrade-confirm")  # the class-wide regrade's second step
    what, student, old, new, reason = _audit(page)
    assert (what, student, old) == (w["regrade"], "", "—") and new.endswith(w["regraded"]) and int(new.split()[0]) >= 0
    page.context.close()


class _Foreign:
    """A page of another origin (another port of 127.0.0.1: the same site, so the browser sends
    the instructor's SameSite=Strict cookie with its forms) holding one form per instructor form."""

    def __init__(self, html: str):
        body = html.encode()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                self.send_response(200)
                self.send_header("Content-Type", "text/html; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def test_a_form_posted_from_another_origin_is_refused(site, browser):
    server, teacher, subs = site
    sid = STUDENTS["en"][0]
    forms = {
        "schedule": ("/instructor/schedule", {"assignment": "ggsample09", "action": "remove"}),
        "grant": ("/instructor/extensions", {"assignment": "ggsample09", "student_id": sid, "due": "2030-01-01T00:00"}),
        "revoke": ("/instructor/extensions/revoke", {"assignment": "ggsample09", "student_id": sid}),
        "override": ("/instructor/overrides", {"assignment": "ggsample09", "student_id": sid, "score": "1", "reason": "x"}),
        "clear": ("/instructor/overrides/clear", {"assignment": "ggsample09", "student_id": sid, "reason": "x"}),
        "regrade": (f"/instructor/submissions/{subs['en'][0]}/regrade", {}),
        "regrade-all": ("/instructor/regrade", {"assignment": "ggsample09"}),
        "lti-policy": ("/instructor/lti-policy", {"assignment": "ggsample09", "policy": "best"}),
        "lti-retry": ("/instructor/lti-retry", {"assignment": "ggsample09"}),
    }
    html = "".join(f'<form method="post" action="{server.url}{action}">'
                   + "".join(f'<input type="hidden" name="{k}" value="{v}">' for k, v in fields.items())
                   + f'<button id="{name}">go</button></form>' for name, (action, fields) in forms.items())
    foreign = _Foreign(f"<!doctype html><html><body>{html}</body></html>")
    page = _instructor(browser, server, teacher, "en")
    audit_before = page.inner_text("#audit-log")
    policy_before = page.input_value("#policy")
    try:
        for name, (action, _) in forms.items():
            page.goto(foreign.url)
            with page.expect_response(lambda r, a=action: r.url == server.url + a) as answer:
                page.click(f"#{name}")
            assert answer.value.status == 403, name
            assert "cross-site form refused" in answer.value.text(), name
    finally:
        foreign.close()
    page.goto(server.url + "/instructor?assignment=ggsample09")
    assert page.inner_text("#audit-log") == audit_before and page.input_value("#policy") == policy_before
    page.context.close()
