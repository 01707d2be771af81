"""The LMS pieces on their own (no rendering): the worksheet's CSV against PHP's fputcsv and
fgetcsv as tests/moodle_fixtures.py models them, online text, choosing the file, entry names,
feedback-folder names against Moodle's importer, the results.json fields, names that are not
UTF-8 and the names of each entry's files."""

from __future__ import annotations

import hashlib

import pytest

from grader.engine import metrics
from grader.engine.result import CaseResult, Diagnostic, Result, Status
from grader.instructor import bulk, feedback
from grader.instructor.lms import gradescope, moodle, worksheet
from grader.instructor.lms.onlinetext import html_to_text
from grader.instructor.lms.pick import pick
from grader.instructor.lms.registry import collect
from grader.instructor.run import Entry
from tests import moodle_fixtures as mf

TRICKY = ["plain", "with space", 'say "hi"', "a,b", "semi;colon", "tab\there", "two\nlines", "back\\slash",
          'esc\\"aped', "", "Participant 101", '<p dir="ltr" style="text-align: left;">x&nbsp;&lt; 1</p>', "日本語 テスト"]


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_cells_are_written_as_fputcsv_writes_them(delimiter):
    for value in TRICKY:
        assert worksheet.encode_cell(value, delimiter) == mf.php_fputcsv([value], delimiter, eol="")


@pytest.mark.parametrize("delimiter", [",", ";"])
def test_the_tokenizer_reads_what_fgetcsv_reads(delimiter):
    text = "".join(mf.php_fputcsv(row, delimiter) for row in [TRICKY, list(reversed(TRICKY)), ["", "", "x"]])
    ours = [r.values() for r in worksheet.tokenize(text, delimiter)]
    assert ours == mf.php_fgetcsv_all(text.strip("\n"), delimiter)
    # odd quoting Excel and hand edits produce: text after a closing quote, space before an opening one
    odd = 'a, "b c"  ,"d"e,"f""g"\n'
    assert [r.values() for r in worksheet.tokenize(odd, ",")] == mf.php_fgetcsv_all(odd.strip("\n"), ",")


def test_render_changes_only_the_filled_cells(tmp_path):
    students = [mf.Student(1, 'Quote "Q" Person', onlinetext='<p dir="ltr">void main() {}</p>'), mf.Student(2, "Two")]
    raw = mf.worksheet(students, onlinetext=True)
    (tmp_path / "w.csv").write_bytes(raw)
    ws = worksheet.read(tmp_path / "w.csv")
    ws.set(0, "grade", "12.50")
    ws.set(0, "feedback", "<p>a \"quoted\" comment, with a comma</p>")
    out = ws.render()
    rows_in, rows_out = (mf.php_fgetcsv_all(b.decode("utf-8-sig").strip(), ",") for b in (raw, out))
    g, f = rows_in[0].index("Grade"), rows_in[0].index("Feedback comments")
    assert rows_out[1][g] == "12.50" and rows_out[1][f] == "<p>a \"quoted\" comment, with a comma</p>"
    assert [r[:g] + r[g + 1:f] + r[f + 1:] for r in rows_in] == [r[:g] + r[g + 1:f] + r[f + 1:] for r in rows_out]
    assert raw.split(b"\n")[2] == out.split(b"\n")[2]  # the row not filled, byte for byte


@pytest.mark.parametrize("encoding,bom", [("utf-8", True), ("utf-8", False), ("cp932", False)])
def test_worksheet_encodings_round_trip(tmp_path, encoding, bom):
    students = [mf.Student(1, "山田 太郎"), mf.Student(2, "Ann O'Neil")]
    data = mf.excel_resave(mf.worksheet(students), encoding=encoding, bom=bom)
    (tmp_path / "w.csv").write_bytes(data)
    ws = worksheet.read(tmp_path / "w.csv")
    assert ws.cell(0, "fullname") == "山田 太郎" and ws.participant(1) == "2"
    ws.set(0, "feedback", "<p>よくできました — ok</p>")
    out = ws.render()
    assert out.startswith(b"\xef\xbb\xbf") == bom and out.count(b"\r\n") == data.count(b"\r\n")
    text = out.decode(encoding)
    assert "よくできました" in text and ("—" in text or "&#8212;" in text)


