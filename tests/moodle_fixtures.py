"""Moodle's downloads and worksheets for tests, built by Moodle's own rules and read back by a
model of Moodle's own importers, never by the grader's reader.

Each function names the Moodle source it follows (moodle/moodle):

- ``download_41``: mod/assign/classes/downloader.php (``get_student_prefix``,
  ``load_submissionplugin_filelist``), Moodle 4.1+.
- ``download_40``: mod/assign/locallib.php ``download_submissions`` (3.1 to 4.0).
- ``onlinetext_html``: mod/assign/submission/onlinetext/locallib.php ``get_files``.
- ``clean_filename``: lib/classes/param.php ``clean_param_value_file`` (PARAM_FILE).
- ``worksheet``: mod/assign/gradingtable.php (columns and cells when downloading) written the way
  the CSV dataformat does (lib/classes/dataformat/spout_base.php -> Spout's CSV writer: a UTF-8
  BOM, then ``fputcsv`` with ``,`` and ``"``); ``php_fputcsv`` follows PHP's
  ext/standard/file.c ``php_fputcsv``. ``excel_resave`` models Excel saving the sheet again
  (CR LF, quotes only where needed, no BOM in a legacy code page such as cp932).
- ``moodle_import``: lib/csvlib.class.php ``csv_import_reader::load_csv_content`` (convert,
  trim the BOM, CR LF -> LF, trim, PHP ``fgetcsv``), mod/assign/feedback/offline/
  importgradeslib.php (``init``: the Identifier, Grade and Last modified (grade) columns by
  name; ``next``: the number after "Participant ") and feedback/offline/locallib.php
  ``process_import_grades`` (which grades are skipped). ``php_fgetcsv`` follows PHP's
  ``php_fgetcsv``.
- ``moodle_import_feedback_zip``: mod/assign/feedback/file/importziplib.php
  (``is_valid_filename_for_import``, ``get_participant_mapping``).

And one ZIP that is not Moodle's: ``explorer_zip`` writes a ZIP as Windows Explorer's "Send to
compressed (zipped) folder" does on Japanese Windows (names in the OEM code page, cp932, and
no UTF-8 flag: PKWARE APPNOTE.TXT 4.4.4 bit 11 clear, "version made by" MS-DOS), and
``unpack_keeping_bytes`` unpacks a ZIP the way an unpacker that converts no code page leaves it
on Linux: each name's stored bytes as the file's name.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

PARAM_FILE = re.compile(r"[\x00-\x1f\x7f]|[&<>\"`|':\\/]")
HIDDENUSER = "Participant "  # get_string('hiddenuser', 'assign')
PARTICIPANT = "Participant"  # get_string('participant', 'assign')
DEFAULTTEAM = "Default group"  # get_string('defaultteam', 'assign')
ONLINETEXT_FILE = "onlinetext.html"  # get_string('onlinetextfilename', 'assignsubmission_onlinetext')
USERDATE = "Monday, 1 January 2024, 10:00 AM"  # userdate() with strftimedatetime: commas and spaces


def clean_filename(name: str) -> str:
    return PARAM_FILE.sub("", name)


def clean_path(path: str) -> str:
    """PARAM_PATH: backslashes made slashes, suspicious characters removed, // collapsed."""
    path = path.replace("\\", "/")
    path = re.sub(r"[\x00-\x1f\x7f]|[&<>\"`|':]", "", path)
    path = re.sub(r"\.\.+", "", path)
    return re.sub(r"//+", "/", path)


@dataclass
class Student:
    uid: int  # get_uniqueid_for_user: the participant number
    fullname: str
    files: dict[str, bytes] = field(default_factory=dict)  # filepath + filename ("/ggsample09.frag") -> bytes
    onlinetext: str | None = None  # the editor's HTML, as stored
    group: str | None = None  # team submission: the group's name (None: Default group)
    groupid: int | None = None
    grade: str = ""  # the grade already entered, as the worksheet shows it
    canchange: str = "Yes"
    email: str = ""
    modified: str | None = None  # Last modified (submission) as userdate() wrote it (None: USERDATE)
    extension: str | None = None  # an extension's due as userdate() wrote it (the Status cell names it)
    late: str | None = None  # format_time(timesubmitted - due), when Moodle's own due is past


