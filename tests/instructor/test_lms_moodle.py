"""The Moodle round trip through the real `grader bulk`: downloads and worksheets built by
Moodle's own rules (tests/moodle_fixtures.py), and the filled worksheet and the feedback ZIP read
back by models of Moodle's own importers. Every grade is checked in the row Moodle would put it."""

from __future__ import annotations

import csv
import html
import json
import subprocess
import sys
import tracemalloc
import zipfile
from decimal import ROUND_HALF_UP, Decimal

import pytest

from grader.engine.assignment import load as load_assignment
from grader.engine.result import Result
from grader.instructor.lms.registry import collect
from tests import moodle_fixtures as mf
from tests.conftest import ROOT, shader, variant

REF = shader("reference.frag")
STARTER = shader("starter.frag")
FLIPPED = shader("calibration/bad/b05_flipped_y.frag")
BROKEN = variant("normalize(h);", "normalize(nm);")  # a compile error on line 31
HIDDEN = tuple(c.name for c in load_assignment("ggsample09").spec.cases if not c.visible)  # never named to a student


def bulk(*args, expect: int = 0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", *map(str, args), "--timeout", "5"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == expect, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def scores(out) -> dict[str, dict]:
    with (out / "grades.csv").open(encoding="utf-8-sig") as fh:
        return {r["identifier"]: r for r in csv.DictReader(fh)}


def on_scale(score: str, maximum: float) -> float:
    """A 0-100 score on the worksheet's scale, rounded as Moodle shows it (2 decimals)."""
    return float((Decimal(repr(float(score) / 100 * maximum))).quantize(Decimal("0.01"), rounding=ROUND_HALF_UP))


def atto(source: bytes) -> str:
    """Source pasted into Moodle's Atto editor: one paragraph, a <br> per line, &nbsp; indentation."""
    lines = []
    for line in source.decode().splitlines():
        stripped = line.lstrip(" ")
        lines.append("&nbsp;" * (len(line) - len(stripped)) + html.escape(stripped, quote=False))
    return '<p dir="ltr" style="text-align: left;">' + "<br>".join(lines) + "</p>"


def nested_zip(members: dict[str, bytes]) -> bytes:
    return mf.zip_bytes(members)


# --- Moodle 4.1+, one folder per student, a macOS re-zip --------------------------------------------

CLASS_41 = [
    mf.Student(101, "Alice Smith", {"/ggsample09.frag": REF}),
    mf.Student(102, 'Ann "Nan" O\'Neil', {"/ggsample09.frag": REF, "/README.txt": b"my notes: void main() is below"}),
    mf.Student(103, "Bob Jones", onlinetext=atto(REF)),
    mf.Student(104, "Carol King", {"/work.zip": nested_zip({"work/ggsample09.frag": REF, "__MACOSX/work/._ggsample09.frag": b"\0\5"})}),
    mf.Student(105, "Dan Brown", {"/work.zip": nested_zip({"notes.txt": b"I forgot"})}),
    mf.Student(106, "Eve Adams", {"/a.frag": REF, "/b.frag": STARTER}),
    mf.Student(107, "Frank Moore", {"/ggsample09.frag": REF}, grade="7.50"),  # graded by hand in Moodle
    mf.Student(108, "Gina Lee", {"/ggsample09.frag": STARTER}),
    mf.Student(109, "Hank Hill", {"/ggsample09.frag": BROKEN}),
    mf.Student(110, "Jo_Ann Li", {"/GGSample09.FRAG": REF}),
    mf.Student(199, "Zed Absent"),  # in the worksheet, nothing in the download
]


@pytest.fixture(scope="module")
def moodle41(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("moodle41")
    download = mf.download_41(CLASS_41)
    (tmp / "download.zip").write_bytes(mf.zip_bytes(mf.macos_rezip(download, "ggsample09-Assignment 9-42")))
    (tmp / "worksheet.csv").write_bytes(mf.worksheet(CLASS_41, onlinetext=True, maxgrade="10.00"))
    out = tmp / "out"
    proc = bulk(tmp / "download.zip", "--out", out, "--worksheet", tmp / "worksheet.csv")
    return tmp, out, proc


@pytest.mark.egl
def test_41_grades_land_in_their_rows_on_the_worksheets_scale(moodle41):
    tmp, out, proc = moodle41
    got = scores(out)
    assert set(got) == {str(s.uid) for s in CLASS_41 if s.uid != 199}  # the macOS wrapper is no student
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=10.0, grades_now={107: 7.5},
                                participants={s.uid for s in CLASS_41})
    expect = {101: 10.0, 102: 10.0, 103: 10.0, 104: 10.0, 108: on_scale(got["108"]["score"], 10), 109: 0.0, 110: 10.0}
    assert {uid: imported.grades[uid] for uid in expect} == expect
    assert imported.updated == set(expect)  # 105, 106: blank, not 0; 107: kept; 199: untouched
    assert imported.grades[107] == 7.5 and 105 not in imported.grades and 106 not in imported.grades
    assert float(got["108"]["score"]) <= 5 < 100 == float(got["103"]["score"])  # the online text was GLSL
    assert "1 kept" in proc.stdout and "2 left blank" in proc.stdout and "1 left unchanged (Participant 199)" in proc.stdout


@pytest.mark.egl
def test_41_feedback_comments_say_what_was_wrong(moodle41):
    _, out, _ = moodle41
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=10.0, grades_now={107: 7.5})
    fb = imported.feedback
    assert "you submitted a ZIP (work.zip) without ggsample09.frag" in fb[105] and "No grade" in fb[105]
    assert "several shader files" in fb[106]
    assert "line 31: 'nm' undeclared" in fb[109] and fb[109].count("'nm' undeclared") == 1  # once, not per case
    assert "Grade:" not in fb[101] and "100/100" not in fb[101] and "sea-highlight:" in fb[101] and "hidden cases:" in fb[101]
    assert not any(h in fb[uid] for uid in fb for h in HIDDEN)  # hidden cases are never named
    assert "from inside work.zip" in fb[104] and "online text" in fb[103]
    assert fb[107] == ""  # a row whose grade was kept is left as it was
    assert all(v.startswith("<p>") for uid, v in fb.items() if v)  # HTML, as the comments editor stores it


