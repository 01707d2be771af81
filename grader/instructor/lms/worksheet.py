"""Moodle's offline grading worksheet, read and written the way Moodle does.

The worksheet is the CSV of the grading table (moodle/moodle mod/assign/gradingtable.php,
downloaded through the CSV dataformat: OpenSpout's CSV writer, a UTF-8 BOM and PHP's
``fputcsv`` with ``,`` and ``"``). Moodle reads it back with ``csv_import_reader``
(lib/csvlib.class.php): the chosen encoding converted to UTF-8, the BOM trimmed, CR LF and CR
made LF, the content trimmed, then PHP's ``fgetcsv`` with the chosen separator (comma,
semicolon, colon or tab), ``"`` enclosure and ``\\`` escape; a row whose cell count differs from
the header's makes the whole import fail. The importer
(mod/assign/feedback/offline/importgradeslib.php) needs the columns ``Identifier``
(``recordid``), ``Grade`` (``gradenoun``) and ``Last modified (grade)`` (``lastmodifiedgrade``)
by their exact names in the importing user's language, and takes the participant's number as
the identifier cell after ``"Participant "`` (``hiddenuser``).

This module tokenizes the file like ``fgetcsv`` and remembers where every cell lies in the
file's own bytes, so that writing it back changes exactly the cells that were filled: every
other byte (the BOM, line endings, quoting, an "Online text" cell with ``<p dir="ltr">``, a name
with quotes, an encoding such as cp932) stays as it was.
"""

from __future__ import annotations

import codecs
import re
from dataclasses import dataclass, field
from pathlib import Path

from grader.instructor.lms import moodlestrings

# Column names by role, every language's (:mod:`.moodlestrings`: copied from Moodle's language
# packs, each string cited there). Matching ignores case and runs of spaces.
_ROLES = ("identifier", "fullname", "email", "status", "group", "grade", "maxgrade", "scale", "workflow", "canchange",
          "submitted", "onlinetext", "modified", "feedback")
COLUMNS: dict[str, set[str]] = {role: {" ".join(v.split()).lower() for v in moodlestrings.all_of(role)} for role in _ROLES}
REQUIRED = {"identifier": "Identifier", "grade": "Grade", "modified": "Last modified (grade)"}
# "Grade can be changed": get_string('no') of every pack (Japanese Moodle writes "No" too)
NO_ANSWERS = {v.strip().lower() for v in moodlestrings.all_of("no")}
DELIMITERS = {"comma": ",", "semicolon": ";", "colon": ":", "tab": "\t"}  # csv_import_reader::get_delimiter
ENCLOSURE, ESCAPE = '"', "\\"
_PARTICIPANT = re.compile(r"(\d+)\s*$")


class WorksheetError(ValueError):
    """The worksheet cannot be used: Moodle would refuse it, or its grades cannot be written."""


@dataclass
class Cell:
    value: str
    start: int  # span of the cell's text (quotes included) in the decoded file
    end: int


@dataclass
class Record:
    cells: list[Cell]
    start: int
    end: int  # before the line ending

    def values(self) -> list[str]:
        return [c.value for c in self.cells]

    @property
    def blank(self) -> bool:  # fgetcsv gives [null] for an empty line; Moodle drops those
        return len(self.cells) == 1 and self.cells[0].value == "" and self.cells[0].start == self.cells[0].end


