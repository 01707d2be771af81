"""The students' language: the catalogue covers every marked string, the negotiation, the
translation of formatted messages (the driver's words untouched), and the API's Accept-Language.
Fast: no GL, no server."""

from __future__ import annotations

import functools
import re

import pytest
from babel.messages.extract import extract_from_dir
from babel.messages.frontend import parse_mapping_cfg
from babel.messages.pofile import read_po

from grader import i18n
from grader.engine import explain, intake
from grader.engine.result import Diagnostic, Finding, Result, Status, flag_text, summary_text

from .conftest import ROOT

PO = ROOT / "grader" / "locale" / "ja" / "LC_MESSAGES" / "messages.po"
POT = ROOT / "grader" / "locale" / "messages.pot"
PLACEHOLDER = re.compile(r"%\((\w+)\)[sd]")


def _extracted() -> dict[str, str]:
    """Every string the code and templates mark (Babel's own extraction with babel.cfg), read
    once per run (each caller gets a copy)."""
    return dict(_extract())


@functools.cache
def _extract() -> dict[str, str]:
    with (ROOT / "babel.cfg").open() as fh:
        method_map, options_map = parse_mapping_cfg(fh)
    found = {}
    for filename, lineno, message, _comments, _context in extract_from_dir(str(ROOT), method_map, options_map):
        msgid = message[0] if isinstance(message, tuple) else message
        if msgid:
            found.setdefault(msgid, f"{filename}:{lineno}")
    return found


def test_every_marked_string_has_a_japanese_translation():
    extracted = _extracted()
    assert len(extracted) > 50  # the extraction did find the sources
    with PO.open("rb") as fh:
        catalogue = {m.id: m for m in read_po(fh, locale="ja") if m.id}
    missing = [f"{where}: {msgid!r}" for msgid, where in extracted.items()
               if msgid not in catalogue or not catalogue[msgid].string or catalogue[msgid].fuzzy]
    assert not missing, "no Japanese translation (run `make messages` and translate):\n" + "\n".join(missing)
    for msgid in extracted:
        msgstr = catalogue[msgid].string
        assert set(PLACEHOLDER.findall(msgid)) == set(PLACEHOLDER.findall(msgstr)), (msgid, msgstr)
        assert re.search(r"[\u3000-\u30ff\u4e00-\u9fff]", msgstr), (msgid, msgstr)  # Japanese, not a copy


def test_the_template_is_current():
    with POT.open("rb") as fh:
        template = {m.id for m in read_po(fh) if m.id}
    assert not set(_extracted()) - template, "messages.pot is behind the sources: run `make messages`"


@pytest.mark.parametrize("header, lang", [
    ("ja", "ja"), ("ja-JP,ja;q=0.9,en;q=0.8", "ja"), ("en-US,en;q=0.9", "en"), ("en-GB", "en"),
    ("fr-FR,en;q=0.5,ja;q=0.9", "ja"), ("fr", "ja"), ("*", "ja"), ("ja;q=0,en", "en"), ("", "ja"),
])
def test_negotiate(header, lang):
    assert i18n.negotiate(header) == lang


def test_request_language_cookie_wins_and_no_header_is_english():
    assert i18n.request_language(None) == "en"  # curl, scripts: the API's English contract
    assert i18n.request_language("ja") == "ja"
    assert i18n.request_language("en-US", "ja") == "ja"
    assert i18n.request_language("ja", "en") == "en"
    assert i18n.request_language("ja", "xx") == "ja"  # a stale or forged cookie is ignored


def test_driver_words_stay_and_our_explanation_is_translated():
    """Our messages are keys with values until a reader renders them: the driver's words are a
    value and stay as the driver wrote them; a diagnostic inside a link error is rendered in the
    same language; nothing formatted in English is matched back."""
    driver = "syntax error, unexpected IDENTIFIER, expecting ',' or ';'"
    ours = i18n.Text(i18n.N_("missing ';' at the end of this line? (compiler: %(compiler)s)"), {"compiler": driver})
    assert ours.render("ja").startswith("この行の末尾に ';' が抜けていませんか") and driver in ours.render("ja")
    assert ours.render("en") == str(ours) == f"missing ';' at the end of this line? (compiler: {driver})"
    assert i18n.say("'nm' undeclared", "ja") == "'nm' undeclared"  # the driver's alone: no msgid of ours
    assert i18n.say(str(ours), "ja") == str(ours)  # formatted English is not translated back
    src = intake.decode(b"#version 410 core\nin vec3 x;\nvoid main(){}\n")
    (problem,) = intake.check_interface(src, "#version 410 core\nvoid main(){}\n")
    nested = i18n.Text(i18n.N_("%(problem)s (this links on some drivers but not on NVIDIA or AMD)"),
                       {"problem": problem.as_text()})
    assert str(nested) == ("line 2: input 'x' is not an output of the vertex shader (it provides: nothing) "
                           "(this links on some drivers but not on NVIDIA or AMD)")
    assert nested.render("ja") == (
        "2 行目: 入力変数 'x' はバーテックスシェーダの出力にありません（バーテックスシェーダの出力: なし）"
        "（一部のドライバではリンクできますが、NVIDIA や AMD ではリンクできません）")
    assert i18n.Text.from_json(nested.as_json()) == nested  # what a stored result keeps