@pytest.mark.egl
def test_41_every_other_byte_of_the_worksheet_is_kept(moodle41):
    tmp, out, _ = moodle41
    before, after = (tmp / "worksheet.csv").read_bytes(), (out / "worksheet.csv").read_bytes()
    rows_in = mf.php_fgetcsv_all(before.decode("utf-8-sig").strip(), ",")
    rows_out = mf.php_fgetcsv_all(after.decode("utf-8-sig").strip(), ",")
    header = rows_in[0]
    filled = {header.index("Grade"), header.index("Feedback comments")}
    assert after.startswith(b"\xef\xbb\xbf") and rows_out[0] == header and len(rows_out) == len(rows_in)
    for a, b in zip(rows_in, rows_out):
        assert len(a) == len(b) and [v for i, v in enumerate(a) if i not in filled] == [v for i, v in enumerate(b) if i not in filled]
    assert 'Ann "Nan" O\'Neil' in [r[1] for r in rows_out] and atto(REF) in [r[header.index("Online text")] for r in rows_out]
    untouched = [ln for ln in before.split(b"\n") if b"Participant 199" in ln or b"Participant 107" in ln]
    assert all(ln in after.split(b"\n") for ln in untouched)


@pytest.mark.egl
def test_41_feedback_zip_is_what_moodles_importer_reads(moodle41):
    _, out, proc = moodle41
    data = (out / "ggsample09-moodle-feedback.zip").read_bytes()
    got = mf.moodle_import_feedback_zip(data, {s.uid: [s.fullname] for s in CLASS_41})
    graded = [s for s in CLASS_41 if s.uid != 199]
    assert got == {s.fullname: ["/ggsample09-feedback.html"] for s in graded}
    with zipfile.ZipFile(out / "ggsample09-moodle-feedback.zip") as zf:
        alice = zf.read("Alice Smith_101_assignfeedback_file_/ggsample09-feedback.html").decode()
        dan = zf.read("Dan Brown_105_assignfeedback_file_/ggsample09-feedback.html").decode()
        ann = [n for n in zf.namelist() if "_102_" in n][0]
    assert alice.count("data:image/jpeg;base64,") >= 6 and "data:image/png;base64," in alice  # render, reference, diff
    assert "http://" not in alice and "https://" not in alice and not any(h in alice for h in HIDDEN)
    assert "No grade" in dan and "without ggsample09.frag" in dan
    assert ann.startswith("Ann Nan ONeil_102_")  # clean_filename took the quotes out, as in the download
    assert "Upload multiple feedback files in a zip" in " ".join(proc.stdout.split())  # as the terminal wrapped it


