"""Moodle: "download all submissions" (ZIP or unpacked folder) in, offline grading worksheet out.

Moodle names each student's entry ``<Full Name>_<participant id>_assignsubmission_file`` and then
``/`` and the files (Moodle 4.1+), ``..._assignsubmission_file_/`` (older Moodle), or flat
``..._assignsubmission_file_<filename>``. Blind marking writes ``Participant_<id>``; group
submissions ``<group name>_<group id>``. ZIP members are read in memory with per-file, total and
count caps; nothing is ever extracted, and names with ``..``, absolute paths or symlinks are
skipped and reported.
"""

from __future__ import annotations

import csv
import io
import re
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

_ENTRY = re.compile(r"^(?P<name>.+?)_(?P<id>\d+)_assignsubmission_(?P<plugin>[a-z]+)(?:_(?P<rest>.*))?$")
SHADER_SUFFIXES = (".frag", ".glsl", ".fs", ".fsh")

MAX_MEMBERS = 20_000
MAX_MEMBER_BYTES = 4 * 1024 * 1024  # read at most this much of one file (the grader's own limit is smaller)
MAX_TOTAL_BYTES = 512 * 1024 * 1024


@dataclass
class Entry:
    """One student's (or group's) submission."""

    identifier: str  # Moodle participant id, or the file's stem for a plain folder
    full_name: str
    kind: str  # "participant" (a student or a group), "blind" or "file"
    files: dict[str, bytes] = field(default_factory=dict)  # name inside the entry -> bytes (capped)
    chosen: str | None = None
    data: bytes | None = None
    problem: str | None = None  # why nothing could be chosen
    notes: list[str] = field(default_factory=list)


@dataclass
class Collected:
    entries: list[Entry]
    skipped: list[str]  # unsafe or oversize members, with the reason


def parse_name(top: str) -> tuple[str, str, str, str | None] | None:
    """(identifier, full name, kind, flat file name or None) of a Moodle entry name."""
    m = _ENTRY.match(top)
    if not m:
        return None
    name, pid, rest = m.group("name"), m.group("id"), m.group("rest")
    kind = "blind" if name == "Participant" else "participant"  # a group entry looks like a participant's
    return pid, name.replace("_", " ") if kind != "blind" else f"Participant {pid}", kind, rest or None


def _safe(name: str) -> bool:
    p = PurePosixPath(name.replace("\\", "/"))
    return not (p.is_absolute() or ".." in p.parts or re.match(r"^[A-Za-z]:", name))


def _read_zip(path: Path) -> tuple[list[tuple[str, bytes]], list[str]]:
    files, skipped = [], []
    total = 0
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            raise ValueError(f"{path.name} has {len(infos):,} entries; at most {MAX_MEMBERS:,} are read")
        for info in infos:
            if info.is_dir():  # kept: an empty student folder still is a submission
                if _safe(info.filename):
                    files.append((info.filename.replace("\\", "/"), b""))
                continue
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                skipped.append(f"{info.filename}: symbolic link")
                continue
            if not _safe(info.filename):
                skipped.append(f"{info.filename}: unsafe path")
                continue
            with zf.open(info) as fh:
                data = fh.read(MAX_MEMBER_BYTES + 1)  # bounded whatever the header claims
            if len(data) > MAX_MEMBER_BYTES:
                skipped.append(f"{info.filename}: over {MAX_MEMBER_BYTES // (1024 * 1024)} MiB uncompressed")
                continue
            total += len(data)
            if total > MAX_TOTAL_BYTES:
                raise ValueError(f"{path.name} unpacks to more than {MAX_TOTAL_BYTES // (1024 * 1024)} MiB")
            files.append((info.filename.replace("\\", "/"), data))
    return files, skipped


def _read_folder(root: Path) -> tuple[list[tuple[str, bytes]], list[str]]:
    files, skipped = [], []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_symlink():
            skipped.append(f"{rel}: symbolic link")
            continue
        if path.is_file():
            with path.open("rb") as fh:
                data = fh.read(MAX_MEMBER_BYTES + 1)
            if len(data) > MAX_MEMBER_BYTES:
                skipped.append(f"{rel}: over {MAX_MEMBER_BYTES // (1024 * 1024)} MiB")
                continue
            files.append((rel, data))
        elif path.is_dir() and not any(path.iterdir()):
            files.append((rel + "/", b""))  # an empty student folder still is a submission
    return files, skipped


