"""Odd requests get a clear 4xx, and the CSVs the project writes are safe to open.

The page and the API run on a real `grader serve` on loopback; `grader bulk` runs as a
subprocess on real files.
"""

from __future__ import annotations

import csv
import io
import subprocess
import sys

import httpx
import pytest

from grader.instructor import csvsafe
from tests.conftest import ROOT, shader, variant
from tests.service_helpers import LiveApp, instructor_token, roster

QUICK = variant("normalize(h)", "normalize(nm)")  # a compile error: graded in milliseconds
BOM = b"\xef\xbb\xbf"
NAMES = {  # roster names a spreadsheet would run as formulas, and ones it must keep as they are
    "c1": '=HYPERLINK("http://evil.example/?"&A1,"click")',
    "c2": "+SUM(1,2)",
    "c3": "-2+3",
    "c4": "@cmd",
    "c5": "-1.5",
    "c6": "山田 太郎",
}


@pytest.fixture(scope="module")
def site(tmp_path_factory, pool):
    data = tmp_path_factory.mktemp("odd")
    tokens = roster(data, [*((sid, name, "") for sid, name in NAMES.items()), ("page", "Page Student", "")])
    teacher = instructor_token(data)
    server = LiveApp(data, pool).start()
    yield server, tokens, teacher
    server.stop()


@pytest.fixture(scope="module")
def page(site):
    """A logged-in page session (the cookie), as a browser holds it."""
    server, tokens, _ = site
    c = httpx.Client(base_url=server.url, follow_redirects=False, timeout=60)
    assert c.post("/login", data={"token": tokens["page"]}).status_code == 303
    yield c
    c.close()


def error_text(r: httpx.Response) -> str:
    start = r.text.index('id="error">') + len('id="error">')
    return r.text[start:r.text.index("</p>", start)]


@pytest.mark.server
def test_urlencoded_form_with_pasted_source_is_graded(site, page):
    """A form without an enctype is sent urlencoded; that used to end in a 500 ("Stream
    consumed"). Its pasted `source` and `assignment` fields are what the page needs."""
    server, tokens, _ = site
    r = page.post("/submit", data={"assignment": "ggsample09", "source": QUICK.decode()})
    assert r.status_code == 303 and r.headers["location"].startswith("/s/")
    with server.client(tokens["page"]) as api:
        sub = api.get("/api/v1/submissions/" + r.headers["location"][3:]).json()
    assert (sub["assignment"], sub["filename"], sub["size"], sub["status"]) == ("ggsample09", "pasted.frag", len(QUICK),
                                                                               "compile_error")


@pytest.mark.server
@pytest.mark.parametrize("send,code,message", [
    (dict(data={"assignment": "ggsample09"}), 422,
     "the form has no &#39;source&#39; field: paste the shader, or upload the file as multipart/form-data"),
    (dict(json={"source": "void main() {}"}), 415,
     "the page takes a form (multipart/form-data or application/x-www-form-urlencoded), not application/json; "
     "send raw shader text to the API instead"),
    (dict(content=b"void main() {}", headers={"Content-Type": "text/plain"}), 415,
     "the page takes a form (multipart/form-data or application/x-www-form-urlencoded), not text/plain; "
     "send raw shader text to the API instead"),
    (dict(content=b"void main() {}"), 415,
     "the page takes a form (multipart/form-data or application/x-www-form-urlencoded), not a body without a "
     "Content-Type; send raw shader text to the API instead"),
    (dict(content=b"--x\r\n", headers={"Content-Type": "multipart/form-data"}), 400, "Missing boundary in multipart."),
])
def test_odd_bodies_on_the_page_get_a_4xx_page_with_a_message(site, page, send, code, message):
    """Whatever a client sends to the page's form, the answer is the page with a message and a
    4xx status, never a 500, and nothing is stored."""
    server, tokens, _ = site
    with server.client(tokens["page"]) as api:
        before = len(api.get("/api/v1/submissions").json()["submissions"])
        r = page.post("/submit", **send)
        assert r.status_code == code
        assert r.headers["content-type"].startswith("text/html")
        assert error_text(r) == message
        assert len(api.get("/api/v1/submissions").json()["submissions"]) == before