def test_required_columns_and_scales(tmp_path):
    rows = mf.worksheet_rows([mf.Student(1, "A")])
    (tmp_path / "no_id.csv").write_text("".join(mf.php_fputcsv(r[1:]) for r in rows))
    with pytest.raises(worksheet.WorksheetError, match="Identifier"):
        worksheet.read(tmp_path / "no_id.csv")
    (tmp_path / "scale.csv").write_bytes(mf.worksheet([mf.Student(1, "A")], scale=["No", "Yes"]))
    with pytest.raises(worksheet.WorksheetError, match="scale"):
        worksheet.read(tmp_path / "scale.csv")
    bad = rows + [["Participant 2", "B"]]
    (tmp_path / "ragged.csv").write_text("".join(mf.php_fputcsv(r) for r in bad))
    with pytest.raises(worksheet.WorksheetError, match="csvweirdcolumns"):
        worksheet.read(tmp_path / "ragged.csv")


def test_points_on_the_worksheets_scale():
    assert moodle.points(85.0, 100, "10.00") == ("8.50", "10.00")
    assert moodle.points(66.666, 100, "10.00") == ("6.67", "10.00")
    assert moodle.points(100.0, 100, "10,00") == ("10,00", "10,00")
    assert moodle.points(100.0, 100, "20") == ("20", "20")
    assert moodle.points(42.0, 100, None) == ("42.00", None)


def test_online_text_as_the_browser_shows_it():
    src = "uniform sampler2D color;\n\nvoid main() {\n  if (a < b && c > d) fc = vec4(1.0);\n}\n"
    atto = '<p dir="ltr" style="text-align: left;">uniform sampler2D color;<br><br>void main() {<br>&nbsp;&nbsp;if (a &lt; b &amp;&amp; c &gt; d) fc = vec4(1.0);<br>}<br></p>'  # noqa: E501
    assert html_to_text(atto) == src
    tiny = "<p>uniform sampler2D color;</p>\n<p>&nbsp;</p>\n<p>void main() {</p>\n<p>&nbsp; if (a &lt; b &amp;&amp; c &gt; d) fc = vec4(1.0);</p>\n<p>}</p>"  # noqa: E501
    assert [ln.strip() for ln in html_to_text(tiny).splitlines()] == [ln.strip() for ln in src.splitlines()]
    plain = "uniform sampler2D color;<br />\n<br />\nvoid main() {<br />\n  x;<br />\n}"
    assert html_to_text(plain).count("\n") == 5
    assert html_to_text("<pre>a\n\nb</pre>") == "a\n\nb\n"


def test_choosing_the_file():
    frag = b"void main() { }\n"
    assert pick({"ggsample09.frag": frag, "README.txt": b"void main() in prose"}, "ggsample09.frag").chosen == "ggsample09.frag"
    assert pick({"GGSample09.FRAG": frag}, "ggsample09.frag").chosen == "GGSample09.FRAG"
    assert pick({"ggsample09.frag.txt": frag}, "ggsample09.frag").chosen == "ggsample09.frag.txt"
    assert pick({"mine.glsl": frag, "README.txt": b"hello"}, "ggsample09.frag").chosen == "mine.glsl"
    assert str(pick({"README.txt": b"hello"}, "ggsample09.frag").problem).startswith("no shader file among README.txt")
    inner = mf.zip_bytes({"hw/ggsample09.frag": frag, "__MACOSX/hw/._ggsample09.frag": b"\0"})
    got = pick({"hw.zip": inner}, "ggsample09.frag")
    assert got.chosen == "hw.zip/hw/ggsample09.frag" and got.data == frag
    zipped = pick({"hw.zip": mf.zip_bytes({"a.txt": b"x"})}, "ggsample09.frag").problem
    assert str(zipped) == "you submitted a ZIP (hw.zip) without ggsample09.frag"
    assert zipped.render("ja") == "ZIP（hw.zip）を提出しましたが、ggsample09.frag が入っていません"  # the course's language
    assert "several shader files" in str(pick({"a.frag": frag, "b.frag": frag}, "ggsample09.frag").problem)
    online = mf.onlinetext_html("<p>void main() {<br>}</p>")
    assert pick({}, "ggsample09.frag", onlinetext=online).data == b"void main() {\n}\n"


