"""The page in the students' language, in a real headless Chromium: Japanese for a browser that
asks for it, English for one that asks for English, and the switch on the page (a plain link and
a cookie, no JavaScript) overriding either."""

from __future__ import annotations

import re

import httpx
import pytest

from tests.conftest import ROOT, SHADERS
from tests.service_helpers import LiveApp, student_token

pytestmark = [pytest.mark.browser, pytest.mark.server]

NAN = (SHADERS / "reference.frag").read_text().replace(
    "  fc = texture(color, tc)", "  fc = sqrt(tc.x - 0.5) * texture(color, tc)", 1)
NO_SEMICOLON = (SHADERS / "reference.frag").read_text().replace("vec3 nl = normalize(l);", "vec3 nl = normalize(l)", 1)
FLIPPED_Y = ROOT / "reference_shaders" / "ggsample09" / "calibration" / "bad" / "b05_flipped_y.frag"


@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("web-i18n")
    student = student_token(data, "j1", "山田 花子")
    server = LiveApp(data, pool).start()
    yield server, student
    server.stop()


def _page(browser, server, token, language: str):
    context = browser.new_context(extra_http_headers={"Accept-Language": language})
    page = context.new_page()
    page.goto(server.url + "/")
    page.fill("input[name=token]", token)
    page.click("button[type=submit]")
    return page


def _grade(page, source: str, button: str, wait_for: str = "#status"):
    page.fill("textarea[name=source]", source)
    page.click(f"button:text-is('{button}')")
    page.wait_for_selector(wait_for, timeout=60000)


def test_japanese_browser_gets_japanese_and_the_switch_changes_it(site, browser):
    server, token = site
    page = _page(browser, server, token, "ja,en-US;q=0.8")
    assert page.get_attribute("html", "lang") == "ja"
    assert "シェーダを提出する" in page.content() and "30 回" in page.inner_text("#remaining")
    _grade(page, NAN, "採点する")
    flag = page.locator("[data-flag=nonfinite]")
    assert "NaN または無限大" in flag.inner_text() and "ゼロ除算" in flag.inner_text()
    assert page.inner_text("#status").startswith("採点済み")
    assert "テクスチャ" in page.content() and "あなたの結果" in page.content()
    points = page.locator(".case-points").all_inner_texts()
    assert len(points) == 9 and all(re.fullmatch(r"\d+(\.\d{1,2})? 点中 \d+(\.\d{1,2})? 点", t) for t in points), points
    here = page.url
    page.click("#lang-en")  # the switch: back on the same submission, in English
    assert page.url == here and page.get_attribute("html", "lang") == "en"
    flag = page.locator("[data-flag=nonfinite]")
    assert "NaN or infinite" in flag.inner_text() and "division by zero" in flag.inner_text()
    assert page.inner_text("#status").startswith("graded")
    page.goto(server.url + "/")  # the choice sticks (the cookie) whatever the browser asks for
    assert "Submit a shader" in page.content()
    page.click("#lang-ja")
    assert "シェーダを提出する" in page.content() and "29 回" in page.inner_text("#remaining")
    page.context.close()


def test_compile_error_explanation_in_both_languages_driver_words_unchanged(site, browser):
    server, token = site
    texts = {}
    for language, button in (("ja", "採点する"), ("en-US,en;q=0.9", "Grade it")):
        page = _page(browser, server, token, language)
        _grade(page, NO_SEMICOLON, button, "#diagnostics")
        texts[language[:2]] = (page.inner_text("#status"), page.inner_text("#diagnostics"))
        texts[language[:2] + "-explain"] = page.inner_text("#diagnostics .explain")
        page.context.close()
    ja_status, ja_diag = texts["ja"]
    en_status, en_diag = texts["en"]
    assert en_status.startswith("compile error: ") and "line 30: error: missing ';' at the end of this line?" in en_diag
    assert ja_status.startswith("コンパイルエラー")
    assert "30 行目: エラー: この行の末尾に ';' が抜けていませんか？（コンパイラのメッセージ: " in ja_diag
    driver = en_diag.split("(compiler: ", 1)[1].rsplit(")", 1)[0]  # the driver's own words
    assert "syntax error" in driver and driver in ja_diag
    # our explanation beside the compiler's words (grader/engine/explain.py), in the page's language
    assert texts["en-explain"].startswith("Every statement and declaration ends with ';'.")
    assert texts["ja-explain"].startswith("文や宣言はすべて ';' で終わります。")


def test_a_finding_in_both_languages(site, browser):
    """A known mistake (the flipped green channel of the normal map) as the API and the page
    give it in each language."""
    server, token = site
    auth = {"Authorization": f"Bearer {token}"}
    r = httpx.post(f"{server.url}/api/v1/assignments/ggsample09/submissions?wait=true", headers=auth,
                   content=FLIPPED_Y.read_bytes(), timeout=120)
    assert r.status_code == 200, r.text
    sid = r.json()["id"]
    findings = {}
    for lang in ("en", "ja"):
        body = httpx.get(f"{server.url}/api/v1/submissions/{sid}", headers={**auth, "Accept-Language": lang}).json()
        findings[lang] = [f["message"] for f in body["result"].get("findings", [])]
        assert all(f.get("message_ja") or f.get("key") for f in body["result"]["findings"]), body["result"]["findings"]
    assert findings["en"], "the grader names the flipped green channel"
    assert findings["ja"] != findings["en"] and len(findings["ja"]) == len(findings["en"])
    assert any(ch >= "\u3040" for ch in "".join(findings["ja"]))
    page = _page(browser, server, token, "ja")
    page.goto(f"{server.url}/s/{sid}")
    assert findings["ja"][0] in page.inner_text("body")
    page.click("#lang-en")
    assert findings["en"][0] in page.inner_text("body")
    page.context.close()
