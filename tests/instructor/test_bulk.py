"""`grader bulk` on real Moodle downloads built from generated shaders."""

from __future__ import annotations

import csv
import io
import json
import stat
import subprocess
import sys
import zipfile
from html.parser import HTMLParser

import pytest

from grader.instructor.lms import moodle
from grader.instructor.lms.registry import collect
from tests import moodle_fixtures as mf
from tests.conftest import ENDLESS, ROOT, shader, variant

pytestmark = pytest.mark.egl

REF = shader("reference.frag")
LOOP = ENDLESS
COPY = REF.replace(b"// tangent-space normal from the normal map", b"// my own words here")

# (entry name, {file: bytes} or None for an empty folder, expected status)
CLASS = [
    ("Alice Smith_101_assignsubmission_file/", {"ggsample09.frag": REF}, "graded"),
    ("Bob Jones_102_assignsubmission_file_/", {"ggsample09.frag": shader("calibration/bad/b02_no_remap.frag")}, "graded"),
    ("Carol King_103_assignsubmission_file_", {"ggsample09.frag": shader("starter.frag")}, "graded"),  # flat
    ("Participant_104_assignsubmission_file/", {"ggsample09.frag": shader("calibration/bad/b05_flipped_y.frag")}, "graded"),
    ("Dan Brown_105_assignsubmission_file/", {"ggsample09.frag": REF, "notes.txt": b"I did it"}, "graded"),
    ("Eve Adams_106_assignsubmission_file/", {"a.frag": REF, "b.frag": REF}, "rejected"),
    ("Frank Moore_107_assignsubmission_file/", None, "rejected"),
    ("Gina Lee_108_assignsubmission_file/", {"ggsample09.frag": bytes(range(256)) * 4}, "rejected"),
    ("Hank Hill_109_assignsubmission_file/", {"ggsample09.frag": LOOP}, "timeout"),
    ("Ivy Chen_110_assignsubmission_file/", {"ggsample09.frag": COPY}, "graded"),
    ("Team Rocket_5001_assignsubmission_file/", {"ggsample09.frag": variant("normalize(h);", "normalize(nm);")}, "compile_error"),
    ("Jack Big_111_assignsubmission_file/", {"ggsample09.frag": REF + b"//" + b"x" * 2_000_000}, "rejected"),
]


def build_zip(path, evil: bool = True):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, files, _ in CLASS:
            if files is None:
                zf.writestr(zipfile.ZipInfo(name), b"")
                continue
            for fname, data in files.items():
                zf.writestr(name + fname, data)
        if evil:
            zf.writestr("../evil.frag", REF)
            zf.writestr("/abs/evil.frag", REF)
            link = zipfile.ZipInfo("Link Man_112_assignsubmission_file/ggsample09.frag")
            link.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(link, "/etc/passwd")


WORKSHEET_HEADER = ["Identifier", "Full name", "Email address", "Status", "Grade", "Maximum Grade",
                    "Grade can be changed", "Last modified (submission)", "Last modified (grade)", "Feedback comments"]


def build_worksheet(path, header=WORKSHEET_HEADER):
    rows = [[f"Participant {pid}", name, f"{pid}@example.org", "Submitted for grading", "", "100.00", "Yes", "", "", ""]
            for pid, name in [(101, "Alice Smith"), (102, "Bob Jones"), (104, "Hidden Student"), (109, "Hank Hill"), (199, "Zed Absent")]]
    buf = io.StringIO()
    csv.writer(buf).writerows([header, *rows])
    path.write_bytes(b"\xef\xbb\xbf" + buf.getvalue().encode("utf-8"))


def run_bulk(*args):
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", *map(str, args), "--timeout", "3"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