def test_entry_names_as_importziplib_splits_them():
    assert moodle.parse_name("Alice Smith_101_assignsubmission_file") == moodle.NameParts("Alice Smith", "101", "file", None)
    assert moodle.parse_name("Alice Smith_101_assignsubmission_file_").rest == ""
    assert moodle.parse_name("Alice Smith_101_assignsubmission_file_my_file.frag").rest == "my_file.frag"
    assert moodle.parse_name("Default group_assignsubmission_onlinetext") == moodle.NameParts("Default group", None, "onlinetext", None)
    assert moodle.parse_name("ggsample09-Assignment 9-42") is None and moodle.parse_name("__MACOSX") is None


def test_feedback_folders_are_what_the_importer_takes():
    entries = [Entry("101", "Alice", "participant", moodle_name="Alice Smith", moodle_id="101"),
               Entry("7", "Team A", "group", moodle_name="Team A", moodle_id="7"),
               Entry("104", "Participant 104", "blind", moodle_name="Participant", moodle_id="104")]
    files = {f"{moodle.feedback_folder(e)}/fb.html": b"x" for e in entries}
    got = mf.moodle_import_feedback_zip(mf.zip_bytes(files), {101: ["alice"], 7: ["a1", "a2"], 104: ["p"]})
    assert got == {"alice": ["/fb.html"], "a1": ["/fb.html"], "a2": ["/fb.html"], "p": ["/fb.html"]}
    assert moodle.feedback_folder(Entry("Default group", "Default group", "group", moodle_name="Default group")) is None


def test_results_json_has_the_specs_fields_and_hides_hidden_cases():
    graded = Result(assignment="a", status=Status.graded, score=80, max_score=100,
                    cases=[CaseResult(name="front", visible=True, score=1.0, ssim=0.99),
                           CaseResult(name="secret-case", visible=False, score=0.6, ssim=0.7)])
    body = gradescope.results_json(graded, "80/100", execution_time=1.234)
    assert body["score"] == 80 and body["execution_time"] == 1.23 and body["output"] == "80/100"
    for t in body["tests"]:
        assert {"name", "score", "max_score", "status", "output", "visibility"} <= set(t)
        assert t["status"] in ("passed", "failed") and t["visibility"] in ("visible", "hidden")
    assert "secret-case" not in str(body) and sum(t["max_score"] for t in body["tests"]) == 100
    broken = Result(assignment="a", status=Status.compile_error, max_score=100,
                    diagnostics=[Diagnostic(line=31, message="'nm' undeclared")])
    body = gradescope.results_json(broken, "compile error")
    assert body["score"] == 0 and str(body).count("line 31") == 1 and body["tests"][0]["status"] == "failed"