def onlinetext_html(editor_html: str) -> bytes:
    # get_files: format_text(FORMAT_HTML) of the stored text (unchanged for these tests), in a page
    return ('<!DOCTYPE html><html><head><meta charset="UTF-8"></head><body>' + editor_html + "</body></html>").encode()


def _team_files(students: list[Student], st: Student) -> Student:
    """The group submission: every member sees the files of the group's (first) submitter."""
    for other in students:
        if other.group == st.group and (other.files or other.onlinetext):
            return other
    return st


def _plugin_files(st: Student) -> list[tuple[str, str, bytes]]:
    """(plugin type, name inside the plugin, bytes) of a submission."""
    got = [("file", path, data) for path, data in st.files.items()]
    if st.onlinetext is not None:
        got.append(("onlinetext", ONLINETEXT_FILE, onlinetext_html(st.onlinetext)))
    return got


def download_41(students: list[Student], *, blind: bool = False, team: bool = False, folders: bool = True) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    prefixes: set[str] = set()
    for st in students:
        if team:
            if st.group:
                prefix = clean_filename(st.group.replace("_", " ") + "_" + str(st.groupid))
            else:
                prefix = clean_filename(DEFAULTTEAM.replace("_", " "))
            source = _team_files(students, st)
        else:
            name = PARTICIPANT if blind else st.fullname
            prefix = clean_filename(name.replace("_", " ") + "_" + str(st.uid))
            source = st
        if prefix in prefixes:  # "We already send that file (in group mode)"
            continue
        prefixes.add(prefix)
        for ptype, path, data in _plugin_files(source):
            if folders:
                prefixed = clean_filename(f"{prefix}_assignsubmission_{ptype}")
                name = prefixed + path if ptype == "file" else prefixed + "/" + path
                out[clean_path(name)] = data
            else:
                out[clean_filename(f"{prefix}_assignsubmission_{ptype}_{path.rsplit('/', 1)[-1]}")] = data
    return out


def download_40(students: list[Student], *, blind: bool = False, team: bool = False, folders: bool = True) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    for st in students:
        groupname = ((st.group or DEFAULTTEAM) + "-") if team else ""
        name = PARTICIPANT if blind else st.fullname
        prefix = clean_filename((groupname + name).replace("_", " ") + "_" + str(st.uid))
        source = _team_files(students, st) if team else st
        for ptype, path, data in _plugin_files(source):
            if folders:
                prefixed = clean_filename(f"{prefix}_assignsubmission_{ptype}_")
                full = prefixed + path if ptype == "file" else prefixed + "/" + path
                out[clean_path(full)] = data
            else:
                out[clean_filename(f"{prefix}_assignsubmission_{ptype}_{path.rsplit('/', 1)[-1]}")] = data
    return out


def zip_bytes(files: dict[str, bytes], *, level: int | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=level) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return buf.getvalue()


def explorer_zip(files: dict[str, bytes], codepage: str = "cp932") -> bytes:
    """A ZIP as Japanese Windows Explorer writes it: each local header and central directory
    record (APPNOTE 4.3.7, 4.3.12) with the name's bytes in ``codepage``, the general purpose
    flags 0 (no UTF-8 flag), deflated data, "version made by" 20 on MS-DOS (host 0) and the
    archive attribute. A name given as bytes is written as those bytes."""
    out, central = io.BytesIO(), []
    for name, data in files.items():
        raw = name if isinstance(name, bytes) else name.encode(codepage)
        packer = zlib.compressobj(6, zlib.DEFLATED, -15)  # raw deflate, as the format stores it
        packed = packer.compress(data) + packer.flush()
        crc, offset, dos_time, dos_date = zlib.crc32(data), out.tell(), 0, (2024 - 1980) << 9 | 1 << 5 | 1
        out.write(struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, dos_time, dos_date, crc, len(packed), len(data),
                              len(raw), 0) + raw + packed)
        central.append(struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, dos_time, dos_date, crc, len(packed),
                                   len(data), len(raw), 0, 0, 0, 0, 0x20, offset) + raw)
    start, body = out.tell(), b"".join(central)
    out.write(body + struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(central), len(central), len(body), start, 0))
    return out.getvalue()


