"""The grading worksheet of a Moodle in another language (issue 33): the columns, identifiers,
"Grade can be changed" and the Status cell's extension, read from worksheets built by
tests/moodle_fixtures.py from Moodle's code (mod/assign/gradingtable.php) and language packs
(projectestac/moodle-langpacks), never from the grader's reader; a header in a language the
grader does not know is read by the columns' order and contents."""

from __future__ import annotations

import pytest

from grader.instructor.lms import moodle
from grader.instructor.lms import worksheet as ws_mod
from grader.instructor.lms.moodlestrings import STRINGS
from grader.instructor.lms.worksheet import WorksheetError
from tests import moodle_fixtures as mf

JA_DATE = "2027年 01月 15日(金曜日) 22:10"  # userdate(), ja langconfig strftimedaydatetime
JA_EXT = "2027年 01月 20日(水曜日) 23:59"


def _class() -> list[mf.Student]:
    return [mf.Student(301, "山田 太郎", {"/ggsample09.frag": b"x"}, modified=JA_DATE),
            mf.Student(302, "佐藤 花子", {"/ggsample09.frag": b"x"}, modified=JA_DATE, extension=JA_EXT,
                       late="2 時間 10 分"),
            mf.Student(303, "鈴木 一郎", {"/ggsample09.frag": b"x"}, modified=JA_DATE, grade="7.00", canchange="No"),
            mf.Student(304, "高橋 次郎")]  # no submission


def test_the_japanese_pack_s_worksheet_is_read_by_its_names(tmp_path):
    (tmp_path / "ws.csv").write_bytes(mf.worksheet(_class(), lang="ja", maxgrade="10.00", graded_at=JA_DATE))
    ws = moodle.read_worksheet(tmp_path / "ws.csv")
    assert ws.header == ["ID", "フルネーム", "メールアドレス", "ステータス", "評点", "最大評点", "評点変更可",
                         "最終更新日時 (提出)", "最終更新日時 (評定)", "フィードバックコメント"]
    assert ws.recognised_by == "names"
    assert ws.roles == {"identifier": 0, "fullname": 1, "email": 2, "status": 3, "grade": 4, "maxgrade": 5,
                        "canchange": 6, "submitted": 7, "modified": 8, "feedback": 9}
    assert [ws.cell(i, "identifier") for i in range(4)] == ["参加者301", "参加者302", "参加者303", "参加者304"]
    assert [ws.participant(i) for i in range(4)] == ["301", "302", "303", "304"]
    assert [ws.cell(i, "status") for i in range(4)] == [
        "評定のために提出済み", "評定のために提出済み - 2 時間 10 分 遅く提出 - 次の日時まで延長が許可されました: " + JA_EXT,
        "評定のために提出済み - 評定済み", "提出なし"]
    assert [ws_mod.extension_in_status(ws.cell(i, "status") or "") for i in range(4)] == [None, JA_EXT, None, None]
    assert [(ws.cell(i, "canchange") or "").lower() in ws_mod.NO_ANSWERS for i in range(4)] == [False, False, True, False]


def test_english_extension_and_lock():
    st = mf.Student(5, "A B", {"/f": b"x"}, extension="Wednesday, 20 January 2027, 11:59 PM", late="1 hour", grade="3")
    cell = mf.status_cell(st, "en")
    assert cell == ("Submitted for grading - 1 hour late - Graded - "
                    "Extension granted until: Wednesday, 20 January 2027, 11:59 PM")
    assert ws_mod.extension_in_status(cell) == "Wednesday, 20 January 2027, 11:59 PM"


@pytest.mark.parametrize("lang", sorted(STRINGS))
def test_every_pack_s_extension_string_is_found(lang):
    for template in STRINGS[lang]["extension"]:
        cell = "X - " + template.replace("{$a}", "2027-01-20 23:59")
        assert ws_mod.extension_in_status(cell) == "2027-01-20 23:59", (lang, template)


def test_no_string_names_two_roles():
    names: dict[str, set[str]] = {}
    for strings in STRINGS.values():
        for role, values in strings.items():
            for v in values:
                names.setdefault(v.strip().lower(), set()).add(role)
    assert {v: r for v, r in names.items() if len(r) > 1} == {}


# A language whose pack the grader does not carry: the header cells are made up on purpose (they
# stand for any translation); the rows are what gradingtable.php writes whatever the language.
UNKNOWN = ["Tunnus", "Koko nimi", "Sähköposti", "Tila", "Arvosana", "Enimmäisarvosana", "Muutettavissa",
           "Muokattu (palautus)", "Muokattu (arvosana)", "Palaute"]


def test_a_header_in_an_unknown_language_is_read_by_shape(tmp_path):
    rows = mf.worksheet_rows(_class(), maxgrade="10.00")
    data = [UNKNOWN] + [["Osallistuja " + r[0].split()[-1], *r[1:]] for r in rows[1:]]
    (tmp_path / "ws.csv").write_bytes(b"\xef\xbb\xbf" + "".join(mf.php_fputcsv(r) for r in data).encode())
    ws = moodle.read_worksheet(tmp_path / "ws.csv")
    assert ws.recognised_by == "shape"
    assert ws.roles == {"identifier": 0, "grade": 4, "maxgrade": 5, "canchange": 6, "submitted": 7, "modified": 8,
                        "feedback": 9}
    assert [ws.participant(i) for i in range(4)] == ["301", "302", "303", "304"]


def test_a_file_that_is_no_worksheet_is_refused_without_download_again(tmp_path):
    (tmp_path / "ws.csv").write_text("name,score\nalice,3\nbob,4\n", encoding="utf-8")
    with pytest.raises(WorksheetError) as exc:
        moodle.read_worksheet(tmp_path / "ws.csv")
    assert "is not a Moodle grading worksheet" in str(exc.value)
    assert "again" not in str(exc.value)