def test_per_case_points_reach_gradescope_and_the_feedback():
    """A result whose cases carry their earned points (each case ramped on its own): the tests
    score those points, out of shares that add up to max_score, and the feedback text says them;
    the student's copy keeps a hidden case's points and nothing else."""
    cases = [CaseResult(name="front", visible=True, score=0.99, ssim=0.995, weight=1.0, points=33.34, max_points=33.34),
             CaseResult(name="side", visible=True, score=0.5, ssim=0.8, weight=1.0, points=16.67, max_points=33.33),
             CaseResult(name="secret-case", visible=False, score=0.3, ssim=0.7, weight=1.0, points=9.26, max_points=33.33)]
    graded = Result(assignment="a", status=Status.graded, score=59.27, max_score=100, cases=cases)
    body = gradescope.results_json(graded, "59.27/100")
    tests = body["tests"][1:]
    assert [(t["score"], t["max_score"]) for t in tests] == [(33.34, 33.34), (16.67, 33.33), (9.26, 33.33)]
    assert round(sum(t["score"] for t in tests), 2) == body["score"] == 59.27
    assert [t["status"] for t in tests] == ["passed", "failed", "failed"]
    lines = feedback.feedback_lines(graded, Entry("p", "p", "file", chosen="ggsample09.frag", data=b"void main() {}"))
    assert "front: 33.34 of 33.34 points (match 99%, SSIM 0.9950)" in lines and "side: 16.67 of 33.33 points (match 50%, SSIM 0.8000)" in lines
    assert "hidden cases: 0 of 1 match the reference, 9.26 of 33.33 points" in lines  # where the rest of the grade went
    hidden = graded.for_student().cases[2]
    assert (hidden.name, hidden.points, hidden.max_points, hidden.ssim) == ("hidden case 1", 9.26, 33.33, None)
    page = feedback.feedback_page(graded, Entry("p", "p", "file", chosen="ggsample09.frag", data=b""), title="t")
    assert "front: 99% · 33.34 of 33.34 points · SSIM 0.9950" in page and "secret" not in page


def test_a_full_case_shows_its_worth_and_no_case_more():
    """The per-case points are rounded within each case's worth (the "of Y" every surface shows):
    a perfect case shows exactly its worth, and the leftover hundredth of the rounding goes to a
    case with room, not to a perfect one (three equal cases at worths 33.34 / 33.33 / 33.33)."""
    assert metrics.shares([1, 1, 1], 100) == [33.34, 33.33, 33.33]
    assert metrics.case_points([0.3, 1, 1], zero_at=0, full_at=1, max_score=100) == (76.67, [10.01, 33.33, 33.33])
    assert metrics.case_points([1.0, 0.12, 0.35], zero_at=0.05, full_at=0.95, max_score=100,
                               weights=[3, 1, 1]) == (68.22, [60.0, 1.55, 6.67])
    # the grade a hundredth below the full cases' worths, the rest to the partial case (23.5712 exact)
    assert metrics.case_points([1.0, 0.0, 0.707], zero_at=0, full_at=1, max_score=100) == (56.9, [33.34, 0.0, 23.56])
    # nothing to absorb the full cases' rounding: the grade is the parts' sum, a hundredth off 66.67 / 33.33
    assert metrics.case_points([0, 1, 1], zero_at=0, full_at=1, max_score=100) == (66.66, [0.0, 33.33, 33.33])
    assert metrics.case_points([1, 0, 0], zero_at=0, full_at=1, max_score=100) == (33.34, [33.34, 0.0, 0.0])
    # a case just short of full marks shows less than its worth, so it is not "passed"
    assert metrics.case_points([0.9999, 0.5], zero_at=0, full_at=1, max_score=100) == (75.0, [49.99, 25.01])
    cases = [CaseResult(name=n, visible=True, score=s, points=p, max_points=m)
             for n, s, p, m in [("a", 0.3, 10.01, 33.34), ("b", 1.0, 33.33, 33.33), ("c", 1.0, 33.33, 33.33)]]
    body = gradescope.results_json(Result(assignment="a", status=Status.graded, score=76.67, max_score=100, cases=cases), "")
    assert [(t["score"], t["max_score"], t["status"]) for t in body["tests"][1:]] == [
        (10.01, 33.34, "failed"), (33.33, 33.33, "passed"), (33.33, 33.33, "passed")]