def unpack_keeping_bytes(data: bytes, dest: Path) -> list[bytes]:
    """Every member of the ZIP ``data`` written under ``dest`` with its name's stored bytes (a
    UTF-8 name as UTF-8, any other as the bytes the ZIP holds: cp932 stays cp932). Returns the
    names written, as bytes."""
    names = []
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for info in zf.infolist():
            raw = info.filename.encode("utf-8" if info.flag_bits & 0x800 else "cp437")  # zipfile read them as cp437
            target = os.path.join(os.fsencode(dest), raw)
            os.makedirs(os.path.dirname(target), exist_ok=True)
            if not info.is_dir():
                with open(target, "wb") as fh:
                    fh.write(zf.read(info))
            names.append(raw)
    return names


def macos_rezip(files: dict[str, bytes], wrapper: str) -> dict[str, bytes]:
    """What Finder's "Compress" makes of the unpacked download: a wrapper folder, AppleDouble
    files under __MACOSX/, and .DS_Store."""
    out = {f"{wrapper}/.DS_Store": b"\0\0\0\1Bud1"}
    for name, data in files.items():
        out[f"{wrapper}/{name}"] = data
        head, _, base = name.rpartition("/")
        out[f"__MACOSX/{wrapper}/{head + '/' if head else ''}._{base}"] = b"\0\5\26\7\0\2\0\0Mac OS X"
    return out


# --- the worksheet ----------------------------------------------------------------------------------

def php_fputcsv(fields: list[str], delimiter: str = ",", enclosure: str = '"', escape: str = "\\", eol: str = "\n") -> str:
    out = []
    for value in fields:
        if any(ch in value for ch in (delimiter, enclosure, escape, "\n", "\r", "\t", " ")):
            s, escaped = [enclosure], False
            for ch in value:
                if ch == escape:
                    escaped = True
                elif not escaped and ch == enclosure:
                    s.append(enclosure)
                else:
                    escaped = False
                s.append(ch)
            s.append(enclosure)
            out.append("".join(s))
        else:
            out.append(value)
    return delimiter.join(out) + eol


# The worksheet's strings in the two languages these tests download in, from the language packs
# (projectestac/moodle-langpacks, AMOS's packs; the same text in every branch from
# MOODLE_31_STABLE to 4.5 unless said) and moodle/moodle's lang/en: the header is gradingtable.php's
# get_string() calls, downloading.
PACK = {
    "en": {"recordid": "Identifier", "fullname": "Full name", "email": "Email address", "status": "Status",
           "submissionteam": "Group", "grade": "Grade", "maxgrade": "Maximum Grade", "scale": "Scale",
           "gradecanbechanged": "Grade can be changed", "lastmodifiedsubmission": "Last modified (submission)",
           "onlinetext": "Online text", "lastmodifiedgrade": "Last modified (grade)", "comments": "Feedback comments",
           "hiddenuser": HIDDENUSER, "yes": "Yes", "no": "No", "submissionstatus_submitted": "Submitted for grading",
           "submissionstatus_new": "No submission", "graded": "Graded", "submittedlateshort": "{$a} late",
           "userextensiondate": "Extension granted until: {$a}", "defaultteam": DEFAULTTEAM},
    # ja/assign.php, ja/moodle.php ('fullname', 'email', 'grade'/'gradenoun', 'yes', 'no': "Yes"/"No",
    # untranslated in every branch), ja/assignsubmission_onlinetext.php ('onlinetext'),
    # ja/assignfeedback_comments.php ('pluginname')
    "ja": {"recordid": "ID", "fullname": "フルネーム", "email": "メールアドレス", "status": "ステータス",
           "submissionteam": "グループ", "grade": "評点", "maxgrade": "最大評点", "scale": "評価尺度",
           "gradecanbechanged": "評点変更可", "lastmodifiedsubmission": "最終更新日時 (提出)",
           "onlinetext": "オンラインテキスト", "lastmodifiedgrade": "最終更新日時 (評定)", "comments": "フィードバックコメント",
           "hiddenuser": "参加者", "yes": "Yes", "no": "No", "submissionstatus_submitted": "評定のために提出済み",
           "submissionstatus_new": "提出なし", "graded": "評定済み", "submittedlateshort": "{$a} 遅く提出",
           "userextensiondate": "次の日時まで延長が許可されました: {$a}", "defaultteam": "デフォルトグループ"},
}