@pytest.mark.egl
@pytest.mark.browser
@pytest.mark.parametrize("width", [390, 1280])
def test_41_feedback_pages_read_on_a_phone(moodle41, browser, tmp_path, width):
    """The feedback files' pages as a student opens them on a phone and on a laptop: a viewport,
    nothing wider than the window, the pictures at the result page's size (their natural size on a
    laptop, the window's width on a phone), and a compile error's line marked in the source with
    its message and explanation beside it, each message once (Hank's BROKEN: line 31)."""
    _, out, _ = moodle41
    with zipfile.ZipFile(out / "ggsample09-moodle-feedback.zip") as zf:
        pages = {n.split("_")[1]: zf.read(n).decode() for n in zf.namelist()}
    result = Result.model_validate_json((out / "json" / "109.json").read_text())
    assert result.status.value == "compile_error" and [d.line for d in result.diagnostics] == [31, 31, 35]
    context = browser.new_context(viewport={"width": width, "height": 844})
    page = context.new_page()
    for uid in ("101", "109"):
        assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in pages[uid]
        (tmp_path / f"{uid}.html").write_text(pages[uid], encoding="utf-8")
        page.goto((tmp_path / f"{uid}.html").as_uri())
        assert page.evaluate("document.documentElement.scrollWidth") <= page.evaluate("window.innerWidth") == width
        if uid == "101":
            shown = page.eval_on_selector_all(".triple img", "els => els.map(e => [e.getBoundingClientRect().width, e.naturalWidth])")
            assert len(shown) == 9
            if width == 1280:
                assert all(natural <= w <= natural + 2 for w, natural in shown), shown  # natural size (and its border), as the result page
            else:
                assert all(width - 40 <= w <= width for w, _ in shown), shown  # the phone's width, as the result page
    assert page.eval_on_selector_all("tr.marked", "els => els.map(e => e.id)") == ["L31", "L35"]
    said = page.eval_on_selector_all("tr.said", "els => els.map(e => [e.dataset.line, e.querySelector('td.src').innerText])")
    assert [(line, text.split(": ", 1)[0]) for line, text in said] == [("31", "↑ error"), ("31", "↑ error"), ("35", "↑ warning")]
    body = page.locator("body").inner_text()
    for d, (_, text) in zip(result.diagnostics, said):
        assert d.message in text and body.count(d.message) == 1, d.message  # beside its line, and nowhere else
    assert result.diagnostics[0].explanation in said[0][1] and body.count(result.diagnostics[0].explanation) == 1
    assert page.locator("ul.messages").count() == 0  # every message has a line to sit on
    report = (out / "report.html").read_text(encoding="utf-8")  # the instructor's report reads on a phone too
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in report
    page.goto((out / "report.html").as_uri())
    assert page.evaluate("document.documentElement.scrollWidth") <= page.evaluate("window.innerWidth") == width
    context.close()


@pytest.mark.egl
def test_41_overwrite_and_missing_as_zero(moodle41):
    tmp, out, _ = moodle41
    proc = bulk(tmp / "download.zip", "--out", out, "--worksheet", tmp / "worksheet.csv", "--overwrite", "--missing-as-zero",
                "--resume")
    assert "1 overwritten" in proc.stdout and "0 left blank" in proc.stdout and "reused (--resume)" in proc.stdout
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=10.0, grades_now={107: 7.5})
    assert imported.grades[107] == 10.0 and 107 in imported.updated
    assert imported.grades[105] == 0.0 and imported.grades[106] == 0.0  # the course asked for zeros
    assert "without ggsample09.frag" in imported.feedback[105]


# --- Moodle 4.1+ group submissions, the worksheet saved again by Excel in cp932 -----------------------

TEAMS_41 = [
    mf.Student(5, "山田 太郎", {"/ggsample09.frag": REF}, group="Team A", groupid=7),
    mf.Student(6, "佐藤 花子", group="Team A", groupid=7),
    mf.Student(7, "鈴木 一郎", {"/ggsample09.frag": STARTER}, group="チーム_B", groupid=8),  # participant 7 is not group 7
    mf.Student(9, "田中 次郎", group="チーム_B", groupid=8),
    mf.Student(10, "高橋 三郎", {"/ggsample09.frag": FLIPPED}),  # in no group: "Default group"
    mf.Student(11, "伊藤 四郎"),
]