def tokenize(text: str, delimiter: str, *, limit: int | None = None) -> list[Record]:
    """Records of ``text`` as PHP's ``fgetcsv(…, delimiter, '"', '\\\\')`` reads them, with spans.

    Inside quotes ``""`` is one quote, and an escape character keeps itself and the next
    character (so ``\\"`` does not end the cell); text after a closing quote up to the
    delimiter is part of the cell; white space before an opening quote is dropped; quoted
    cells may hold line breaks."""
    records: list[Record] = []
    i, n = 0, len(text)
    while i < n and (limit is None or len(records) < limit):
        start = i
        cells: list[Cell] = []
        while True:
            cstart = j = i
            while j < n and text[j] in " \t" and text[j] != delimiter:
                j += 1
            if j < n and text[j] == ENCLOSURE:
                j += 1
                buf = []
                while j < n:
                    ch = text[j]
                    if ch == ESCAPE and j + 1 < n:
                        buf.append(text[j:j + 2])
                        j += 2
                    elif ch == ENCLOSURE:
                        if j + 1 < n and text[j + 1] == ENCLOSURE:
                            buf.append(ENCLOSURE)
                            j += 2
                        else:
                            j += 1
                            break
                    else:
                        buf.append(ch)
                        j += 1
                k = j
                while k < n and text[k] != delimiter and text[k] not in "\r\n":
                    k += 1
                buf.append(text[j:k])
                value, j = "".join(buf), k
            else:
                j = i
                while j < n and text[j] != delimiter and text[j] not in "\r\n":
                    j += 1
                value = text[i:j]
            cells.append(Cell(value, cstart, j))
            if j < n and text[j] == delimiter:
                i = j + 1
                continue
            end = j
            if j < n and text[j] == "\r":
                j += 1
            if j < n and text[j] == "\n":
                j += 1
            i = j
            break
        records.append(Record(cells, start, end))
    return records


def encode_cell(value: str, delimiter: str) -> str:
    """A cell as PHP's ``fputcsv`` writes it: quoted when it holds the delimiter, a quote, the
    escape character, a line break, a tab or a space, quotes doubled (none after an escape)."""
    if not any(ch in value for ch in (delimiter, ENCLOSURE, ESCAPE, "\n", "\r", "\t", " ")):
        return value
    out, escaped = [ENCLOSURE], False
    for ch in value:
        if ch == ESCAPE:
            escaped = True
        elif not escaped and ch == ENCLOSURE:
            out.append(ENCLOSURE)
        else:
            escaped = False
        out.append(ch)
    out.append(ENCLOSURE)
    return "".join(out)


def _norm(name: str) -> str:
    return re.sub(r"\s+", " ", name.strip().lower())


def column_roles(header: list[str]) -> dict[str, int]:
    roles: dict[str, int] = {}
    for i, name in enumerate(header):
        key = _norm(name)
        for role, names in COLUMNS.items():
            if key in names and role not in roles:
                roles[role] = i
    return roles


def _decode(raw: bytes, encoding: str) -> tuple[str, str, bytes]:
    """(text, codec, BOM bytes) of the file. ``encoding`` "auto" takes a BOM's word, else UTF-8,
    else cp932 (Excel on Japanese Windows saves "CSV" in it); "utf-8" takes the file with or
    without a BOM; any other name is Python's codec of that name."""
    enc = encoding.strip().lower().replace("_", "-")
    boms = [(codecs.BOM_UTF8, "utf-8"), (codecs.BOM_UTF16_LE, "utf-16-le"), (codecs.BOM_UTF16_BE, "utf-16-be")]
    if enc in ("auto", "utf-8", "utf8", "utf-8-sig", "utf-16"):
        for bom, codec in boms:
            if raw.startswith(bom) and (enc == "auto" or (codec == "utf-8") == enc.startswith("utf-8") or enc == "utf8"):
                return raw[len(bom):].decode(codec, errors="strict"), codec, bom
    if enc == "auto":
        for codec in ("utf-8", "cp932"):
            try:
                return raw.decode(codec), codec, b""
            except UnicodeDecodeError:
                continue
        raise WorksheetError("the worksheet is neither UTF-8 nor cp932 (Shift_JIS); say its encoding with --encoding")
    try:
        codec = codecs.lookup("utf-8" if enc in ("utf-8-sig", "utf8") else "utf-16-le" if enc == "utf-16" else enc).name
    except LookupError:
        raise WorksheetError(f"unknown encoding {encoding!r} (try utf-8 or cp932)") from None
    try:
        return raw.decode(codec), codec, b""
    except UnicodeDecodeError as exc:
        raise WorksheetError(f"the worksheet is not {encoding}: {exc}") from None