# --- names that are not UTF-8, and files of their own for every entry ------------------------------

JAPANESE_CLASS = {"山田太郎.frag": b"void main() { }\n", "ソース.frag": b"void main() { }\n",  # ソ is 0x83 0x5C
                  "佐藤/課題.frag": b"void main() { }\n", b"k\xffk.frag": b"void main() { }\n"}


def test_names_of_a_zip_made_on_japanese_windows_are_read_as_cp932(tmp_path):
    """Explorer writes cp932 names without the UTF-8 flag; zipfile reads them as cp437, where
    the second byte of "ソ" is a backslash that would split "ソース.frag" into a folder. A name
    that is no cp932 stays as zipfile reads it; a UTF-8 name without the flag is read as UTF-8."""
    (tmp_path / "class.zip").write_bytes(mf.explorer_zip(JAPANESE_CLASS))
    got = collect(tmp_path / "class.zip", "ggsample09.frag")
    assert sorted((e.identifier, e.chosen) for e in got.entries) == [
        ("k\xa0k", "k\xa0k.frag"), ("ソース", "ソース.frag"), ("佐藤", "課題.frag"), ("山田太郎", "山田太郎.frag")]
    assert got.skipped == []
    utf8 = {"Müller/ggsample09.frag": b"void main() { }\n", "Zoë.frag": b"void main() { }\n"}
    (tmp_path / "utf8.zip").write_bytes(mf.explorer_zip(utf8, codepage="utf-8"))
    assert [e.identifier for e in collect(tmp_path / "utf8.zip", "ggsample09.frag").entries] == ["Müller", "Zoë"]


def test_a_folder_unpacked_with_cp932_names_is_read_as_text(tmp_path):
    """The same ZIP unpacked by a tool that keeps the names' bytes: cp932 bytes on disk, and one
    name that is neither UTF-8 nor clean cp932, shown with its byte escaped."""
    written = mf.unpack_keeping_bytes(mf.explorer_zip(JAPANESE_CLASS), tmp_path / "class")
    assert b"\x83\\\x81[\x83X.frag" in written  # ソース.frag as Explorer stored it
    got = collect(tmp_path / "class", "ggsample09.frag")
    assert sorted((e.identifier, e.chosen) for e in got.entries) == [
        ("k\\xffk", "k\\xffk.frag"), ("ソース", "ソース.frag"), ("佐藤", "課題.frag"), ("山田太郎", "山田太郎.frag")]
    assert all(e.data == b"void main() { }\n" for e in got.entries)


def test_every_entry_gets_files_of_its_own():
    """Keys are the identifier made a safe file name; one that is longer than 100 characters (or
    255 bytes with its suffix) is cut and followed by ten hex digits of the identifier's SHA-256,
    and so is one a safe name already stands for, or a name the output folders reserve."""
    def digest(identifier: str) -> str:
        return hashlib.sha256(identifier.encode()).hexdigest()[:10]

    long_a, long_b = "s" * 100 + "-alice", "s" * 100 + "-bob"
    entries = [Entry(i, i, "file") for i in ["101", "Default group", long_a, long_b, "a b", "a_b", "alice", "alice",
                                             "_reference", "山" * 90]]
    keys = [(r.entry.identifier, r.key) for r in bulk._rows(entries)]
    assert keys == [("101", "101"), ("Default group", "Default_group"),
                    (long_a, "s" * 89 + "-" + digest(long_a)), (long_b, "s" * 89 + "-" + digest(long_b)),
                    ("a b", "a_b"), ("a_b", "a_b-" + digest("a_b")), ("alice", "alice"), ("alice-2", "alice-2"),
                    ("_reference", "_reference-" + digest("_reference")), ("山" * 90, "山" * 75 + "-" + digest("山" * 90))]
    again = [(r.entry.identifier, r.key) for r in bulk._rows([Entry(i, i, "file") for i, _ in keys])]
    assert again == keys  # a rerun finds the same files