@pytest.mark.egl
def test_41_groups_give_every_member_the_groups_grade(tmp_path):
    download = mf.download_41(TEAMS_41, team=True)
    assert set(download) == {"Team A_7_assignsubmission_file/ggsample09.frag", "チーム B_8_assignsubmission_file/ggsample09.frag",
                             "Default group_assignsubmission_file/ggsample09.frag"}
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(download))
    sheet = mf.excel_resave(mf.worksheet(TEAMS_41, team=True), encoding="cp932")
    (tmp_path / "worksheet.csv").write_bytes(sheet)
    out = tmp_path / "out"
    proc = bulk(tmp_path / "download.zip", "--out", out, "--worksheet", tmp_path / "worksheet.csv", "--encoding", "cp932")
    got = scores(out)
    assert set(got) == {"7", "8", "Default group"}
    written = (out / "worksheet.csv").read_bytes()
    assert b"\r\n" in written and not written.startswith(b"\xef\xbb\xbf")  # still Excel's cp932 file
    imported = mf.moodle_import(written, maxgrade=100.0, encoding="cp932")
    team_a, team_b, default = float(got["7"]["score"]), float(got["8"]["score"]), float(got["Default group"]["score"])
    assert team_a == 100 and team_b <= 5 < default < 100
    assert imported.grades == {5: team_a, 6: team_a, 7: team_b, 9: team_b, 10: default, 11: default}
    assert "鈴木 一郎" in written.decode("cp932")
    feedback = mf.moodle_import_feedback_zip((out / "ggsample09-moodle-feedback.zip").read_bytes(),
                                             {7: ["山田 太郎", "佐藤 花子"], 8: ["鈴木 一郎", "田中 次郎"]})
    assert set(feedback) == {"山田 太郎", "佐藤 花子", "鈴木 一郎", "田中 次郎"}
    assert "no feedback file for Default group" in proc.stdout


# --- before 4.1: a folder per member ("<group>-<name>_<id>_assignsubmission_file_/"), ";" and "10,00" ---

TEAMS_40 = [
    mf.Student(21, "Ana_Maria Diaz", {"/ggsample09.frag": REF}, group="Grupo 1", groupid=3),
    mf.Student(22, "Luis Perez", group="Grupo 1", groupid=3),
    mf.Student(23, "Mia Roth", {"/ggsample09.frag": STARTER}, group="Grupo 2", groupid=4),
    mf.Student(24, "Noah Weber", {"/ggsample09.frag": FLIPPED, "/README.txt": b"read me"}),
]


@pytest.mark.egl
def test_pre41_group_members_and_a_semicolon_worksheet(tmp_path):
    download = mf.download_40(TEAMS_40, team=True)
    assert "Grupo 1-Ana Maria Diaz_21_assignsubmission_file_/ggsample09.frag" in download
    assert "Default group-Noah Weber_24_assignsubmission_file_/README.txt" in download
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(download))
    sheet = mf.excel_resave(mf.worksheet(TEAMS_40, team=True, maxgrade="10,00"), encoding="utf-8", delimiter=";", bom=True)
    (tmp_path / "worksheet.csv").write_bytes(sheet)
    out = tmp_path / "out"
    bulk(tmp_path / "download.zip", "--out", out, "--worksheet", tmp_path / "worksheet.csv")
    got = scores(out)
    assert set(got) == {"21", "22", "23", "24"}
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=10.0, separator=";")
    assert imported.grades == {21: 10.0, 22: 10.0, 23: on_scale(got["23"]["score"], 10), 24: on_scale(got["24"]["score"], 10)}
    rows = mf.php_fgetcsv_all((out / "worksheet.csv").read_bytes().decode("utf-8-sig").strip(), ";")
    assert rows[1][rows[0].index("Grade")] == "10,00"  # the worksheet's own decimal comma
    report = (out / "report.html").read_text(encoding="utf-8")
    copies = report[report.index('id="duplicates"'):].split("<h3>")[1]
    assert "Ana_Maria" not in copies and "Luis Perez" not in copies  # a group's shared files are no copies


# --- blind marking, flat files ("Download submissions in folders" off), and a second run ---------------

BLIND = [
    mf.Student(31, "Secret One", {"/ggsample09.frag": REF}),
    mf.Student(32, "Secret Two", {"/ggsample09.frag": STARTER, "/readme.txt": b"notes"}),
    mf.Student(33, "Secret Three", {"/ggsample09.frag": FLIPPED}),
]