@dataclass
class Worksheet:
    path: Path
    raw: bytes
    text: str
    codec: str
    bom: bytes
    delimiter: str
    header: list[str]
    rows: list[Record]  # data rows, blank lines left out
    roles: dict[str, int]
    edits: dict[tuple[int, int], str] = field(default_factory=dict)  # (row index, column) -> new value
    recognised_by: str = "names"  # "shape": a header in a language the grader does not know (:func:`roles_by_shape`)

    def cell(self, row: int, role: str) -> str | None:
        col = self.roles.get(role)
        if col is None:
            return None
        return self.rows[row].cells[col].value

    def set(self, row: int, role: str, value: str) -> None:
        col = self.roles.get(role)
        if col is not None:
            if ESCAPE in value:  # never leave fgetcsv an escape to misread; the cells written are numbers and HTML
                value = value.replace(ESCAPE, "&#92;")
            self.edits[(row, col)] = value

    def participant(self, row: int) -> str | None:
        """The participant number of a row (Moodle strips "Participant " from the identifier)."""
        m = _PARTICIPANT.search(self.cell(row, "identifier") or "")
        return m.group(1) if m else None

    def render(self) -> bytes:
        """The file with the edited cells replaced and every other byte as it was."""
        if not self.edits:
            return self.raw
        offsets = _byte_offsets(self.text, self.codec)
        spans = sorted(((self.rows[r].cells[c].start, self.rows[r].cells[c].end), v) for (r, c), v in self.edits.items())
        out, pos = [], len(self.bom)
        for (start, end), value in spans:
            b0, b1 = len(self.bom) + offsets[start], len(self.bom) + offsets[end]
            out.append(self.raw[pos:b0])
            out.append(encode_cell(value, self.delimiter).encode(self.codec, errors="xmlcharrefreplace"))
            pos = b1
        out.append(self.raw[pos:])
        return self.raw[:len(self.bom)] + b"".join(out)


def _byte_offsets(text: str, codec: str) -> list[int]:
    """Byte offset (after any BOM) of each character index of ``text``, and of its end."""
    offsets, pos = [0], 0
    if codec in ("utf-8", "utf_8"):
        for ch in text:
            o = ord(ch)
            pos += 1 if o < 0x80 else 2 if o < 0x800 else 3 if o < 0x10000 else 4
            offsets.append(pos)
        return offsets
    for ch in text:
        pos += len(ch.encode(codec, errors="surrogateescape"))
        offsets.append(pos)
    return offsets


