"""Issue 28, the student's side, in a real headless Chromium against a real ``grader serve``:
the pictures at their natural size on a laptop and full width on a phone (no horizontal scroll),
each opening at full size, the difference map's legend and the in-place comparison; the source
with the diagnostic's line marked; "how this is graded"; the term (deadline, lateness, penalty,
final score, override, what counts); the wrong-assignment hint; the upload refusals. Both
languages, 1280 px and 390 px windows; no JavaScript of ours (the pages have none)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import httpx
import pytest

from grader.course import rules
from grader.service.store import Store
from tests.conftest import ROOT, SHADERS
from tests.service_helpers import Server, new_token

pytestmark = [pytest.mark.browser, pytest.mark.server]

FLIPPED_Y = SHADERS / "calibration" / "bad" / "b05_flipped_y.frag"
UNDECLARED = (SHADERS / "reference.frag").read_text().replace("normalize(h)", "normalize(nm)")
WINDOWS = {"laptop": {"width": 1280, "height": 800}, "phone": {"width": 390, "height": 844}}
LANGS = {"en": "en-US,en;q=0.9", "ja": "ja"}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    data = tmp_path_factory.mktemp("web-student")
    token = new_token("--student", "p1", "--name", "Pat Student", data=data)
    server = Server(data).start()
    yield server, token
    server.stop()


def _post(server, token, source: bytes, assignment: str = "ggsample09") -> str:
    r = httpx.post(f"{server.url}/api/v1/assignments/{assignment}/submissions?wait=true", content=source,
                   headers={"Authorization": f"Bearer {token}"}, timeout=120)
    assert r.status_code == 200, r.text
    return r.json()["id"]


def _page(browser, server, token, lang: str, window: str = "laptop"):
    context = browser.new_context(viewport=WINDOWS[window], extra_http_headers={"Accept-Language": LANGS[lang]})
    page = context.new_page()
    page.goto(server.url + "/")
    page.fill("input[name=token]", token)
    page.click("button[type=submit]")
    return page


def _no_horizontal_scroll(page) -> None:
    assert page.evaluate("document.documentElement.scrollWidth") <= page.evaluate("window.innerWidth")


@pytest.fixture(scope="module")
def flipped(site):
    server, token = site
    return _post(server, token, FLIPPED_Y.read_bytes())


@pytest.mark.parametrize("lang", ["en", "ja"])
@pytest.mark.parametrize("window", ["laptop", "phone"])
def test_pictures_natural_size_on_a_laptop_full_width_on_a_phone(site, browser, flipped, lang, window):
    server, token = site
    page = _page(browser, server, token, lang, window)
    page.goto(f"{server.url}/s/{flipped}")
    page.wait_for_function("() => [...document.images].every(e => e.complete && e.naturalWidth > 0)", timeout=30_000)
    shown = page.eval_on_selector_all(".triple img", """els => els.filter(e => e.offsetParent !== null).map(e => {
        const r = e.getBoundingClientRect(); return [r.width, e.naturalWidth, r.top, r.bottom, r.left]; })""")
    assert len(shown) == 9  # three visible cases x yours, reference, difference (the compare image is hidden)
    inner = page.evaluate("window.innerWidth")
    if window == "laptop":
        assert all(width >= natural - 0.5 for width, natural, *_ in shown), shown  # never shrunk
        yours, reference = shown[0], shown[1]
        assert yours[2] == reference[2] and reference[4] > yours[4]  # side by side at full size
    else:
        assert all(width >= inner - 40 for width, *_ in shown), (inner, shown)  # full width (less the margins)
        assert all(b[2] >= a[3] for a, b in zip(shown, shown[1:])), shown  # stacked
        captions = page.eval_on_selector_all(".triple figcaption", "els => els.map(e => e.getBoundingClientRect().width)")
        assert min(captions) >= inner - 40
    _no_horizontal_scroll(page)
    # each opens at full resolution: the link is the picture itself
    links = page.eval_on_selector_all(".triple figure > a:not(.alt)", "els => els.map(a => a.getAttribute('href'))")
    sources = page.eval_on_selector_all(".triple figure > a:not(.alt) > img", "els => els.map(i => i.getAttribute('src'))")
    assert links == sources and len(links) == 9
    legend = page.locator(".legend").first.inner_text()
    words = {"en": ("dark: matches", "bright: differs"), "ja": ("暗い: 一致", "明るい: 違いあり")}[lang]
    assert page.locator(".legend").count() == 3 and all(w in legend for w in words), legend
    page.context.close()


def test_the_reference_shows_in_place_of_the_render_without_javascript(site, browser, flipped):
    server, token = site
    context = browser.new_context(java_script_enabled=False, viewport=WINDOWS["laptop"])
    page = context.new_page()
    page.goto(server.url + "/")
    page.fill("input[name=token]", token)
    page.click("button[type=submit]")
    page.goto(f"{server.url}/s/{flipped}")
    first = page.locator(".case").first
    assert first.locator(".mine .own img").is_visible() and not first.locator(".mine .alt img").is_visible()
    first.locator("label[for^=compare]").click()
    assert not first.locator(".mine .own img").is_visible() and first.locator(".mine .alt img").is_visible()
    assert first.locator(".mine .alt img").get_attribute("src").endswith("/reference")
    context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_source_with_the_diagnostics_line_marked(site, browser, lang):
    server, token = site
    sid = _post(server, token, UNDECLARED.encode())
    page = _page(browser, server, token, lang, "phone")
    page.goto(f"{server.url}/s/{sid}")
    assert page.get_attribute("#source", "open") == ""  # an error: the source is open
    marked_ids = page.eval_on_selector_all("#source tr.marked", "els => els.map(e => e.id)")
    named = page.eval_on_selector_all("#diagnostics a", "els => els.map(a => a.getAttribute('href').slice(1))")
    assert "L31" in marked_ids and sorted(marked_ids) == sorted(set(named))  # every diagnostic's line, and no other
    marked = page.locator("#L31")
    assert marked.get_attribute("class") == "marked" and "normalize(nm)" in marked.inner_text()
    said = page.locator("tr.said[data-line='31'] td.src").first.inner_text()  # Mesa's first words; its candidates follow
    assert "'nm' undeclared" in said and said.startswith({"en": "↑ error: ", "ja": "↑ エラー: "}[lang])
    assert page.locator("#L31 .kt").inner_text() == "vec3"  # highlighted on the server
    assert page.locator("#diagnostics a[href='#L31']").count() == page.locator("tr.said[data-line='31']").count() >= 1
    assert page.inner_text("#status").startswith({"en": "compile error: ", "ja": "コンパイルエラー"}[lang])
    _no_horizontal_scroll(page)
    page.context.close()


def test_a_graded_submission_shows_its_source_collapsed_and_the_numbers_explained(site, browser, flipped):
    server, token = site
    page = _page(browser, server, token, "en")
    page.goto(f"{server.url}/s/{flipped}")
    assert page.get_attribute("#source", "open") is None and page.locator("#source tr").count() > 20
    assert page.locator("#score").get_attribute("class") in ("score poor", "score fair")  # the score's colour
    assert page.locator("#status").get_attribute("class") == page.locator("#score").get_attribute("class").split()[1]
    for anchor in ("#how-score", "#how-case", "#how-ssim", "#how-low", "#how-relief", "#how-hidden", "#how-counts"):
        assert page.locator(f"a[href='{anchor}']").count() >= 1, anchor
        assert page.locator(anchor).count() == 1
    assert "the grader renders 6 hidden cases" in page.inner_text("#how-hidden + dd")
    assert page.inner_text("#how-deadline + dd") == "This assignment has no deadline set."
    mine = httpx.get(f"{server.url}/api/v1/submissions?assignment=ggsample09", headers={"Authorization": f"Bearer {token}"}).json()
    latest = mine["submissions"][0]["id"]  # no schedule: the latest submission counts, whichever test sent it
    if latest == flipped:
        assert page.inner_text("#counts").startswith("This submission counts for your grade.")
    else:
        assert "counts for your grade, not this one." in page.inner_text("#counts")
        assert page.get_attribute("#counts a[href^='/s/']", "href") == f"/s/{latest}"
    page.context.close()


def test_the_term_deadline_lateness_penalty_override_and_what_counts(site, browser):
    server, token = site
    store = Store(server.data)
    try:
        due = datetime.now(UTC) - timedelta(days=1, hours=1)  # a submission now is 2 started days late
        store.set_schedule("phong", rules.Schedule(due=due, late_penalty=10, per="day", late_floor=0), who="test")
        first = _post(server, token, (ROOT / "reference_shaders" / "phong" / "reference.frag").read_bytes(), "phong")
        for lang, words in (("en", ("Due ", "JST", "1 d 1 h late", "penalty 20 points", "final score 80")),
                            ("ja", ("締め切り ", "JST", "1 日 1 時間の遅れ", "減点 20 点", "最終得点 80"))):
            page = _page(browser, server, token, lang)
            page.goto(f"{server.url}/s/{first}")
            text = page.inner_text("#term")
            assert all(w in text for w in words), text
            assert "JST" in page.inner_text("#how-deadline + dd")
            page.context.close()
        store.set_override("p1", "phong", 55.0, "make-up exam", who="test")
        page = _page(browser, server, token, "en")
        page.goto(f"{server.url}/s/{first}")
        assert page.inner_text("#override") == "Your grade for this assignment is 55, set by your instructor: make-up exam"
        page.goto(server.url + "/")
        phong = page.locator("#history tr", has=page.locator("td:text-matches('^phong ')"))
        counting = phong.and_(page.locator("tr.counting"))  # one submission of phong counts: this one
        assert counting.count() == 1 and counting.locator("a").get_attribute("href") == f"/s/{first}"
        assert "counts for your grade" in counting.inner_text()
        page.context.close()
    finally:
        store.set_schedule("phong", None, who="test")
        store.close()


@pytest.fixture(scope="module")
def misplaced(site):
    """ggsample09's correct answer sent to phong, and ggsample09's vertex shader sent as the answer."""
    server, token = site
    return (_post(server, token, (SHADERS / "reference.frag").read_bytes(), "phong"),
            _post(server, token, (SHADERS / "ggsample09.vert").read_bytes()))


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_right_answer_to_the_wrong_assignment_is_told_so(site, browser, misplaced, lang):
    server, token = site
    sid, vert = misplaced
    page = _page(browser, server, token, lang)
    page.goto(f"{server.url}/s/{sid}")
    hint = page.inner_text("#hint")
    assert page.get_attribute("#hint", "data-kind") == "wrong_assignment"
    assert {"en": "This looks like the answer to ggsample09, not phong", "ja": "これは phong ではなく ggsample09 の解答のようです"}[lang] in hint
    page.goto(f"{server.url}/s/{vert}")
    assert page.get_attribute("#hint", "data-kind") == "vertex_shader"
    assert {"en": "This is a vertex shader (it sets gl_Position)", "ja": "これはバーテックスシェーダです"}[lang] in page.inner_text("#hint")
    assert "ggsample09.frag" in page.inner_text("#hint")
    page.context.close()


def test_an_ordinary_submission_gets_no_hint(site, browser, flipped):
    server, token = site
    page = _page(browser, server, token, "en")
    page.goto(f"{server.url}/s/{flipped}")
    assert page.locator("#hint").count() == 0
    page.context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_page_refuses_an_image_and_an_empty_form_in_plain_words(site, browser, tmp_path, lang):
    server, token = site
    png = tmp_path / "render.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 400)  # 102 KB
    page = _page(browser, server, token, lang, "phone")
    limit = page.inner_text("#limit")
    assert "65,536 bytes (64 KiB)" in limit
    button = {"en": "Grade it", "ja": "採点する"}[lang]
    page.set_input_files("input[name=file]", str(png))
    with page.expect_response(lambda r: r.url.endswith("/submit")) as answer:
        page.click(f"button:text-is('{button}')")
    assert answer.value.status == 422
    assert page.inner_text("#error").startswith({"en": "this is not a shader: the file is a PNG image",
                                                 "ja": "これはシェーダではありません。このファイルはPNG 画像で"}[lang])
    with page.expect_response(lambda r: r.url.endswith("/submit")) as answer:
        page.click(f"button:text-is('{button}')")
    assert answer.value.status == 422
    nothing = {"en": "nothing to grade: choose your shader file or paste its source, then press Grade it",
               "ja": "採点するものがありません。シェーダのファイルを選ぶかソースを貼り付けてから「採点する」を押してください"}
    assert page.inner_text("#error") == nothing[lang]
    _no_horizontal_scroll(page)
    page.context.close()