class _Ids(HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids, self.imgs = set(), 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "img" and a.get("src", "").startswith("data:image/jpeg;base64,"):
            self.imgs += 1


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bulk")
    zpath = tmp / "ggsample09-download.zip"
    build_zip(zpath)
    build_worksheet(tmp / "worksheet.csv")
    out = tmp / "out"
    stdout = run_bulk(zpath, "--out", out, "--worksheet", tmp / "worksheet.csv", "--gradescope")
    return tmp, out, stdout


def test_grades_csv_has_every_entry_with_the_right_verdict(graded):
    _, out, stdout = graded
    rows = {r["identifier"]: r for r in csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig"))}
    expected = {name.split("_")[1]: status for name, _, status in CLASS}
    assert {k: rows[k]["status"] for k in expected} == expected
    assert float(rows["101"]["score"]) == 100 and rows["101"]["full_name"] == "Alice Smith"
    assert rows["104"]["full_name"] == "Participant 104"
    assert float(rows["103"]["score"]) <= 5
    assert "several shader files" in rows["106"]["feedback"] and "no files" in rows["107"]["feedback"]
    assert "graded ggsample09.frag (of 2 file(s))" in rows["105"]["feedback"]
    assert "line 31" in rows["5001"]["feedback"]
    assert "hidden" not in rows["102"]["feedback"] or "hidden case" in rows["102"]["feedback"]
    assert "112" not in rows  # the symlink was skipped
    assert "skipped ../evil.frag: unsafe path" in stdout and "symbolic link" in stdout


def test_per_student_json_is_the_grade_json(graded):
    _, out, _ = graded
    alice = json.loads((out / "json" / "101.json").read_text())
    assert alice["status"] == "graded" and alice["score"] == 100 and alice["assets"] == "builtin"
    assert {"assignment", "status", "score", "max_score", "flags", "diagnostics", "cases", "elapsed_s"} <= set(alice)
    assert json.loads((out / "json" / "109.json").read_text())["status"] == "timeout"
    gs = json.loads((out / "gradescope" / "102" / "results.json").read_text())
    cases = [t for t in gs["tests"] if t["name"] != "Compiles and links"]
    assert 0 < gs["score"] < 100 and len(cases) == len(alice["cases"])
    assert {t["visibility"] for t in gs["tests"]} == {"visible", "hidden"}  # hidden cases are never shown
    hidden = [c["name"] for c in alice["cases"] if not c["visible"]]
    assert not any(name in json.dumps(gs) for name in hidden)


def test_worksheet_filled_keeping_columns_rows_and_header(graded):
    tmp, out, stdout = graded
    raw = (out / "worksheet.csv").read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf")
    rows = list(csv.reader(io.StringIO(raw.decode("utf-8-sig"))))
    assert rows[0] == WORKSHEET_HEADER and len(rows) == 6
    by_id = {r[0]: r for r in rows[1:]}
    # the comment says how the grade was reached, not the grade beside it again (issue 33)
    assert by_id["Participant 101"][4] == "100.00" and "12 of 12 points" in by_id["Participant 101"][9]
    assert "100/100" not in by_id["Participant 101"][9] and "100 / 100" not in by_id["Participant 101"][9]
    assert by_id["Participant 109"][4] == "0.00" and "timeout" in by_id["Participant 109"][9]
    assert by_id["Participant 199"][4] == "" and by_id["Participant 199"][1] == "Zed Absent"  # unmatched, unchanged
    assert "1 left unchanged (Participant 199)" in stdout


def test_report_html_parses_and_references_every_student(graded):
    _, out, _ = graded
    text = (out / "report.html").read_text(encoding="utf-8")
    p = _Ids()
    p.feed(text)
    for name, _, _ in CLASS:
        assert f"row-{name.split('_')[1]}" in p.ids, name
    assert {"histogram", "compile-errors", "timeouts", "duplicates", "students"} <= p.ids
    assert p.imgs >= 2 * 7  # thumbnails beside the reference for graded entries
    assert "http://" not in text and "https://" not in text  # self-contained
    dup = text[text.index('id="duplicates"'):]
    assert "Alice Smith (101)" in dup.split("<h3>")[1] and "Ivy Chen (110)" in dup.split("<h3>")[1]


def test_resume_skips_what_is_already_graded(graded):
    tmp, out, _ = graded
    stdout = run_bulk(tmp / "ggsample09-download.zip", "--out", out, "--resume")
    assert "reused (--resume)" in stdout
    assert f"{len(CLASS) - 2} reused" in stdout  # the two entries with no file to pick are judged again (instantly)


@pytest.mark.parametrize("form", ["new", "old"])
def test_unpacked_folder_forms(tmp_path, form):
    src = tmp_path / "unpacked"
    for pid, data in [(201, REF), (202, shader("starter.frag"))]:
        folder = src / (f"Student {pid}_{pid}_assignsubmission_file" + ("_" if form == "old" else ""))
        folder.mkdir(parents=True)
        (folder / "ggsample09.frag").write_bytes(data)
    out = tmp_path / "out"
    run_bulk(src, "--out", out)
    rows = {r["identifier"]: r for r in csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig"))}
    assert float(rows["201"]["score"]) == 100 and float(rows["202"]["score"]) <= 5


def test_plain_folder_of_frag_files(tmp_path):
    src = tmp_path / "class"
    src.mkdir()
    (src / "alice.frag").write_bytes(REF)
    (src / "bob.frag").write_bytes(b"")
    out = tmp_path / "out"
    run_bulk(src, "--out", out)
    rows = {r["identifier"]: r for r in csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig"))}
    assert rows["alice"]["status"] == "graded" and rows["bob"]["status"] == "rejected"


def test_zip_bomb_members_are_capped(tmp_path):
    zpath = tmp_path / "bomb.zip"
    with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("Bomb Person_301_assignsubmission_file/ggsample09.frag", b"\0" * (moodle.MAX_MEMBER_BYTES + 10))
        zf.writestr("Fine Person_302_assignsubmission_file/ggsample09.frag", REF)
    got = collect(zpath, "ggsample09.frag")
    assert any("over" in s for s in got.skipped)
    assert [e.identifier for e in got.entries if e.data] == ["302"]


def test_japanese_worksheet_header(tmp_path):
    # Moodle's Japanese pack (projectestac/moodle-langpacks ja/assign.php, ja/moodle.php,
    # ja/assignfeedback_comments.php; MOODLE_31_STABLE to 4.5), in gradingtable.php's order
    header = ["ID", "フルネーム", "メールアドレス", "ステータス", "評点", "最大評点", "評点変更可",
              "最終更新日時 (提出)", "最終更新日時 (評定)", "フィードバックコメント"]
    build_worksheet(tmp_path / "ws.csv", header)
    ws = moodle.read_worksheet(tmp_path / "ws.csv")
    assert ws.roles == {"identifier": 0, "fullname": 1, "email": 2, "status": 3, "grade": 4, "maxgrade": 5,
                        "canchange": 6, "submitted": 7, "modified": 8, "feedback": 9}
    assert ws.recognised_by == "names"
    assert [ws.participant(i) for i in range(len(ws.rows))] == ["101", "102", "104", "109", "199"]
    ws.set(0, "grade", "87.50")
    ws.set(0, "feedback", "よくできました")
    (tmp_path / "out.csv").write_bytes(ws.render())
    rows = list(csv.reader(io.StringIO((tmp_path / "out.csv").read_text(encoding="utf-8-sig"))))
    assert rows[0] == header
    assert rows[1][4] == "87.50" and rows[1][9] == "よくできました"


def test_ctrl_c_leaves_consistent_partial_output_and_resume_finishes(tmp_path):
    import signal
    import time

    src = tmp_path / "class"
    src.mkdir()
    for i in range(80):  # distinct files, so nothing is shared
        (src / f"s{i:03d}.frag").write_bytes(REF + f"// student {i}\n".encode())
    out = tmp_path / "out"
    # Ctrl-C as a terminal sends it. A test run started in the background (`cmd &` in a script)
    # inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler: the child
    # installs it before it runs `python -m grader.cli`.
    as_from_a_terminal = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
                          "runpy.run_module('grader.cli', run_name='__main__', alter_sys=True)")
    proc = subprocess.Popen([sys.executable, "-c", as_from_a_terminal, "bulk", str(src), "--out", str(out), "--jobs", "1"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and len(list((out / "json").glob("*.json"))) < 5:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    rows = list(csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig")))
    assert len(rows) == 80
    done = [r for r in rows if r["status"] == "graded"]
    assert 5 <= len(done) < 80
    assert all(r["status"] in ("graded", "not graded (interrupted)") for r in rows)
    for path in (out / "json").glob("*.json"):
        assert json.loads(path.read_text())["status"] == "graded"  # every file written is whole
    assert "interrupted" in (out / "report.html").read_text()
    stdout = run_bulk(src, "--out", out, "--resume")
    rows = list(csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig")))
    assert all(r["status"] == "graded" and float(r["score"]) == 100 for r in rows)
    import re

    reused = int(re.search(r"(\d+) reused", stdout).group(1))
    assert reused >= len(done)  # everything graded before Ctrl-C was kept, not graded again


def test_a_folder_with_names_that_are_not_utf8_writes_every_output(tmp_path):
    """A class zipped on Japanese Windows (cp932 names, no UTF-8 flag) and unpacked by a tool
    that keeps the names' bytes: every entry is graded and every output written, each name
    decoded as cp932, or shown with its byte escaped when it is no cp932."""
    japanese = {"山田太郎.frag": REF, "ソース.frag": shader("starter.frag"), b"k\xffk.frag": REF}
    mf.unpack_keeping_bytes(mf.explorer_zip(japanese), tmp_path / "class")
    out = tmp_path / "out"
    stdout = run_bulk(tmp_path / "class", "--out", out, "--gradescope")
    rows = {r["identifier"]: r for r in csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig"))}
    assert {k: (r["status"], r["file"]) for k, r in rows.items()} == {
        "山田太郎": ("graded", "山田太郎.frag"), "ソース": ("graded", "ソース.frag"), "k\\xffk": ("graded", "k\\xffk.frag")}
    assert float(rows["山田太郎"]["score"]) == 100 and float(rows["ソース"]["score"]) <= 5
    assert sorted(p.name for p in (out / "json").iterdir()) == ["k_xffk.json", "ソース.json", "山田太郎.json"]
    assert json.loads((out / "gradescope" / "ソース" / "results.json").read_text(encoding="utf-8"))["score"] <= 5
    assert "ソース" in (out / "report.html").read_text(encoding="utf-8") and "3 entries: 3 graded" in stdout


def test_identifiers_that_share_their_first_100_characters_keep_their_own_files(tmp_path):
    """Two students whose file names share 100 characters: each has its own JSON and results.json,
    named by the cut name and ten hex digits of the full identifier's SHA-256."""
    import hashlib

    src = tmp_path / "class"
    src.mkdir()
    alice, bob = "s" * 100 + "-alice", "s" * 100 + "-bob"
    (src / f"{alice}.frag").write_bytes(REF)
    (src / f"{bob}.frag").write_bytes(shader("starter.frag"))
    out = tmp_path / "out"
    run_bulk(src, "--out", out, "--gradescope")
    rows = {r["identifier"]: r for r in csv.DictReader((out / "grades.csv").open(encoding="utf-8-sig"))}
    keys = {who: "s" * 89 + "-" + hashlib.sha256(who.encode()).hexdigest()[:10] for who in (alice, bob)}
    assert sorted(p.name for p in (out / "json").iterdir()) == sorted(f"{k}.json" for k in keys.values())
    for who, key in keys.items():
        mine = json.loads((out / "json" / f"{key}.json").read_text())
        assert (mine["source_sha256"], mine["score"]) == (rows[who]["source_sha256"], float(rows[who]["score"]))
        assert json.loads((out / "gradescope" / key / "results.json").read_text())["score"] == round(mine["score"], 2)
    assert float(rows[alice]["score"]) == 100 and float(rows[bob]["score"]) <= 5


def test_a_small_class_starts_only_the_workers_its_gradings_pay_for(tmp_path):
    """Three files are graded on one worker (a worker's start costs as much as 15-20 gradings),
    with the grades they get on the pool's default and on two workers by --jobs."""
    from grader.instructor import bulk

    src = tmp_path / "class"
    src.mkdir()
    for i, name in enumerate(("reference.frag", "starter.frag", "calibration/bad/b05_flipped_y.frag")):
        (src / f"s{i}_ggsample09.frag").write_bytes(shader(name))
    auto = bulk.run(src, "ggsample09", tmp_path / "auto")
    two = bulk.run(src, "ggsample09", tmp_path / "two", jobs=2)
    assert (auto.workers, two.workers) == (1, 2)
    grades = [{r.key: (r.result.status.value, r.result.score) for r in s.rows} for s in (auto, two)]
    assert grades[0] == grades[1] and len(grades[0]) == 3
    assert sorted(status for status, _ in grades[0].values()) == ["graded"] * 3
    assert sorted(score for _, score in grades[0].values())[-1] == 100.0