def read(path: Path, *, encoding: str = "auto", delimiter: str | None = None) -> Worksheet:
    """Read and check a worksheet; :class:`WorksheetError` says why Moodle (or this grader) could not use it."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise WorksheetError(f"cannot read {path}: {exc.strerror}") from None
    text, codec, bom = _decode(raw, encoding)
    if not text.strip():
        raise WorksheetError(f"{path.name} is empty")
    delim = _delimiter(text, delimiter, path.name)
    records = tokenize(text, delim)
    header = records[0].values()
    roles = column_roles(header)
    rows = [r for r in records[1:] if not r.blank]
    by = "names"
    missing = [name for role, name in REQUIRED.items() if role not in roles]
    if missing and len(missing) < len(REQUIRED) - 1:  # a header in a language we know, with a column taken out
        raise WorksheetError(f"{path.name} has no {', '.join(missing)} column: Moodle's importer needs Identifier, Grade "
                             "and Last modified (grade) as Moodle wrote them, so it would refuse this file; download "
                             "the worksheet again (Grading action: Download grading worksheet) and leave its columns")
    if missing:  # a header in a language the grader has no pack for: Moodle's order and contents
        shape = roles_by_shape([r.values() for r in rows if len(r.cells) == len(header)], len(header))
        if shape is None:
            raise WorksheetError(f"{path.name} is not a Moodle grading worksheet: its header names none of Moodle's "
                                 "Identifier, Grade and Last modified (grade) columns in a language the grader knows, "
                                 "and its columns are not in Moodle's order (the participant first, the grade and its "
                                 "maximum, then the times). Choose the file Moodle's \"Download grading worksheet\" saved")
        roles, by = {**shape, **{k: v for k, v in roles.items() if k not in shape}}, "shape"
    if "scale" in roles and "maxgrade" not in roles:
        raise WorksheetError(f"{path.name} is the worksheet of an assignment graded with a scale (it has a "
                             f"{header[roles['scale']]!r} column): grader bulk writes points. In Moodle, set the "
                             "assignment's grade type to Point (any maximum), download the worksheet again and rerun")
    for number, row in enumerate(rows, start=2):
        if len(row.cells) != len(header):
            raise WorksheetError(f"{path.name}: row {number} has {len(row.cells)} cells, the header {len(header)}; "
                                 "Moodle refuses such a file (\"csvweirdcolumns\"): download the worksheet again")
    return Worksheet(path, raw, text, codec, bom, delim, header, rows, roles, recognised_by=by)


def _delimiter(text: str, delimiter: str | None, name: str) -> str:
    """The separator: the one asked for, else the first of Moodle's (comma, semicolon, tab,
    colon) whose header line has the Identifier and Grade columns."""
    if delimiter:
        return DELIMITERS.get(delimiter, delimiter)
    widest = (1, ",")
    for cand in (",", ";", "\t", ":"):
        head = tokenize(text, cand, limit=1)
        roles = column_roles(head[0].values()) if head else {}
        if "identifier" in roles and "grade" in roles:
            return cand
        if head and len(head[0].cells) > widest[0]:
            widest = (len(head[0].cells), cand)
    return widest[1]  # a header in another language: the separator that splits it into the most columns


def unformat_float(text: str) -> float | None:
    """A number as Moodle's ``unformat_float`` reads it (``.`` or the locale's ``,``)."""
    t = text.strip().replace(" ", "").replace("\u00a0", "")
    if not t or t == "-":
        return None
    try:
        return float(t.replace(",", "."))
    except ValueError:
        return None


_ID_CELL = re.compile(r"^(\D*?)\s*\d+$")
_TIME_CELL = re.compile(r"^-$|(?=.*\d{4})(?=.*\d{1,2}:\d{2})")  # col_timemarked/timesubmitted: '-' or userdate()


def roles_by_shape(rows: list[list[str]], width: int) -> dict[str, int] | None:
    """Moodle's columns found by their order and contents, for a header in a language the grader
    does not know (gradingtable.php, downloading: ``recordid`` first, each cell
    ``hiddenuser`` + a number; ``grade`` then ``grademax``, one number in every row; after them
    "Grade can be changed", then ``timesubmitted`` and ``timemarked``, each ``userdate()`` or
    ``-``, with submission plugins' fields between; the feedback comments right after
    ``timemarked``). None when the rows do not have that shape (or there are none)."""
    if not rows or width < 4:
        return None
    prefixes = {m.group(1) if (m := _ID_CELL.match(r[0].strip())) else None for r in rows}
    if None in prefixes or len(prefixes) != 1:
        return None
    for j in range(2, width):  # the maximum grade: the same number in every row, after the grade
        maxima = {r[j].strip() for r in rows}
        if len(maxima) == 1 and unformat_float(next(iter(maxima))) is not None and \
                all(unformat_float(r[j - 1]) is not None or r[j - 1].strip() in ("", "-") for r in rows):
            break
    else:
        return None
    times = [k for k in range(j + 1, width) if all(_TIME_CELL.search(r[k].strip()) for r in rows)]
    if not times:
        return None
    roles = {"identifier": 0, "grade": j - 1, "maxgrade": j, "modified": times[-1]}
    if len(times) > 1:
        roles["submitted"] = times[0]
    if times[0] > j + 1:
        roles["canchange"] = times[0] - 1
    if times[-1] + 1 < width:
        roles["feedback"] = times[-1] + 1
    return roles


def extension_in_status(status: str) -> str | None:
    """The time of an extension in a Status cell, as ``userdate()`` wrote it, or None.

    ``col_status`` (gradingtable.php) ends the cell with ``get_string('userextensiondate',
    'assign', userdate($row->extensionduedate))`` when the student has one; downloading, it joins
    the cell's parts with " - " and strips the tags (``str_replace('</div>', ' - ')``,
    ``strip_tags``). The string is each pack's (:mod:`.moodlestrings`, e.g. ja
    "次の日時まで延長が許可されました: {$a}")."""
    for part in status.split(" - "):
        part = part.strip()
        for template in sorted(moodlestrings.all_of("extension"), key=len, reverse=True):  # "…até:" before "…até"
            before, _, after = (t.strip() for t in template.partition("{$a}"))
            if len(part) > len(before) + len(after) and part.startswith(before) and part.endswith(after):
                return part[len(before):len(part) - len(after)].strip()
    return None
