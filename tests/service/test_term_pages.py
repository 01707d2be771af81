"""Issue 34: the term as students and instructors see it, in a real Chromium against the real app
served in this process (uvicorn in a thread on the session's warm pool; the term walked with
GRADER_CLOCK_FILE, no sleeping). Three students: one 34 seconds late, one with an extension, one
with an override. The headline of each result page is the grade that counts there, the same
number as the standings, grades.csv and the history; the upload form says what an upload now
would meet. Both languages; axe-core on every page touched."""

from __future__ import annotations

import csv
import io
import threading
import time
from datetime import UTC, datetime, timedelta

import httpx
import pytest
import uvicorn

from grader.course import changes
from grader.service.app import create_app
from grader.service.store import Store
from grader.settings import Settings
from tests.conftest import SHADERS
from tests.service.test_accessibility import blocking
from tests.service_helpers import free_port

pytestmark = [pytest.mark.browser, pytest.mark.egl]

DUE = datetime(2027, 1, 15, 14, 59, tzinfo=UTC)  # 23:59 JST
REFERENCE = (SHADERS / "reference.frag").read_bytes()
FLIPPED_Y = SHADERS / "calibration" / "bad" / "b05_flipped_y.frag"  # on time, under 90, with findings
LANGS = {"en": "en-US,en;q=0.9", "ja": "ja"}