def status_cell(st: Student, lang: str = "en") -> str:
    """col_status, downloading: the containers' texts joined by " - " (str_replace('</div>',
    ' - '), rtrim '- ', strip_tags): the submission's status, "{$a} late" (format_time) when
    late, "Graded" when graded without a marking workflow, the extension when one was granted."""
    t = PACK[lang]
    submitted = bool(st.files) or st.onlinetext is not None
    parts = [t["submissionstatus_submitted" if submitted else "submissionstatus_new"]]
    if submitted and st.late:
        parts.append(t["submittedlateshort"].replace("{$a}", st.late))
    if st.grade:
        parts.append(t["graded"])
    if st.extension:
        parts.append(t["userextensiondate"].replace("{$a}", st.extension))
    return " - ".join(parts).rstrip("- ")


def worksheet_rows(students: list[Student], *, blind: bool = False, team: bool = False, onlinetext: bool = False,
                   maxgrade: str = "100.00", scale: list[str] | None = None, lang: str = "en",
                   graded_at: str = USERDATE) -> list[list[str]]:
    t = PACK[lang]
    header = [t["recordid"]] + ([] if blind else [t["fullname"], t["email"]]) + [t["status"]]
    header += [t["submissionteam"]] if team else []
    header += [t["grade"], t["maxgrade"] if scale is None else t["scale"], t["gradecanbechanged"],
               t["lastmodifiedsubmission"]]
    header += [t["onlinetext"]] if onlinetext else []
    header += [t["lastmodifiedgrade"], t["comments"]]
    rows = [header]
    for st in students:
        row = [t["hiddenuser"] + str(st.uid)] + ([] if blind else [st.fullname, st.email or f"s{st.uid}@example.org"])
        row.append(status_cell(st, lang))
        if team:
            row.append(st.group or t["defaultteam"])
        submitted = bool(st.files) or st.onlinetext is not None
        canchange = {"Yes": t["yes"], "No": t["no"]}.get(st.canchange, st.canchange)
        row += [st.grade, maxgrade if scale is None else "\n".join(scale), canchange,
                (USERDATE if st.modified is None else st.modified) if submitted or st.modified else "-"]
        if onlinetext:
            src = _team_files(students, st) if team else st
            row.append(src.onlinetext or "")
        row += [graded_at if st.grade else "-", ""]
        rows.append(row)
    return rows


def worksheet(students: list[Student], *, names: dict[str, str] | None = None, **kw) -> bytes:
    """The CSV Moodle's "Download grading worksheet" sends: BOM, fputcsv lines. ``lang``: the
    downloading user's language (PACK); ``names``: header cells replaced (another language's)."""
    rows = worksheet_rows(students, **kw)
    rows[0] = [(names or {}).get(h, h) for h in rows[0]]
    return b"\xef\xbb\xbf" + "".join(php_fputcsv(r) for r in rows).encode("utf-8")


def excel_resave(data: bytes, *, encoding: str = "cp932", delimiter: str = ",", bom: bool = False) -> bytes:
    """The worksheet opened in Excel and saved as CSV: CR LF, a field quoted only when it holds
    the delimiter, a quote or a line break, in ``encoding``."""
    rows = php_fgetcsv_all(data.decode("utf-8-sig").replace("\r\n", "\n").strip("\n"), ",")
    lines = []
    for row in rows:
        cells = ['"' + v.replace('"', '""') + '"' if any(c in v for c in (delimiter, '"', "\n", "\r")) else v for v in row]
        lines.append(delimiter.join(cells) + "\r\n")
    return (b"\xef\xbb\xbf" if bom else b"") + "".join(lines).encode(encoding)


def php_fgetcsv_all(content: str, delimiter: str, enclosure: str = '"', escape: str = "\\") -> list[list[str]]:
    """Every record of ``content`` (LF line ends) as repeated PHP fgetcsv calls read them."""
    rows, i, n = [], 0, len(content)
    while i < n:
        row = []
        while True:
            j = i
            while j < n and content[j] in " \t" and content[j] != delimiter:  # leading space before an enclosure
                j += 1
            if j < n and content[j] == enclosure:
                j += 1
                buf, state = [], 0
                while j < n:
                    ch = content[j]
                    if state == 1:  # escaped: kept as is
                        buf.append(ch)
                        state = 0
                    elif ch == enclosure:
                        if j + 1 < n and content[j + 1] == enclosure:
                            buf.append(enclosure)
                            j += 1
                        else:
                            j += 1
                            break
                    else:
                        if ch == escape:
                            state = 1
                        buf.append(ch)
                    j += 1
                while j < n and content[j] not in (delimiter, "\n"):
                    buf.append(content[j])
                    j += 1
                value = "".join(buf)
            else:
                start = j = i
                while j < n and content[j] not in (delimiter, "\n"):
                    j += 1
                value = content[start:j]
            row.append(value)
            if j < n and content[j] == delimiter:
                i = j + 1
                continue
            i = j + 1
            break
        rows.append(row)
    return rows


