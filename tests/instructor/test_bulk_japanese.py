"""A Japanese class on a Japanese (and an English) Moodle, graded with ``grader bulk --due`` and a
late policy (issue 33). The download and the worksheet are built by tests/moodle_fixtures.py from
Moodle's code and language packs: Japanese names, Japanese dates (userdate() with the ja pack's
strftimedaydatetime), an extension Moodle granted in one row's Status cell, an extension kept in
the course's data directory for another, a grade locked in Moodle, a student with no
submission. The filled worksheet is read back by the model of Moodle's importer, in the
worksheet's language."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from datetime import timedelta

import pytest

from grader.course.clock import parse_time
from tests import moodle_fixtures as mf
from tests.conftest import ROOT, shader
from tests.instructor.test_lms_moodle import bulk
from tests.instructor.test_moodletime import FORMATS, userdate

pytestmark = pytest.mark.egl

REF = shader("reference.frag")
BROKEN = REF.replace(b"void main", b"void main(", 1)  # a compile error: a grade of 0 that counts
DUE = parse_time("2027-01-15T23:59")  # Asia/Tokyo
ZONE = "Asia/Tokyo"
COLUMNS = {"en": ("Identifier", "Grade", "Last modified (grade)", "Feedback comments"),
           "ja": ("ID", "評点", "最終更新日時 (評定)", "フィードバックコメント")}


def _when(at, lang):
    return userdate(at, FORMATS[lang], ZONE, lang=lang)


def _class(lang: str) -> list[mf.Student]:
    frag = {"/ggsample09.frag": REF}
    late = DUE + timedelta(days=1, minutes=1)
    return [
        mf.Student(401, "山田 太郎", frag, modified=_when(DUE - timedelta(hours=1), lang)),  # on time: 10.00
        mf.Student(402, "佐藤 花子", frag, modified=_when(late, lang),  # late, but Moodle extended her due: 10.00
                   extension=_when(DUE + timedelta(days=3), lang), late="1 日 1 分" if lang == "ja" else "1 day 1 min"),
        mf.Student(403, "鈴木 一郎", frag, modified=_when(late, lang), grade="7.00", canchange="No"),  # locked: 7.00
        mf.Student(404, "高橋 次郎"),  # no submission: the row stays as it was
        mf.Student(405, "田中 三郎", frag, modified=_when(late, lang)),  # extended in the course's data: 10.00
        mf.Student(406, "伊藤 四郎", frag, modified=_when(late, lang)),  # a day and a minute late: 80 -> 8.00
        mf.Student(407, "渡辺 五郎", {"/ggsample09.frag": BROKEN}, modified=_when(DUE, lang)),  # compile error: 0.00
    ]


def _grader(*args):
    proc = subprocess.run([sys.executable, "-m", "grader.cli", *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


@pytest.mark.parametrize("moodle_lang", ["ja", "en"])
def test_a_japanese_class_gets_its_final_grades_and_japanese_comments(tmp_path, moodle_lang):
    students = _class(moodle_lang)
    data = tmp_path / "data"
    (tmp_path / "roster.csv").write_text("student_id,name,email\ns405,田中 三郎,s405@example.org\n", encoding="utf-8")
    _grader("roster", "import", tmp_path / "roster.csv", "--data", data)
    _grader("extension", "grant", "--student", "s405", "--assignment", "ggsample09", "--due", "2027-01-17T12:00",
            "--data", data)
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(students)))
    (tmp_path / "ws.csv").write_bytes(mf.worksheet(students, lang=moodle_lang, maxgrade="10.00",
                                                   graded_at=_when(DUE + timedelta(days=2), moodle_lang)))
    out = tmp_path / "out"
    proc = bulk(tmp_path / "download.zip", "--out", out, "--worksheet", tmp_path / "ws.csv", "--due", "2027-01-15T23:59",
                "--late-penalty", "10", "--per", "day", "--late-floor", "50", "--lang", "ja", "--data", data)
    with (out / "grades.csv").open(encoding="utf-8-sig") as fh:
        got = {r["identifier"]: r for r in csv.DictReader(fh)}
    assert {k: (r["score"], r["late_seconds"], r["penalty_points"], r["final_score"]) for k, r in got.items()} == {
        "401": ("100", "0", "0", "100"), "402": ("100", "0", "0", "100"), "403": ("100", "86460", "20", "80"),
        "405": ("100", "0", "0", "100"), "406": ("100", "86460", "20", "80"), "407": ("0", "0", "0", "0")}
    assert got["406"]["submitted_at"] == "2027-01-17T00:00:00+09:00"  # in the course's zone, with its offset
    # the statistics are the final grades', the compile error's 0 among them (median of 0, 80, 80, 100 x 3)
    assert "median score 90;" in proc.stdout, proc.stdout
    report = (out / "report.html").read_text(encoding="utf-8")
    bars = {low: int(n) for low, _hi, n in re.findall(r"<title>([\d.]+)–([\d.]+): (\d+)</title>", report)}
    assert bars == {"0": 1, "10": 0, "20": 0, "30": 0, "40": 0, "50": 0, "60": 0, "70": 0, "80": 2, "90": 3}
    imported = mf.moodle_import((out / "ws.csv").read_bytes(), maxgrade=10.0, grades_now={403: 7.0},
                                participants={s.uid for s in students}, locked={403}, columns=COLUMNS[moodle_lang],
                                hiddenuser=mf.PACK[moodle_lang]["hiddenuser"])
    assert imported.grades == {401: 10.0, 402: 10.0, 403: 7.0, 405: 10.0, 406: 8.0, 407: 0.0}
    assert imported.updated == {401, 402, 405, 406, 407}
    assert "0 overwritten, 1 locked in Moodle" in proc.stdout, proc.stdout
    assert imported.feedback[404] == "" and imported.feedback[403] == ""
    assert "20 点減点" in imported.feedback[406] and "1 日の遅れ" in imported.feedback[406], imported.feedback[406]
    for uid in (401, 402, 405):
        assert "遅れ" not in imported.feedback[uid] and "減点" not in imported.feedback[uid], imported.feedback[uid]