class Site:
    """The app on a data directory, served by uvicorn in a thread of this process."""

    def __init__(self, data, pool):
        self.clock = data / "clock.txt"
        self.settings = Settings(data_dir=data, clock_file=self.clock, wait_s=60)
        self.store = Store(data)
        self.tokens = {sid: self.store.issue_token(self.store.upsert_user(sid, name, role=role))
                       for sid, name, role in (("late", "Lee Late", "student"), ("ext", "Eri Ext", "student"),
                                               ("over", "Oto Over", "student"), ("flip", "Fumi Flip", "student"),
                                               ("teacher", "T", "instructor"))}
        self.term = changes.Term(self.store.course, is_student=lambda sid: self.store.user(sid) is not None, zone="Asia/Tokyo",
                                 max_score=lambda a: 100.0)
        port = free_port()
        self.url = f"http://127.0.0.1:{port}"
        self.server = uvicorn.Server(uvicorn.Config(create_app(self.settings, pool=pool), host="127.0.0.1",
                                                    port=port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        for _ in range(200):
            if self.server.started:
                break
            time.sleep(0.05)

    def at(self, when: datetime) -> None:
        self.clock.write_text(when.isoformat())

    def submit(self, who: str, source: bytes = REFERENCE, score: float = 100) -> str:
        r = httpx.post(f"{self.url}/api/v1/assignments/ggsample09/submissions?wait=true", content=source,
                       headers={"Authorization": f"Bearer {self.tokens[who]}"}, timeout=120)
        assert r.status_code == 200 and (r.json()["score"] == score or score < 0), r.text
        return r.json()["id"]

    def api(self, path: str) -> httpx.Response:
        return httpx.get(self.url + path, headers={"Authorization": f"Bearer {self.tokens['teacher']}"}, timeout=30)

    def page(self, browser, who: str, lang: str, width: int = 1280):
        context = browser.new_context(viewport={"width": width, "height": 900},
                                      extra_http_headers={"Accept-Language": LANGS[lang]})
        page = context.new_page()
        page.goto(self.url + "/")
        page.fill("input[name=token]", self.tokens[who])
        page.click("button[type=submit]")
        return page

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(10)
        self.store.close()


@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    """A schedule (due 2027-01-15 23:59 JST, close three days later, 10 % a day, floor 50 %), a
    34-second-late upload, an extension's on-time upload, an override over an on-time 100, and an
    on-time upload with findings (a flipped y)."""
    s = Site(tmp_path_factory.mktemp("term-pages"), pool)
    changes.set_schedule(s.term, "ggsample09", "test", "syllabus", due=DUE, close=DUE + timedelta(days=3),
                         late_penalty=10, per="day", late_floor=50)
    changes.grant_extension(s.term, "ext", "ggsample09", DUE + timedelta(days=2), None, "test", "sick note")
    s.at(DUE - timedelta(hours=1))
    ids = {"over": s.submit("over"), "flip": s.submit("flip", FLIPPED_Y.read_bytes(), score=-1)}
    changes.set_override(s.term, "over", "ggsample09", 95, "oral exam", "test")
    s.at(DUE + timedelta(seconds=34))
    ids["late"] = s.submit("late")
    s.at(DUE + timedelta(days=1))
    ids["ext"] = s.submit("ext")
    yield s, ids
    s.stop()


HEADLINES = {"late": ("90 / 100", {"en": ("score 100", "34 s late", "penalty 10 points", "final score 90"),
                                   "ja": ("得点 100", "34 秒の遅れ", "減点 10 点", "最終得点 90")}),
             "ext": ("100 / 100", {"en": (), "ja": ()}),
             "over": ("95 / 100", {"en": ("score 100", "this submission's own score 100"),
                                   "ja": ("得点 100",)})}


@pytest.mark.parametrize("lang", ["en", "ja"])
@pytest.mark.parametrize("who", ["late", "ext", "over"])
def test_the_headline_is_the_grade_that_counts(site, browser, who, lang):
    s, ids = site
    headline, words = HEADLINES[who]
    page = s.page(browser, who, lang)
    page.goto(f"{s.url}/s/{ids[who]}")
    assert page.inner_text("#score") == headline
    reached = page.inner_text("#final") if words[lang] else ""
    assert all(w in reached for w in words[lang]), reached
    counts = page.inner_text("#counts")
    if who == "over":
        assert page.inner_text("#headline-label") == {"en": "Grade for this assignment, set by the instructor",
                                                      "ja": "この課題の成績（担当教員が設定）"}[lang]
        assert page.inner_text("#override").endswith(": oral exam")
        assert {"en": "The grade your instructor set counts", "ja": "教員が設定した成績"}[lang] in counts
        assert {"en": "This submission counts", "ja": "この提出が成績になります"}[lang] not in counts
    else:
        assert {"en": "This submission counts for your grade.", "ja": "この提出が成績になります"}[lang] in counts
    assert blocking(page) == [], f"{who} result page"
    page.goto(s.url + "/")
    row = page.locator("#history tr.counting")
    assert row.count() == 1 and row.locator("a").get_attribute("href") == f"/s/{ids[who]}"
    # the history: this submission's final score (after its penalty); the instructor's grade beside it
    assert row.locator(".final").inner_text() == {"late": "90", "ext": "100", "over": "100"}[who]
    if who == "over":
        assert row.locator(".counts-mark").inner_text() == {"en": "counts for your grade: 95, set by your instructor",
                                                           "ja": "成績になる提出：成績は 95 点（担当教員が設定）"}[lang]
    page.context.close()


def test_the_same_numbers_in_the_standings_and_grades_csv(site):
    s, ids = site
    standings = {r["student_id"]: r for r in s.api("/api/v1/assignments/ggsample09/standings").json()}
    assert {sid: standings[sid]["final_score"] for sid in ("late", "ext", "over")} == {"late": 90, "ext": 100,
                                                                                      "over": 95}
    table = list(csv.reader(io.StringIO(s.api("/api/v1/assignments/ggsample09/grades.csv").text.lstrip("\ufeff"))))
    rows = {row[0]: dict(zip(table[0], row)) for row in table[1:]}
    assert {sid: float(rows[sid]["final_score"]) for sid in ("late", "ext", "over")} == {"late": 90, "ext": 100,
                                                                                        "over": 95}


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_form_says_the_deadline_time_left_and_what_a_late_upload_costs(site, browser, lang):
    s, ids = site
    try:
        s.at(DUE + timedelta(days=1, hours=19, minutes=50))  # 4 h 10 min before the extension's due
        page = s.page(browser, "ext", lang)
        deadline = page.inner_text("#deadline")
        assert {"en": "Due 2027-01-17 23:59 JST (your extension)", "ja": "2027-01-17 23:59 JST"}[lang] in deadline
        assert page.inner_text("#time-left") == {"en": "4 h 10 min left", "ja": "残り 4 時間 10 分"}[lang]
        assert page.locator("#late-warning").count() == 0
        replaces = page.inner_text("#replaces")
        assert "2027-01-16 23:59 JST" in replaces and "100" in replaces
        assert blocking(page) == [], "the upload form"
        page.context.close()
        s.at(DUE + timedelta(seconds=34))  # the class's due passed 34 s ago: the late student's form
        page = s.page(browser, "late", lang)
        warning = page.inner_text("#late-warning")  # (the wording of 34 s is grader.course.wording's)
        assert warning.startswith({"en": "This upload will be ", "ja": "この提出は "}[lang]), warning
        assert warning.endswith({"en": "34 s late: −10 points (final at most 90).",
                                 "ja": "34 秒の遅れになります：−10 点（最終得点は最大 90 点）。"}[lang]), warning
        assert page.locator("#time-left").count() == 0
        assert page.locator("button[type=submit]").is_enabled()  # nothing blocks the upload
        page.context.close()
    finally:
        s.at(DUE + timedelta(days=1))


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_cases_are_titled_from_the_spec_never_by_their_internal_names(site, browser, lang):
    s, ids = site
    page = s.page(browser, "late", lang)
    page.goto(f"{s.url}/s/{ids['late']}")
    headings = [h.split(" — ")[0] for h in page.locator(".case h3").all_inner_texts()]
    assert headings[:3] == {"en": ["Front, lit from the right", "Highlight on the sea", "Highlight on the far sea"],
                            "ja": ["正面（右からの光）", "海のハイライト", "奥の海のハイライト"]}[lang]
    text = page.inner_text("main")
    assert not any(name in text for name in ("front-right", "sea-highlight", "hidden-")), text
    page.context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_instructors_pages_say_the_students_source_the_reason_and_the_class_statistics(site, browser, lang):
    s, ids = site
    page = s.page(browser, "teacher", lang)
    page.goto(f"{s.url}/s/{ids['late']}")
    assert page.inner_text("#source summary").startswith({"en": "The student's source (", "ja": "学生のソース（"}[lang])
    page.goto(f"{s.url}/s/{ids['over']}")  # the term box speaks of the student, not to the instructor
    assert page.inner_text("#override") == {"en": "The student's grade for this assignment is 95, set by an instructor: oral exam",
                                            "ja": "この学生のこの課題の成績は 95 点です（担当教員が設定）: oral exam"}[lang]
    assert page.inner_text("#counts").startswith({"en": "The grade an instructor set counts, in place of any of the student's",
                                                  "ja": "担当教員が設定した成績が、この学生の"}[lang])
    assert "your" not in page.inner_text("#term").lower() and "あなた" not in page.inner_text("#term")
    page.goto(f"{s.url}/instructor?assignment=ggsample09")
    ext = page.locator("#class tr[data-student=ext] td.extension")
    assert ext.locator(".reason").inner_text() == "(sick note)"
    # finals 30.34 (or whatever under 90 the flipped y earns), 90, 95 and 100: the median is 92.5
    assert page.inner_text("#median") == {"en": "Median of the final grades: 92.5 of 100 (4 students with a grade).",
                                          "ja": "最終成績の中央値：92.5 / 100（成績のある学生 4 人）。"}[lang]
    assert page.locator("#histogram rect").count() == 10
    common = page.locator("#common-findings tbody tr")
    assert common.count() >= 1
    assert all(n.strip() == "1" for n in page.locator("#common-findings tbody td.num").all_inner_texts())
    assert blocking(page) == [], "the class page"
    audit = page.locator("#audit tbody tr").count()
    page.click("#regrade-all")  # the first step asks, and says how much it will grade again
    assert page.inner_text("#confirm p") .startswith({"en": "4 finished submissions will be graded again",
                                                      "ja": "終了した 4 件の提出"}[lang])
    assert blocking(page) == [], "the regrade's confirmation"
    page.click("#regrade-cancel")
    assert page.locator("#audit tbody tr").count() == audit  # nothing was regraded
    page.goto(f"{s.url}/s/{ids['flip']}")
    shown = set(page.locator("#findings li").all_inner_texts())
    page.goto(f"{s.url}/instructor?assignment=ggsample09")
    meanings = page.locator("#common-findings tbody td:nth-child(3)").all_inner_texts()
    assert all(any(m in f for f in shown) for m in meanings), (meanings, shown)
    page.context.close()


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_every_number_links_to_what_it_means_and_a_negative_low_says_so(site, browser, lang):
    s, ids = site
    page = s.page(browser, "flip", lang)
    page.goto(f"{s.url}/s/{ids['flip']}")
    first = page.locator(".case .num").first
    low = {"en": "low", "ja": "下位"}[lang]
    negative = {"en": "(below 0: there the render is the opposite of the reference)",
                "ja": "(0 未満：その部分の描画結果は参照画像と逆です)"}[lang]
    relief = {"en": "relief", "ja": "凹凸"}[lang]
    assert first.inner_text() == f"SSIM 0.5726 · {low} −0.1937 {negative} · {relief} 0.52"
    assert [a.get_attribute("href") for a in first.locator("a").all()] == ["#how-ssim", "#how-low", "#how-low-negative",
                                                                           "#how-relief"]
    for target in ("#how-score", "#how-case", "#how-ssim", "#how-low", "#how-low-negative"):
        assert page.locator(target).count() == 1, target  # each link has its explanation
    assert page.locator("#score a").get_attribute("href") == "#how-score"
    assert page.locator(".case-points").first.get_attribute("href") == "#how-score"
    assert blocking(page) == [], "a result with negative lows"
    page.context.close()