class CsvWeirdColumns(Exception):
    pass


@dataclass
class Imported:
    grades: dict[int, float]  # participant -> the grade Moodle stores now
    updated: set[int]  # participants whose grade the import changed
    feedback: dict[int, str]  # participant -> the comment the import stored


def unformat_float(text: str) -> float | None:
    t = text.strip()
    if t == "":
        return None
    t = t.replace(",", ".")
    try:
        return float(t)
    except ValueError:
        return None


def moodle_import(data: bytes, *, maxgrade: float, grades_now: dict[int, float] | None = None, encoding: str = "utf-8",
                  separator: str = ",", participants: set[int] | None = None, locked: set[int] = frozenset(),
                  columns: tuple[str, str, str, str] = ("Identifier", "Grade", "Last modified (grade)", "Feedback comments"),
                  hiddenuser: str = HIDDENUSER) -> Imported:
    """What "Upload grading worksheet" stores (modification dates never stale here)."""
    content = data.decode(encoding)
    if content.startswith("\ufeff"):
        content = content[1:]
    content = re.sub(r"\r\n?", "\n", content).strip(" \t\n\r\0\x0b")
    records = [r for r in php_fgetcsv_all(content, separator) if r != [""]]  # fgetcsv's [null] for an empty line
    header = records[0]
    if any(len(r) != len(header) for r in records):
        raise CsvWeirdColumns()
    col_id, col_grade, col_mod, col_fb = columns
    if col_id not in header or col_grade not in header or col_mod not in header:
        raise ValueError("invalidgradeimport")
    idindex, gradeindex = header.index(col_id), header.index(col_grade)
    fbindex = header.index(col_fb) if col_fb in header else None
    now = dict(grades_now or {})
    got = Imported(dict(now), set(), {})
    for record in records[1:]:
        idstr = record[idindex]
        uid_text = idstr.encode()[len(hiddenuser.encode()):].decode()  # substr(idstr, strlen(hiddenuser)): bytes
        if not uid_text.isdigit():
            continue
        uid = int(uid_text)
        if participants is not None and uid not in participants:
            continue
        grade = unformat_float(record[gradeindex])
        skip = (uid in now and now[uid] == grade) or grade is None or grade < 0 or uid in locked or grade > maxgrade
        if not skip:
            got.grades[uid] = grade  # type: ignore[assignment]
            got.updated.add(uid)
        if fbindex:  # "if (!empty($details['index']))": a feedback column at index 0 is never read
            got.feedback[uid] = record[fbindex]
    return got


def _php_is_numeric(s: str) -> bool:
    return bool(re.fullmatch(r"[ \t\n\r\v\f]*[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?[ \t\n\r\v\f]*", s))


def moodle_import_feedback_zip(data: bytes, participants: dict[int, list[str]],
                               plugins: frozenset = frozenset({("assignfeedback", "file"), ("assignsubmission", "file"),
                                                               ("assignsubmission", "onlinetext")})) -> dict[str, list[str]]:
    """Which user gets which feedback file from "Upload multiple feedback files in a zip":
    ``participants`` maps a number in folder names (a participant's, or under 4.1+ group
    submissions a group's) to its users."""
    got: dict[str, list[str]] = {}
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for info in zf.infolist():
            if info.is_dir():
                continue
            full = "/import/" + info.filename
            filepath, filename = full.rsplit("/", 1)[0] + "/", full.rsplit("/", 1)[1]
            if filename.startswith(".") or filename.startswith("~"):
                continue
            pathparts = (filepath + filename).split("/")
            while pathparts:
                part = pathparts.pop(0)
                info_parts = part.split("_", 4)
                if len(info_parts) < 4 or not _php_is_numeric(info_parts[1]):
                    continue
                number = int(float(info_parts[1]))
                if number not in participants:
                    continue
                if (info_parts[2], info_parts[3]) not in plugins:
                    continue
                if len(info_parts) == 4:
                    info_parts.append("")
                pathparts.insert(0, info_parts[4])
                name = "/".join(pathparts)
                for user in participants[number]:
                    got.setdefault(user, []).append(name)
                break
    return got