def test_result_localized_keeps_fields_and_translates_texts():
    driver_diag = intake.Diagnostic(3, "error", "'nm' undeclared")
    r = Result(assignment="ggsample09", status="compile_error", message=driver_diag.as_text(),
               diagnostics=[Diagnostic(line=3, message="'nm' undeclared")],
               notes=[i18n.Text(i18n.N_("decoded as %(encoding)s"), {"encoding": "cp932"})])
    assert (r.message, r.notes) == ("line 3: 'nm' undeclared", ["decoded as cp932"])  # the JSON's English
    ja = r.localized("ja")
    assert ja.message == "3 行目: 'nm' undeclared" and ja.diagnostics[0].message == "'nm' undeclared"
    assert ja.notes == ["cp932 として読み込みました"]
    assert set(ja.model_dump()) == set(r.model_dump()) and r.localized("en") is r
    stored = Result.model_validate_json(r.model_dump_json())  # keys survive the store
    assert stored.localized("ja").message == ja.message and stored.localized("ja").notes == ja.notes
    old = Result(assignment="ggsample09", status="timeout", message="grading used more than 10 CPU seconds")
    assert old.localized("ja").message == old.message  # stored before keys: English, never a guess
    graded = Result(assignment="ggsample09", status="graded", score=40,
                    message=summary_text(40, 100, ["nonfinite"]), flags=["nonfinite"])
    assert graded.localized("ja").message == "40 / 100。一部のピクセルが NaN または無限大です（ゼロベクトルの normalize() や除算を確認してください）"
    assert "NaN" in flag_text("nonfinite", "ja") and "ゼロ除算" in flag_text("nonfinite", "ja")
    assert flag_text("nonfinite") == flag_text("nonfinite", "en") and "division by zero" in flag_text("nonfinite")


def test_finding_messages_follow_the_language():
    f = Finding(kind="known_mistake", mistake="flipped_y", message="The bumps look inverted.",
                message_ja="凹凸が反転して見えます。")
    r = Result(assignment="ggsample09", status="graded", message="50.0 / 100", findings=[f])
    assert r.localized("ja").findings[0].message == "凹凸が反転して見えます。"
    assert r.localized("en").findings[0].message == "The bumps look inverted."


def test_jinja_templates_follow_the_context_language():
    from grader.service.pages import templates

    tpl = templates.env.from_string('{{ _("Grade it") }}|{% trans remaining=3, limit=30 %}{{ remaining }} of {{ limit }} '
                                    'submissions left this hour{% endtrans %}')
    assert tpl.render(lang="ja") == "採点する|この 1 時間の残り提出回数: 3 回（上限 30 回）"
    assert tpl.render(lang="en") == "Grade it|3 of 30 submissions left this hour"


def test_api_takes_accept_language(tmp_path):
    from tests.service.test_api import Api

    api = Api(tmp_path)
    try:
        sid = api.submit("s1").json()["id"]
        ours = i18n.Text(i18n.N_("missing ';' at the end of this line? (compiler: %(compiler)s)"),
                         {"compiler": "syntax error, unexpected '}'"})
        result = Result(assignment="ggsample09", status="compile_error", message=intake.Diagnostic(5, "error", ours).as_text(),
                        diagnostics=[Diagnostic(line=5, message=ours)])
        api.store.finish(sid, result.model_dump_json(), "compile_error", 0.0, 0.1)
        url = f"/api/v1/submissions/{sid}"
        en = api.http.get(url, headers=api.as_("s1")).json()
        ja = api.http.get(url, headers={**api.as_("s1"), "Accept-Language": "ja,en;q=0.5"}).json()
        assert en["result"]["message"] == result.message  # no header: English, as before
        assert ja["result"]["message"] == ("5 行目: この行の末尾に ';' が抜けていませんか？"
                                           "（コンパイラのメッセージ: syntax error, unexpected '}'）")
        assert set(ja) == set(en) and set(ja["result"]) == set(en["result"])
        assert ja["result"]["diagnostics"][0]["line"] == 5
        for _ in range(2):
            api.submit("s1")
        over = api.submit("s1", headers={"Accept-Language": "ja"})
        assert over.status_code == 429 and over.json()["detail"].startswith("1 時間あたりの提出上限（3 回）に達しました。")
        assert api.submit("s1").json()["detail"].startswith("limit of 3 submissions per hour reached")
    finally:
        api.store.close()