@pytest.mark.server
def test_grades_csv_neutralises_formulas_and_has_a_bom(site):
    """Roster names come from students; one that begins with = + - @ would be a formula in the
    instructor's spreadsheet. Such cells get a leading ' (OWASP), numbers stay numbers, and a
    BOM makes Excel read the UTF-8 (Japanese names)."""
    server, tokens, teacher = site
    for sid in NAMES:
        with server.client(tokens[sid]) as c:
            assert c.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=QUICK).status_code == 200
    with server.client(teacher) as t:
        raw = t.get("/api/v1/assignments/ggsample09/grades.csv").content
    assert raw.startswith(BOM) and not raw.startswith(BOM * 2)
    rows = list(csv.reader(io.StringIO(raw.decode("utf-8-sig"))))
    assert rows[0] == ["student_id", "name", "assignment", "score", "max_score", "status", "submitted_at", "submission_id",
                       "final_score", "late_seconds", "penalty_points", "override", "submissions", "best"]
    got = {r[0]: (r[1], r[3], r[4], r[5]) for r in rows[1:] if r[0] in NAMES}
    assert got == {
        "c1": ('\'=HYPERLINK("http://evil.example/?"&A1,"click")', "0", "100", "compile_error"),
        "c2": ("'+SUM(1,2)", "0", "100", "compile_error"),
        "c3": ("'-2+3", "0", "100", "compile_error"),
        "c4": ("'@cmd", "0", "100", "compile_error"),
        "c5": ("-1.5", "0", "100", "compile_error"),
        "c6": ("山田 太郎", "0", "100", "compile_error"),
    }


@pytest.mark.egl
def test_bulk_grades_csv_neutralises_formulas_and_has_a_bom(tmp_path):
    """`grader bulk` writes names from Moodle's folder names: the same rule and the BOM apply."""
    src = tmp_path / "class"
    for folder, data in [("=1+2 Evil_401_assignsubmission_file", shader("reference.frag")),
                         ("@SUM(A1) Person_402_assignsubmission_file", QUICK),
                         ("山田 太郎_403_assignsubmission_file", shader("reference.frag"))]:
        (src / folder).mkdir(parents=True)
        (src / folder / "ggsample09.frag").write_bytes(data)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", str(src), "--out", str(out), "--timeout", "3"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    raw = (out / "grades.csv").read_bytes()
    assert raw.startswith(BOM) and not raw.startswith(BOM * 2)
    rows = {r["identifier"]: r for r in csv.DictReader(io.StringIO(raw.decode("utf-8-sig")))}
    assert {k: (r["full_name"], r["score"], r["status"]) for k, r in rows.items()} == {
        "401": ("'=1+2 Evil", "100", "graded"),
        "402": ("'@SUM(A1) Person", "0", "compile_error"),
        "403": ("山田 太郎", "100", "graded"),
    }


@pytest.mark.parametrize("value,safe", [
    ("=1+2", "'=1+2"), ("+SUM(1)", "'+SUM(1)"), ("-2+3", "'-2+3"), ("@cmd", "'@cmd"), ("\tx", "'\tx"), ("\rx", "'\rx"),
    ("-", "'-"), ("-1.5", "-1.5"), ("+3", "+3"), ("-2e-3", "-2e-3"), ("-.5", "-.5"), ("", ""), ("Alice", "Alice"),
    ("a=b", "a=b"), (100, 100), (-1.5, -1.5), (None, None),
])
def test_safe_cell(value, safe):
    """OWASP's rule, with numbers (scores, a negative delta) left as numbers."""
    assert csvsafe.safe_cell(value) == safe


def test_writer_applies_the_rule_to_every_cell():
    buf = io.StringIO()
    csvsafe.writer(buf).writerows([["id", "name", "score"], ["s1", "=cmd|' /C calc'!A0", "-1.5"], ["s2", "Bob", 87]])
    assert buf.getvalue() == "id,name,score\r\ns1,'=cmd|' /C calc'!A0,-1.5\r\ns2,Bob,87\r\n"
