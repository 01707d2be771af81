"""``grader bulk --due``: the service's late policy on a Moodle download (issue 26). Each
student's submission time is their worksheet row's "Last modified (submission)", written here as
Moodle's userdate() writes it (tests/instructor/test_moodletime.py re-creates it from Moodle's sources) in
English and in Japanese; the filled worksheet is read back by the model of Moodle's importer."""

from __future__ import annotations

import csv
from datetime import timedelta

import pytest

from grader.course.clock import parse_time
from tests import moodle_fixtures as mf
from tests.conftest import shader
from tests.instructor.test_lms_moodle import bulk
from tests.instructor.test_moodletime import FORMATS, userdate

pytestmark = pytest.mark.egl

REF = shader("reference.frag")
DUE = parse_time("2027-01-15T23:59")  # Asia/Tokyo
ZONE = "Asia/Tokyo"


def _class(lang: str) -> list[mf.Student]:
    when = {201: DUE - timedelta(hours=3), 202: DUE, 203: DUE + timedelta(minutes=1),  # exactly at due is on time
            204: DUE + timedelta(days=1, minutes=1), 205: DUE + timedelta(days=9)}  # two days; past the floor
    return [mf.Student(uid, f"Student {uid}", {"/ggsample09.frag": REF},
                       modified=userdate(at, FORMATS[lang], ZONE, lang=lang)) for uid, at in when.items()]


def _grades(out) -> dict[str, dict]:
    with (out / "grades.csv").open(encoding="utf-8-sig") as fh:
        return {r["identifier"]: r for r in csv.DictReader(fh)}


@pytest.mark.parametrize("lang,names", [("en", {}), ("ja", {"Last modified (submission)": "最終更新日時 (提出)"})])
def test_late_work_is_penalised_from_the_worksheets_times(tmp_path, lang, names):
    """10 % per started day, floor 50 %: on time 100, one minute late 90, a day and a minute 80,
    nine days 50 (the floor); the worksheet gets the final grades on its scale, each comment and
    the report say how late, in the course's language."""
    students = _class(lang)
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(students)))
    (tmp_path / "worksheet.csv").write_bytes(mf.worksheet(students, names=names, maxgrade="10.00"))
    out = tmp_path / "out"
    bulk(tmp_path / "download.zip", "--out", out, "--worksheet", tmp_path / "worksheet.csv", "--due", "2027-01-15T23:59",
         "--late-penalty", "10", "--per", "day", "--late-floor", "50", "--lang", lang)
    got = _grades(out)
    assert {k: (r["score"], r["late_seconds"], r["penalty_points"], r["final_score"]) for k, r in got.items()} == {
        "201": ("100", "0", "0", "100"), "202": ("100", "0", "0", "100"), "203": ("100", "60", "10", "90"),
        "204": ("100", "86460", "20", "80"), "205": ("100", "777600", "50", "50")}
    assert got["204"]["submitted_at"] == "2027-01-17T00:00:00+09:00"  # the course's zone, with its offset
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=10.0, participants={s.uid for s in students})
    assert {uid: imported.grades[uid] for uid in range(201, 206)} == {201: 10.0, 202: 10.0, 203: 9.0, 204: 8.0, 205: 5.0}
    comment = imported.feedback[204]
    late = "1 日の遅れ" if lang == "ja" else "1 d late"  # 1 d 0 h 1 min: no empty unit
    assert late in comment, comment
    assert ("20 点減点" if lang == "ja" else "20 points off") in comment, comment
    assert "遅れ" not in imported.feedback[201] and "late" not in imported.feedback[201]
    report = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="late-policy"' in report and "2027-01-15 23:59 JST" in report and late in report


def test_a_time_it_cannot_read_is_refused_naming_the_row(tmp_path):
    students = _class("en")
    students[2].modified = "someday soon"
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(students)))
    (tmp_path / "worksheet.csv").write_bytes(mf.worksheet(students, maxgrade="10.00"))
    proc = bulk(tmp_path / "download.zip", "--out", tmp_path / "out", "--worksheet", tmp_path / "worksheet.csv",
                "--due", "2027-01-15T23:59", expect=2)
    assert "row 4 (Participant 203)" in proc.stderr and "'someday soon'" in proc.stderr, proc.stderr
    assert not (tmp_path / "out" / "grades.csv").exists()


def test_due_needs_the_worksheet_and_a_policy_needs_due(tmp_path):
    students = _class("en")
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(students)))
    proc = bulk(tmp_path / "download.zip", "--out", tmp_path / "out", "--due", "2027-01-15T23:59", expect=2)
    assert "--due needs --worksheet" in proc.stderr
    proc = bulk(tmp_path / "download.zip", "--out", tmp_path / "out", "--late-penalty", "10", expect=2)
    assert "need --due" in proc.stderr