def test_language_switch_sets_a_cookie_and_only_goes_back_to_this_site(tmp_path):
    from tests.service.test_api import Api

    api = Api(tmp_path)
    try:
        r = api.http.get("/lang/ja?next=/s/abc", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/s/abc" and "lang=ja" in r.headers["set-cookie"]
        for evil in ("//evil.example/", "https://evil.example/", "/\\evil.example"):
            assert api.http.get("/lang/en", params={"next": evil}, follow_redirects=False).headers["location"] == "/"
        assert api.http.get("/lang/xx", follow_redirects=False).status_code == 404
        api.http.cookies.clear()
        page = api.http.get("/", headers={"Accept-Language": "ja"})
        assert '<html lang="ja">' in page.text and "ログイン" in page.text
        api.http.cookies.set("lang", "en")
        assert "Log in" in api.http.get("/", headers={"Accept-Language": "ja"}).text
    finally:
        api.store.close()


def test_a_long_adversarial_message_is_left_as_it_is_at_once():
    """A driver's log echoes a student's ``#error`` text: it is a value, never looked up or
    matched against the catalogue, so 60 KB of it cost nothing and stay as they are."""
    text = "#error " + ", on ;" * 10000
    assert i18n.say(text, "ja") == text
    located = intake.Diagnostic(3, "error", ", on ;" * 150).as_text()
    assert located.render("ja") == "3 行目: " + ", on ;" * 150



# --- the instructor outputs (issue 27): every text a student or instructor receives through the LMS ---

def _instructor_outputs(lang: str) -> list[str]:
    """Every instructor output for a graded result (a case short of full marks, a hidden case, a
    flag, a finding), a compile error and a submission with nothing to grade, in ``lang``: the
    worksheet comment, the one-line feedback (grades.csv), the feedback page, Gradescope's
    output fields and report.html."""
    from grader.engine import assignment
    from grader.engine.result import CaseResult
    from grader.instructor import feedback, report
    from grader.instructor.lms import gradescope
    from grader.instructor.run import Entry, Row, Summary

    finding = Finding(kind="unread_input", message="Your shader never reads the colour map (`colorMap`).",
                      key="Your shader never reads the colour map (`%(name)s`).", params={"name": "colorMap"})
    graded = Result(assignment="ggsample09", status=Status.graded, score=59.27, flags=["nonfinite"], findings=[finding],
                    assets="course", textures="70db5538a749026f",
                    cases=[CaseResult(name="front", visible=True, score=0.99, ssim=0.995, points=33.34, max_points=33.34),
                           CaseResult(name="side", visible=True, score=0.5, ssim=0.8, points=16.67, max_points=33.33),
                           CaseResult(name="secret", visible=False, score=0.3, points=9.26, max_points=33.33)])
    broken = Result(assignment="ggsample09", status=Status.compile_error,
                    diagnostics=[Diagnostic(line=31, message=i18n.Text("missing ';' at the end of this line? (compiler: %(compiler)s)",
                                                                       {"compiler": "syntax error"}))])
    empty = Result(assignment="ggsample09", status=Status.rejected, message="nothing to grade")
    from . import moodle_fixtures as mf

    # chosen by the real rules, so that their notes and problems are in the outputs too
    entries = [Entry("101", "Alice", "participant", files={"GGSample09.FRAG": b"void main() {}", "README.txt": b"hi"}),
               Entry("102", "Bob", "participant", files={"work.zip": mf.zip_bytes({"w/ggsample09.frag": b"void main() {"})}),
               Entry("103", "Carol", "participant", files={"work.zip": mf.zip_bytes({"notes.txt": b"I forgot"})})]
    for e in entries:
        e.choose("ggsample09.frag")
    assert entries[0].notes and entries[1].notes and entries[2].problem  # the check below covers them
    out = []
    for r, e in zip((graded, broken, empty), entries):
        out += [feedback.feedback(r, e, lang), feedback.feedback_html(r, e, grade="5.93 / 10.00", lang=lang),
                feedback.feedback_page(r, e, title="ggsample09", lang=lang)]
        body = gradescope.results_json(r, "\n".join(feedback.feedback_lines(r, e, zero=True, lang=lang)), lang=lang)
        out += [body["output"], *(t["output"] for t in body["tests"])]
    summary = Summary([Row(e, r) for r, e in zip((graded, broken, empty), entries)], ["notes.pdf (not a shader)"])
    out.append(report.render_html(summary, assignment.load("ggsample09"), lang))
    return out


def _english_fragments() -> set[str]:
    """The English of every marked string, cut at its placeholders: the fragments of a few words
    that an untranslated sentence would leave in a Japanese output."""
    with PO.open("rb") as fh:
        ids = [m.id for m in read_po(fh, locale="ja") if m.id and isinstance(m.id, str)]
    pieces = (p.strip(" .,:;()") for msgid in ids for p in re.split(r"%\(\w+\)[sd]", msgid))
    return {p for p in pieces if len(p) >= 10 and " " in p}


def test_instructor_outputs_are_japanese_through_and_through():
    """Japanese and English are both complete in what goes through the LMS: no sentence of ours
    reaches a Japanese output in English (the English outputs do use them, so the check bites)."""
    english, japanese = " ".join(_instructor_outputs("en")), " ".join(_instructor_outputs("ja"))
    used = {p for p in _english_fragments() if p in english}
    assert len(used) > 15  # the English outputs say these; the Japanese ones must not
    left = sorted(p for p in used if p in japanese)
    assert not left, left
    for text in ("非公開のテストケース", "参照画像と異なるケース", "クラスのレポート", "コンパイラのメッセージ", "評点なし"):
        assert text in japanese


def test_a_worksheet_comment_says_each_finding_once():
    """The gradebook's summary lists every finding on a line of its own, and never again in its
    first line (issue 27: each comment repeated the finding sentence twice); it does not repeat
    the grade it sits beside either (issue 33: neither "Grade: 5.93 / 10.00" nor "59.27/100")."""
    for lang in ("en", "ja"):
        comment = _instructor_outputs(lang)[1]  # the graded result's worksheet comment
        sentence = i18n.Text("Your shader never reads the colour map (`%(name)s`).", {"name": "colorMap"}).render(lang)
        assert comment.startswith("<p>") and comment.count(sentence) == 1, comment
        assert "5.93" not in comment and "59.27" not in comment and "10.00" not in comment, comment
        first = {"en": "<p>differs from the reference in: side, 1 hidden case; ",
                 "ja": "<p>参照画像と異なるケース: side, 非公開のテストケース 1 件"}[lang]
        assert comment.startswith(first), comment

@pytest.mark.parametrize("which", sorted(explain.TEXTS))
def test_every_compile_explanation_renders_in_both_languages(which):
    """Each explanation beside a compiler message (grader/engine/explain.py) has Japanese that takes
    the same values: every value shows in both languages, and the Japanese is not the English."""
    names = re.findall(r"%\((\w+)\)s", explain.TEXTS[which])
    values = {name: f"v{k}x" for k, name in enumerate(names)}
    ours = explain.text(which, **values)
    en, ja = ours.render("en"), ours.render("ja")
    assert en != ja and re.search(r"[ぁ-んァ-ン一-龥]", ja), which
    assert all(v in en and v in ja for v in values.values()), (which, ja)
    assert "%(" not in ja and "%(" not in en


def test_an_explanation_travels_with_the_result_and_the_drivers_words_stay():
    mesa = "0:31(12): error: no function with name 'normalise'\n"
    d = intake.parse_log(mesa, 0, "void main(void)\n{\n}\n")[0]
    r = Result(assignment="ggsample09", status="compile_error", message=d.as_text(),
               diagnostics=[Diagnostic(line=d.line, severity=d.severity, message=d.message, explanation=d.explanation)])
    stored = Result.model_validate_json(r.model_dump_json())
    first = stored.diagnostics[0]
    assert first.explanation == ("There is no function called 'normalise'. Did you mean normalize()? "
                                 "(GLSL's names are in American spelling and case-sensitive.)")
    assert first.explanation_text == {"key": explain.TEXTS["unknown_function_similar"],
                                      "params": {"name": "normalise", "similar": "normalize"}}
    ja = stored.localized("ja").diagnostics[0]
    assert ja.message == "no function with name 'normalise'"  # the compiler's words, untranslated
    assert ja.explanation == ("'normalise' という関数はありません。normalize() のつもりではありませんか? "
                              "(GLSL の名前はアメリカ式の綴りで、大文字と小文字を区別します。)")
    assert stored.localized("en") is stored and first.explain("ja") == ja.explanation


def test_one_table_of_verdict_words_for_the_page_and_every_output():
    """The page's words for a verdict are the gradebook's, the LTI comment's and the report's
    (engine.result.STATUS_WORDS), in both languages; the page adds only states and severities."""
    from grader.engine.result import status_words
    from grader.service import pages

    shown = {(s.value, lang): pages._label({"lang": lang}, s) for s in Status for lang in ("en", "ja")}
    assert shown == {(s.value, lang): status_words(s.value, lang) for s in Status for lang in ("en", "ja")}
    assert [shown[(s, "ja")] for s in ("graded", "compile_error", "rejected", "timeout", "crashed")] == [
        "採点済み", "コンパイルエラー", "受付不可", "時間切れ", "異常終了"]
    assert (shown[("timeout", "en")], pages._label({"lang": "ja"}, "queued")) == ("timeout", "採点待ち")


def test_the_dispatchers_retry_notes_are_translated():
    from grader.service.dispatcher import BUSY_RETRY, GRADE_RETRY, STORE_RETRY

    assert [i18n.say(note, "ja") for note in (STORE_RETRY, BUSY_RETRY, GRADE_RETRY)][2] == "今回は採点できませんでした。もう一度採点します"
    assert all(i18n.say(note, "ja") != note for note in (STORE_RETRY, BUSY_RETRY, GRADE_RETRY))
    assert i18n.say(GRADE_RETRY, "en") == "the grader could not grade it this time; it will be retried"


def _glossary() -> list[tuple[str, list[str]]]:
    """docs/GLOSSARY.md's table: (the Japanese term, the variants it replaces)."""
    rows = []
    for line in (ROOT / "docs" / "GLOSSARY.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] not in ("Japanese", "---") and not set(cells[0]) <= {"-"}:
            rows.append((cells[0], [v.split(" (")[0].strip() for v in cells[2].split(",") if v.strip()]))
    return rows


def test_the_catalogue_follows_the_glossary():
    """Issue 33: one Japanese term per concept (docs/GLOSSARY.md): no msgstr says a variant the
    glossary lists (the term itself may contain one: 担当教員 holds 教員)."""
    table = _glossary()
    assert ("締め切り", ["締切"]) in table and ("バーテックスシェーダ", ["頂点シェーダ"]) in table
    assert ("参照画像", ["正解"]) in table and ("描画結果", ["レンダリング結果", "レンダリング"]) in table
    with PO.open("rb") as fh:
        catalogue = [m for m in read_po(fh, locale="ja") if m.id and m.string]
    texts = [t for m in catalogue for t in (m.string if isinstance(m.string, tuple) else (m.string,))]
    # and the assignments' own Japanese (hints, findings: the *_ja strings of reference_shaders/)
    texts += [line for path in sorted((ROOT / "reference_shaders").rglob("*.toml"))
              for line in path.read_text(encoding="utf-8").splitlines() if re.match(r"\s*\w+_ja\s*=", line)]
    assert len(texts) > 500
    found = []
    for text in texts:
        for term, variants in table:
            rest = text.replace(term, "")
            found += [(variant, text) for variant in variants if variant in rest]
    assert not found, found


@pytest.mark.parametrize("seconds, en, ja", [
    (34, "34 s", "34 秒"), (60, "1 min", "1 分"), (31 * 60, "31 min", "31 分"), (4 * 60 + 2, "4 min 2 s", "4 分 2 秒"),
    (4 * 3600, "4 h", "4 時間"), (2 * 3600 + 600, "2 h 10 min", "2 時間 10 分"), (86400, "1 d", "1 日"),
    (86400 + 60, "1 d", "1 日"), (86400 + 6 * 3600 + 34, "1 d 6 h", "1 日 6 時間"), (0, "0 s", "0 秒")])
def test_durations_say_no_empty_unit(seconds, en, ja):
    """Issue 33: ``34 秒``, not ``0 分 34 秒``; ``1 日``, not ``1 日 0 時間``; a Moodle time, to
    the minute, is ``31 分``, not ``31 分 0 秒`` (grader/course/wording.py)."""
    from grader.course import wording

    assert (wording.duration(seconds).render("en"), wording.duration(seconds).render("ja")) == (en, ja)