@pytest.mark.egl
def test_blind_flat_download_then_a_rerun_removes_what_is_gone(tmp_path):
    download = mf.download_41(BLIND, blind=True, folders=False)
    assert "Participant_32_assignsubmission_file_readme.txt" in download
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(download))
    (tmp_path / "worksheet.csv").write_bytes(mf.worksheet(BLIND, blind=True))
    out = tmp_path / "out"
    proc = bulk(tmp_path / "download.zip", "--out", out, "--worksheet", tmp_path / "worksheet.csv", "--progress-every", "1")
    assert "graded 3/3" in proc.stderr and "entries/s" in proc.stderr  # progress lines for logs
    got = scores(out)
    imported = mf.moodle_import((out / "worksheet.csv").read_bytes(), maxgrade=100.0)
    assert imported.grades == {31: 100.0, 32: float(got["32"]["score"]), 33: float(got["33"]["score"])}
    assert got["31"]["full_name"] == "Participant 31" and "Secret" not in (out / "report.html").read_text()
    assert (out / "json" / "33.json").is_file() and any((out / "pictures" / "33").iterdir())
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    assert "json/33.json" in manifest and "grades.csv" in manifest

    (tmp_path / "download2.zip").write_bytes(mf.zip_bytes(mf.download_41(BLIND[:2], blind=True, folders=False)))
    bulk(tmp_path / "download2.zip", "--out", out, "--worksheet", tmp_path / "worksheet.csv", "--resume")
    assert not (out / "json" / "33.json").exists() and not (out / "pictures" / "33").exists()
    assert not (out / "thumbs" / "33.jpg").exists() and (out / "json" / "32.json").is_file()
    assert set(scores(out)) == {"31", "32"}
    with zipfile.ZipFile(out / "ggsample09-moodle-feedback.zip") as zf:
        assert not any("_33_" in n for n in zf.namelist())


# --- refusals, before anything is graded ---------------------------------------------------------------

def _small_download(tmp_path):
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(CLASS_41[:2])))
    return tmp_path / "download.zip"


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_worksheet_without_moodles_columns_is_refused(tmp_path):
    rows = mf.worksheet_rows(CLASS_41[:2])
    col = rows[0].index("Last modified (grade)")
    (tmp_path / "ws.csv").write_bytes("".join(mf.php_fputcsv(r[:col] + r[col + 1:]) for r in rows).encode())
    proc = bulk(_small_download(tmp_path), "--out", tmp_path / "out", "--worksheet", tmp_path / "ws.csv", expect=2)
    assert "Last modified (grade)" in proc.stderr and not (tmp_path / "out" / "grades.csv").exists()


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_scale_worksheet_is_refused_with_a_way_out(tmp_path):
    (tmp_path / "ws.csv").write_bytes(mf.worksheet(CLASS_41[:2], scale=["Poor", "Good", "Excellent"]))
    proc = bulk(_small_download(tmp_path), "--out", tmp_path / "out", "--worksheet", tmp_path / "ws.csv", expect=2)
    assert "scale" in proc.stderr and "Point" in proc.stderr


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_worksheet_of_another_class_exits_1(tmp_path):
    (tmp_path / "ws.csv").write_bytes(mf.worksheet([mf.Student(900, "Someone Else")]))
    proc = bulk(_small_download(tmp_path), "--out", tmp_path / "out", "--worksheet", tmp_path / "ws.csv", expect=1)
    assert "no row of ws.csv matches" in proc.stderr


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_a_file_that_is_no_zip_gets_a_message(tmp_path):
    (tmp_path / "grades.xlsx").write_bytes(b"not a zip at all")
    proc = bulk(tmp_path / "grades.xlsx", "--out", tmp_path / "out", expect=2)
    assert "is not a ZIP file or a folder" in proc.stderr


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_help_shows_flags_outputs_and_exit_codes():
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", "--help"], cwd=ROOT, capture_output=True, text=True,
                          env={**__import__("os").environ, "COLUMNS": "200"})
    assert proc.returncode == 0
    assert "<bool>" not in proc.stdout
    for word in ("--resume", "--overwrite", "--missing-as-zero", "--encoding", "grades.csv", "feedback.zip", "manifest.json",
                 "Exit codes", "130"):
        assert word in proc.stdout, word


# --- a big class: a PDF beside every shader, a lecture recording; the feedback ZIP streamed -------------

PDF = b"%PDF-1.7\n" + b"\0" * 3_600_000  # a 3.6 MB report (zeros: the download stays small)
PDF_CLASS = [mf.Student(1000 + i, f"Student {i}", {"/ggsample09.frag": REF, "/report.pdf": PDF}) for i in range(150)]
RECORDING = "Student 0_1000_assignsubmission_file/lecture.mp4"  # 608 MiB: over every limit


