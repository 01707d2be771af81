"""``grader export moodle`` (issue 33): the service's final grades into a grading worksheet that
Moodle downloaded, in English and in Japanese, read back by the model of Moodle's importer
(tests/moodle_fixtures.py). The data directory is a real one: a roster, submissions graded by a
real worker pool through the service's dispatcher, a schedule with a late penalty and an
override; the command runs as a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta

import pytest

from grader.course import rules
from grader.course import settings as course_settings
from grader.service.dispatcher import GradingService
from grader.service.store import Store
from grader.settings import Settings
from tests import moodle_fixtures as mf
from tests.conftest import ROOT, shader, variant
from tests.instructor.test_bulk_japanese import COLUMNS

pytestmark = pytest.mark.egl

REF = shader("reference.frag")
STARTER = shader("starter.frag")
BROKEN = variant("normalize(h);", "normalize(nm);")  # a compile error on line 31
DUE = datetime(2027, 1, 15, 14, 59, tzinfo=UTC)  # 2027-01-15 23:59 in Tokyo
# (participant, student id, name, e-mail, source, submitted at); s5 on the roster submitted nothing
CLASS = [(501, "s1", "山田 太郎", "s1@example.ac.jp", REF, DUE - timedelta(hours=2)),
         (502, "s2", "佐藤 花子", "hanako@example.ac.jp", REF, DUE + timedelta(hours=30)),  # 2 started days late: -20
         (503, "s3", "鈴木 一郎", "s3@example.ac.jp", STARTER, DUE - timedelta(hours=1)),  # overridden: 75
         (504, "s4", "田中 次郎", "S4@Example.ac.jp", BROKEN, DUE - timedelta(hours=3)),  # compile error: 0
         (505, "s5", "高橋 三郎", "s5@example.ac.jp", None, None)]


@pytest.fixture(scope="module")
def data(tmp_path_factory, pool):
    root = tmp_path_factory.mktemp("export") / "data"
    settings = Settings(data_dir=root, timezone="Asia/Tokyo")
    store = Store(root)
    course_settings.save(root, language="ja", timezone="Asia/Tokyo")
    store.set_schedule("ggsample09", rules.Schedule(due=DUE, late_penalty=10, per="day", late_floor=50), "teacher")
    service = GradingService(settings, store, pool=pool)
    service.start()
    try:
        sids = [service.submit(store.upsert_user(sid, name, email), "ggsample09", src, "ggsample09.frag", at=at).id
                for _, sid, name, email, src, at in CLASS if src is not None]
        store.upsert_user("s5", "高橋 三郎", "s5@example.ac.jp")
        deadline = time.monotonic() + 120
        while not all(store.get(s).state == "done" for s in sids):
            assert time.monotonic() < deadline, [store.get(s).state for s in sids]
            time.sleep(0.2)
    finally:
        service.stop()
    store.set_override("s3", "ggsample09", 75, "口頭試問", "teacher")
    assert [store.get(s).score for s in sids][:2] == [100, 100] and store.get(sids[3]).status == "compile_error"
    store.close()
    return root


def _export(tmp_path, data, lang: str) -> subprocess.CompletedProcess:
    students = [mf.Student(uid, name, {"/ggsample09.frag": b"x"} if src else {}, email=email)
                for uid, _, name, email, src, _ in CLASS]
    students.append(mf.Student(506, "Zed Other", email="zed@example.org"))  # in Moodle, not in the service
    (tmp_path / "ws.csv").write_bytes(mf.worksheet(students, lang=lang, maxgrade="10.00"))
    return subprocess.run([sys.executable, "-m", "grader.cli", "export", "moodle", "--worksheet", str(tmp_path / "ws.csv"),
                           "--out", str(tmp_path / "out"), "--data", str(data)], cwd=ROOT, capture_output=True,
                          text=True, env={**os.environ, "GRADER_LANGUAGE": ""}, timeout=120)


@pytest.mark.parametrize("moodle_lang", ["en", "ja"])
def test_export_moodle_fills_the_worksheet_with_the_services_final_grades(tmp_path, data, moodle_lang):
    proc = _export(tmp_path, data, moodle_lang)
    assert proc.returncode == 0, proc.stderr
    written = (tmp_path / "out" / "ws.csv").read_bytes()
    assert written.startswith(b"\xef\xbb\xbf") and written.splitlines()[0] == \
        (tmp_path / "ws.csv").read_bytes().splitlines()[0]  # Moodle's own header, in its language
    imported = mf.moodle_import(written, maxgrade=10.0, columns=COLUMNS[moodle_lang],
                                hiddenuser=mf.PACK[moodle_lang]["hiddenuser"])
    # 100; 100 two started days late (-20); the override; the compile error's 0; nothing for s5 and Zed
    assert imported.grades == {501: 10.0, 502: 8.0, 503: 7.5, 504: 0.0}
    fb = imported.feedback
    assert "1 日 6 時間の遅れ：20 点減点（減点前 100 点）" in fb[502], fb[502]  # the course's language, not Moodle's
    assert "口頭試問" in fb[503] and "コンパイルエラー" in fb[504] and "31 行目" in fb[504]
    assert "評点なし" in fb[505] and fb[506] == ""
    assert "4 rows filled, 1 left blank, 0 kept, 0 locked, 1 rows of no student here" in proc.stdout, proc.stdout
