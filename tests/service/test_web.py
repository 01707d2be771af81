"""The student page in a real headless Chromium (Debian's), driven by Playwright."""

from __future__ import annotations

import pytest

from tests.conftest import SHADERS
from tests.service_helpers import LiveApp, instructor_token, student_token

pytestmark = [pytest.mark.browser, pytest.mark.server]



@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("web")
    student = student_token(data, "w1", "Web Student")
    teacher = instructor_token(data)
    server = LiveApp(data, pool).start()
    yield server, student, teacher
    server.stop()


def login(browser, server, token):
    page = browser.new_page()
    page.goto(server.url + "/")
    page.fill("input[name=token]", token)
    page.click("button[type=submit]")
    return page


def test_student_logs_in_uploads_and_sees_score_and_images(site, browser, tmp_path):
    server, token, _ = site
    page = login(browser, server, token)
    assert "Submit a shader" in page.content()
    assert "30 of 30 submissions left" in page.inner_text("#remaining")
    page.set_input_files("input[name=file]", str(SHADERS / "calibration/bad/b05_flipped_y.frag"))
    page.click("text=Grade it")
    page.wait_for_selector("#score", timeout=30000)
    score = page.inner_text("#score")
    assert score.endswith("/ 100") and 0 < float(score.split("/")[0]) < 60
    assert page.inner_text("#status").startswith("graded")
    # each case shows the points it earned of its share; they add up to the score shown
    shown = [t.split(" of ") for t in page.locator(".case-points").all_inner_texts()]
    assert len(shown) == 9 and all(t[1].endswith(" points") for t in shown)
    assert round(sum(float(got) for got, _ in shown), 2) == float(score.split("/")[0])  # to the hundredth
    assert round(sum(float(of.split()[0]) for _, of in shown), 2) == 100.0
    assert all(float(got) <= float(of.split()[0]) for got, of in shown)
    images = page.locator("img")
    assert images.count() == 12  # three visible cases x (yours, reference, difference, the reference in place of yours)
    # the score shows before every picture has arrived: wait (bounded) until all have loaded
    page.wait_for_function("() => [...document.images].every(e => e.complete)", timeout=30_000)
    widths = page.eval_on_selector_all("img", "els => els.map(e => e.complete ? e.naturalWidth : 0)")
    assert all(w > 100 for w in widths), widths
    page.screenshot(path=str(tmp_path / "result.png"), full_page=True)
    cookies = page.context.cookies()
    auth = next(c for c in cookies if c["name"] == "grader_session")
    assert auth["httpOnly"] and auth["sameSite"] == "Strict" and auth["value"] != token  # a session id, not the token
    # history shows it; the count went down
    page.goto(server.url + "/")
    assert "29 of 30 submissions left" in page.inner_text("#remaining")
    assert "b05_flipped_y.frag" in page.content()
    page.close()


def test_compile_error_shows_line_numbers_on_the_page(site, browser):
    server, token, _ = site
    page = login(browser, server, token)
    src = (SHADERS / "reference.frag").read_text().replace("normalize(h)", "normalize(nm)")
    page.fill("textarea[name=source]", src)
    page.click("text=Grade it")
    page.wait_for_selector("#diagnostics", timeout=30000)
    assert "line 31" in page.inner_text("#diagnostics") and "'nm' undeclared" in page.inner_text("#diagnostics")
    page.close()


def test_a_nan_shader_is_explained_in_plain_words(site, browser):
    server, token, _ = site
    page = login(browser, server, token)
    src = (SHADERS / "reference.frag").read_text().replace("  fc = texture(color, tc)", "  fc = sqrt(tc.x - 0.5) * texture(color, tc)", 1)
    page.fill("textarea[name=source]", src)
    page.click("text=Grade it")
    page.wait_for_selector("#score", timeout=30000)
    flag = page.locator("[data-flag=nonfinite]")
    assert flag.count() == 1 and "NaN or infinite" in flag.inner_text() and "sqrt()" in flag.inner_text()
    page.close()


def test_instructor_sees_class_table_and_csv(site, browser):
    server, _, teacher = site
    page = login(browser, server, teacher)
    page.click("text=class")
    assert "w1" in page.inner_text("#class")
    with page.expect_download() as dl:
        page.click("#csv")
    raw = open(dl.value.path(), "rb").read()
    assert raw.startswith(b"\xef\xbb\xbf")  # a BOM, so that Excel reads UTF-8
    text = raw.decode("utf-8-sig")
    assert text.startswith("student_id,name,assignment,score") and "w1,Web Student" in text
    page.close()


def test_the_page_says_when_the_hourly_limit_is_reached(tmp_path, browser, pool):
    data = tmp_path / "limited"
    token = student_token(data, "w2", "Busy Student")
    server = LiveApp(data, pool, GRADER_RATE_LIMIT="1").start()
    try:
        page = login(browser, server, token)
        assert "1 of 1 submissions left" in page.inner_text("#remaining")
        page.fill("textarea[name=source]", (SHADERS / "reference.frag").read_text())
        page.click("text=Grade it")
        page.wait_for_selector("#score", timeout=30000)
        page.goto(server.url + "/")
        assert "0 of 1 submissions left" in page.inner_text("#remaining")
        page.fill("textarea[name=source]", (SHADERS / "starter.frag").read_text())
        with page.expect_response(lambda r: r.url.endswith("/submit")) as answer:
            page.click("text=Grade it")
        assert answer.value.status == 429
        message = page.inner_text("#error")
        assert "limit of 1 submissions per hour reached" in message and "you can submit again from" in message
        assert message.rstrip().endswith(" JST")
        assert page.locator("table tr").count() == 2  # history: the header and the one accepted submission
        page.close()
    finally:
        server.stop()


def test_the_api_docs_work_with_no_other_host_reachable(site, browser):
    """/docs is Swagger UI from this site's own files: with every request to another host
    refused, the page still draws the API (its title and an operation), and nothing was asked
    of another host."""
    server, _, _ = site
    context = browser.new_context()
    elsewhere: list[str] = []

    def only_here(route):
        if route.request.url.startswith(server.url):
            route.continue_()
        else:
            elsewhere.append(route.request.url)
            route.abort()

    context.route("**/*", only_here)
    page = context.new_page()
    page.goto(server.url + "/docs")
    page.wait_for_selector(".swagger-ui .info .title", timeout=30_000)
    assert page.inner_text(".swagger-ui .info .title").startswith("Shader grader")
    page.wait_for_selector('[data-path="/api/v1/assignments/{assignment}/submissions"]', timeout=30_000)
    assert elsewhere == []
    assert server.client().get("/redoc").status_code == 404  # ReDoc came from a CDN: not offered
    context.close()