@pytest.fixture(scope="module")
def pdf_download(tmp_path_factory):
    """Moodle's download of 150 students, each with the shader and a 3.6 MB PDF (540 MB in all,
    more than the 512 MiB a download could once unpack to), and one with a 608 MiB recording."""
    path = tmp_path_factory.mktemp("pdfs") / "download.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, data in mf.download_41(PDF_CLASS).items():
            zf.writestr(name, data)
        with zf.open(RECORDING, "w", force_zip64=True) as fh:
            for _ in range(38):
                fh.write(bytes(16 * 1024 * 1024))
    return path


def test_files_beside_the_shader_are_never_read(pdf_download):
    """Choosing reads the shader of each entry and nothing else: 1.2 GB of PDFs and video in the
    download, a few MiB of memory at most, and nothing skipped (the recording, over every
    limit, is never opened, so it is over none)."""
    tracemalloc.start()
    try:
        got = collect(pdf_download, "ggsample09.frag")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(got.entries) == 150 and got.skipped == []
    assert all(e.chosen == "ggsample09.frag" and e.data == REF for e in got.entries)
    assert peak < 16 * 1024 * 1024, peak


def test_one_submission_too_large_to_look_into_leaves_the_rest(tmp_path):
    """The limit counts per submission: a student who zipped a whole project (1,100 notes, no
    shader) makes choosing read the start of each file, and past 64 MiB that submission is not
    graded, with a comment that says why; the student beside it is."""
    project = mf.zip_bytes({f"project/notes{i:04d}.txt": b"x" * 65_536 for i in range(1_100)}, level=1)
    students = [mf.Student(1, "Big Project", {"/project.zip": project}), mf.Student(2, "Fine Person", {"/ggsample09.frag": REF})]
    (tmp_path / "download.zip").write_bytes(mf.zip_bytes(mf.download_41(students)))
    got = {e.identifier: e for e in collect(tmp_path / "download.zip", "ggsample09.frag").entries}
    assert got["1"].data is None and str(got["1"].problem) == (
        "your submission is too large to look into (choosing its file would read more than 64 MiB); "
        "submit ggsample09.frag on its own")
    assert got["2"].data == REF

@pytest.mark.egl
def test_a_class_with_a_pdf_each_is_graded(pdf_download, tmp_path):
    out = tmp_path / "out"
    proc = bulk(pdf_download, "--out", out)
    got = scores(out)
    assert len(got) == 150 and {(r["status"], float(r["score"])) for r in got.values()} == {("graded", 100.0)}
    assert "150 entries: 150 graded" in proc.stdout
    assert "graded ggsample09.frag (of 3 file(s))" in got["1000"]["feedback"]


@pytest.mark.egl
def test_the_feedback_zip_is_streamed_to_its_file(moodle41, tmp_path):
    """The feedback pages go to the ZIP's file one at a time: ten times the entries, about the
    same peak memory (one page), where a ZIP built in memory holds every page. The pages are
    Alice's real ones (her graded result and pictures), one per participant."""
    from grader.instructor.bulk import pictures_of
    from grader.instructor.lms.base import ExportContext
    from grader.instructor.lms.moodle import MoodleFeedbackZipExporter
    from grader.instructor.run import Entry, Row, Summary

    _, out, _ = moodle41
    result = Result.model_validate_json((out / "json" / "101.json").read_text())
    pictures = pictures_of(out, "101")

    def peak(n: int) -> int:
        rows = [Row(Entry(str(2000 + i), f"Student {i}", "participant", chosen="ggsample09.frag", data=REF,
                          moodle_name=f"Student {i}", moodle_id=str(2000 + i)), result=result) for i in range(n)]
        ctx = ExportContext(Summary(rows, []), load_assignment("ggsample09"), tmp_path)
        ctx.shared["pictures_of"] = lambda key: pictures
        tracemalloc.start()
        try:
            MoodleFeedbackZipExporter().write(ctx)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    small, large = peak(30), peak(300)
    data = (tmp_path / "ggsample09-moodle-feedback.zip").read_bytes()
    assert len(data) > 300 * 50_000  # each page holds its pictures
    assert large - small < 2 * 1024 * 1024, (small, large)
    got = mf.moodle_import_feedback_zip(data, {2000 + i: [f"Student {i}"] for i in range(300)})
    assert got == {f"Student {i}": ["/ggsample09-feedback.html"] for i in range(300)}