def collect(source: Path, student_file: str) -> Collected:
    """Entries from a Moodle ZIP, an unpacked Moodle folder, or a folder of shader files."""
    if source.is_file():
        files, skipped = _read_zip(source)
    else:
        files, skipped = _read_folder(source)
    # an unpacked download may sit inside one wrapper folder
    tops = {f.split("/", 1)[0] for f, _ in files}
    if len(tops) == 1 and not parse_name(next(iter(tops))) and all("/" in f for f, _ in files):
        wrapper = next(iter(tops)) + "/"
        files = [(f[len(wrapper):], d) for f, d in files if f != wrapper]
    files = [(f, d) for f, d in files if not (f.endswith("/") and any(g.startswith(f) and g != f for g, _ in files))]
    entries: dict[str, Entry] = {}
    for name, data in files:
        top, _, inner = name.partition("/")
        parsed = parse_name(top)
        if parsed is None:
            if inner:  # a file in a folder that is not a Moodle entry: the folder is the student
                key = top
                entry = entries.setdefault(key, Entry(top, top, "file"))
            else:
                stem = PurePosixPath(top).stem
                entry = entries.setdefault(stem, Entry(stem, stem, "file"))
                inner = top
        else:
            pid, full, kind, flat = parsed
            entry = entries.setdefault(f"{kind}:{pid}", Entry(pid, full, kind))
            if flat and not inner:
                inner = flat
        if inner and not inner.endswith("/"):
            entry.files[inner] = data
    for entry in entries.values():
        choose(entry, student_file)
    return Collected(sorted(entries.values(), key=lambda e: (e.full_name.lower(), e.identifier)), skipped)


def choose(entry: Entry, student_file: str) -> None:
    """Pick the file to grade: the assignment's file name, else the only shader file."""
    if not entry.files:
        entry.problem = "no files were submitted"
        return
    by_base = {PurePosixPath(k).name.lower(): k for k in entry.files}
    if student_file.lower() in by_base:
        entry.chosen = by_base[student_file.lower()]
    else:
        shaders = [k for k in entry.files if PurePosixPath(k).suffix.lower() in SHADER_SUFFIXES]
        if len(shaders) == 1:
            entry.chosen = shaders[0]
        elif len(entry.files) == 1:
            entry.chosen = next(iter(entry.files))
        elif not shaders:
            entry.problem = f"no shader file among {', '.join(sorted(entry.files))}"
            return
        else:
            entry.problem = f"several shader files ({', '.join(sorted(shaders))}) and none named {student_file}"
            return
    entry.data = entry.files[entry.chosen]
    if len(entry.files) > 1 or (entry.kind != "file" and PurePosixPath(entry.chosen).name != student_file):
        entry.notes.append(f"graded {entry.chosen} (of {len(entry.files)} file(s))")


# --- the offline grading worksheet -------------------------------------------------------------

GRADE_HEADERS = {"grade", "評点", "note", "bewertung", "calificación", "valutazione", "cijfer", "nota", "оценка", "成绩", "점수"}
FEEDBACK_HEADERS = {"feedback comments", "フィードバックコメント", "commentaires de feedback", "feedback als kommentar",
                    "comentarios de retroalimentación", "commenti di feedback", "feedback opmerkingen", "反馈评语", "피드백 코멘트"}
_PARTICIPANT = re.compile(r"(\d+)\s*$")


@dataclass
class Worksheet:
    header: list[str]
    rows: list[list[str]]
    grade_col: int
    feedback_col: int | None
    bom: bool
    dialect: type[csv.Dialect] = csv.excel

    def participant(self, row: list[str]) -> str | None:
        m = _PARTICIPANT.search(row[0]) if row else None
        return m.group(1) if m else None


def read_worksheet(path: Path) -> Worksheet:
    raw = path.read_bytes()
    bom = raw.startswith(b"\xef\xbb\xbf")
    text = raw.decode("utf-8-sig")
    try:
        dialect = csv.Sniffer().sniff(text.split("\n", 1)[0], delimiters=",;\t")
    except csv.Error:
        dialect = csv.excel
    rows = list(csv.reader(io.StringIO(text), dialect))
    if not rows:
        raise ValueError(f"{path.name} is empty")
    header = rows[0]
    lower = [h.strip().lower() for h in header]
    grade_col = next((i for i, h in enumerate(lower) if h in GRADE_HEADERS), None)
    if grade_col is None:
        raise ValueError(f"{path.name}: no grade column (looked for {', '.join(sorted(GRADE_HEADERS))})")
    feedback_col = next((i for i, h in enumerate(lower) if h in FEEDBACK_HEADERS), None)
    return Worksheet(header, rows[1:], grade_col, feedback_col, bom, dialect)


def fill_worksheet(ws: Worksheet, grades: dict[str, tuple[float, str]]) -> tuple[int, list[str]]:
    """Fill grade and feedback for participants in ``grades`` (id -> (points, feedback)).

    Returns the number of rows filled and the identifiers of rows left as they were.
    """
    filled, unmatched = 0, []
    for row in ws.rows:
        pid = ws.participant(row)
        if pid is None or pid not in grades:
            if row and any(cell.strip() for cell in row):
                unmatched.append(row[0])
            continue
        while len(row) < len(ws.header):
            row.append("")
        points, feedback = grades[pid]
        row[ws.grade_col] = f"{points:.2f}"
        if ws.feedback_col is not None:
            row[ws.feedback_col] = feedback
        filled += 1
    return filled, unmatched


def write_worksheet(ws: Worksheet, path: Path) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, dialect=ws.dialect, lineterminator="\n")
    writer.writerow(ws.header)
    writer.writerows(ws.rows)
    path.write_bytes((b"\xef\xbb\xbf" if ws.bom else b"") + buf.getvalue().encode("utf-8"))
