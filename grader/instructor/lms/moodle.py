"""Moodle: "Download all submissions" (ZIP or unpacked folder) in; the offline grading worksheet
filled and a feedback-files ZIP out.

Entry names follow Moodle's own code (moodle/moodle):

- mod/assign/classes/downloader.php (4.1+), ``get_student_prefix``: a student's prefix is
  ``clean_filename(str_replace('_', ' ', fullname) . '_' . uniqueid)``, with the word
  "Participant" for the name under blind marking; with group submissions it is one prefix per
  group, ``clean_filename(str_replace('_', ' ', groupname) . '_' . groupid)``, or
  "Default group" with no id for students in no group. Files go to
  ``<prefix>_assignsubmission_file<filepath><name>`` (a folder per entry, "Download
  submissions in folders") or ``<prefix>_assignsubmission_file_<name>`` (flat);
  online text is ``<prefix>_assignsubmission_onlinetext/onlinetext.html``.
- mod/assign/locallib.php ``download_submissions`` (3.1 to 4.0): the prefix is
  ``clean_filename(str_replace('_', ' ', groupname . fullname) . '_' . uniqueid)`` with
  ``groupname`` "<group name>-" (or "Default group-") in group mode, so each member has an entry
  of their own, and folders end in ``_assignsubmission_file_/``.
- ``clean_filename`` is ``clean_param(…, PARAM_FILE)`` (lib/classes/param.php): control
  characters and ``& < > " ` | ' : \\ /`` are removed, so a name with quotes loses them.

Names never hold ``_`` (replaced by a space), which is how Moodle's own feedback importer reads
them back (mod/assign/feedback/file/importziplib.php, ``is_valid_filename_for_import``: each path
part is ``explode('_', part, 5)``, ``[1]`` the number, ``[2]`` the plugin type, ``[3]`` the
plugin, ``[4]`` the rest). This module reads them the same way.

Which worksheet row a download entry fills: the identifier's number for a student; with the
worksheet's Group column (group submissions), every row whose group is the entry's group
(4.1+, where the number is the group's id, not a participant's; "Default group" has none), or
the member's own row for a pre-4.1 ``<group>-<full name>_<id>`` entry.
"""

from __future__ import annotations

import re
import zipfile
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path, PurePosixPath
from typing import Any, TypeVar

from grader.fileio import atomic_open, atomic_write
from grader.instructor.feedback import feedback_html, feedback_page, unusable
from grader.instructor.lms import worksheet as ws_mod
from grader.instructor.lms.archive import MAX_MEMBER_BYTES, Files
from grader.instructor.lms.base import Collector, ExportContext, Exporter
from grader.instructor.lms.moodletime import MoodleTimeError, parse_moodle_time
from grader.instructor.lms.worksheet import Worksheet, WorksheetError, unformat_float
from grader.instructor.run import Entry, WorksheetReport

__all__ = ["MoodleCollector", "MoodleWorksheetExporter", "MoodleFeedbackZipExporter", "parse_name", "clean_filename",
           "read_worksheet", "match_rows", "check_worksheet_matches", "MAX_MEMBER_BYTES"]

WORKSHEET = "moodle_worksheet"  # the run's option that holds the worksheet read (a Worksheet), for the exporter

PARTICIPANT = "Participant"  # get_string('participant', 'assign')
_PARAM_FILE = re.compile(r"[\x00-\x1f\x7f]|[&<>\"`|':\\/]")  # clean_param_value_file, lib/classes/param.php

T = TypeVar("T")


def clean_filename(name: str) -> str:
    """Moodle's ``clean_filename``: PARAM_FILE's characters removed."""
    return _PARAM_FILE.sub("", name)


def prefix_name(name: str) -> str:
    """A name as it appears in a download's prefix: ``_`` made a space, then cleaned."""
    return clean_filename(name.replace("_", " "))


@dataclass
class NameParts:
    name: str  # full name, "Participant", a group's name, "<group>-<full name>"
    number: str | None  # participant or group id; None for "Default group"
    plugin: str  # "file", "onlinetext", ...
    rest: str | None  # None: "<…>_file" (4.1+ folder); "": "<…>_file_" (pre-4.1 folder); text: a flat file's name


def parse_name(top: str) -> NameParts | None:
    """A download's top-level name split as importziplib.php does (``explode('_', …, 5)``)."""
    parts = top.split("_", 4)
    if len(parts) >= 4 and parts[1].isdigit() and parts[2] == "assignsubmission" and parts[3]:
        return NameParts(parts[0], parts[1], parts[3], parts[4] if len(parts) == 5 else None)
    parts = top.split("_", 3)  # downloader.php: "Default group" has no id
    if len(parts) >= 3 and parts[1] == "assignsubmission" and parts[2] and not parts[0].isdigit():
        return NameParts(parts[0], None, parts[2], parts[3] if len(parts) == 4 else None)
    return None


class MoodleCollector(Collector):
    name = "moodle"

    def is_entry(self, top: str) -> bool:
        return parse_name(top) is not None

    def accepts(self, files: Files) -> bool:
        return any(parse_name(f.split("/", 1)[0]) for f, _ in files)

    def entries(self, files: Files, skipped: list[str], student_file: str) -> list[Entry]:
        entries: dict[tuple[str, str], Entry] = {}
        strangers: set[str] = set()
        for path, member in files:
            top, _, inner = path.partition("/")
            parts = parse_name(top)
            if parts is None:
                strangers.add(top)
                continue
            entry = self._entry(entries, parts)
            if parts.rest:  # flat: "<prefix>_assignsubmission_file_<name>"
                entry.form = entry.form or "flat"
                inner = inner or parts.rest
            else:
                entry.form = "pre-4.1" if parts.rest == "" else "4.1"
            if not inner or inner.endswith("/"):
                continue
            if parts.plugin == "onlinetext":  # onlinetext.html; files embedded in the text are not the shader
                if PurePosixPath(inner).name == "onlinetext.html":
                    entry.onlinetext = member.read()  # None (said in skipped) when it cannot be read
            elif parts.plugin == "file":
                entry.files[inner] = member
        skipped += [f"{s}: not a Moodle submission (no <name>_<id>_assignsubmission_<plugin>)" for s in sorted(strangers)]
        for entry in entries.values():
            entry.choose(student_file)
        return list(entries.values())

    def prepare(self, options: dict[str, Any]) -> None:
        """The worksheet (``options["worksheet"]``, a path), read and checked before anything is
        graded (a :class:`WorksheetError` says why not)."""
        if options.get("worksheet") is not None:
            options[WORKSHEET] = read_worksheet(options["worksheet"], encoding=options.get("encoding", "auto"),
                                                delimiter=options.get("delimiter"))

    def check(self, entries: list[Entry], options: dict[str, Any]) -> None:
        """A worksheet must fill a row of the class collected (:func:`check_worksheet_matches`);
        with a schedule (``bulk --due``), each entry's submission time is read from it
        (:func:`read_submission_times`)."""
        if options.get(WORKSHEET) is not None:
            matches = check_worksheet_matches(options[WORKSHEET], entries)
            if options.get("schedule") is not None:
                read_submission_times(options[WORKSHEET], matches, options.get("zone") or "Asia/Tokyo")
                read_extensions(options[WORKSHEET], matches, options.get("zone") or "Asia/Tokyo",
                                options.get("extensions") or {})

    @staticmethod
    def _entry(entries: dict[tuple[str, str], Entry], p: NameParts) -> Entry:
        if p.number is None:
            key, make = ("group", p.name), lambda: Entry(p.name, p.name, "group")
        elif p.name == PARTICIPANT or p.name.endswith("-" + PARTICIPANT):
            full = f"{PARTICIPANT} {p.number}" if p.name == PARTICIPANT else f"{p.name} {p.number}"
            key, make = ("blind", p.number), lambda: Entry(p.number, full, "blind")  # type: ignore[arg-type]
        else:
            key, make = ("participant", p.number), lambda: Entry(p.number, p.name, "participant")  # type: ignore[arg-type]
        if key not in entries:
            entries[key] = make()
            entries[key].moodle_name, entries[key].moodle_id = p.name, p.number or ""
        return entries[key]


# --- the worksheet -------------------------------------------------------------------------------

def read_worksheet(path: Path, *, encoding: str = "auto", delimiter: str | None = None) -> Worksheet:
    return ws_mod.read(path, encoding=encoding, delimiter=delimiter)


@dataclass
class Matches:
    rows: dict[int, Entry] = field(default_factory=dict)  # worksheet row -> the entry that grades it
    unmatched: list[Entry] = field(default_factory=list)  # Moodle entries no row takes


def _key(name: str) -> str:
    return prefix_name(name).strip().casefold()


def match_rows(ws: Worksheet, entries: list[Entry]) -> Matches:
    """Which entry grades which worksheet row (see the module's docstring)."""
    got = Matches()
    by_number = {ws.participant(i): i for i in range(len(ws.rows))}
    teams = "group" in ws.roles
    groups: dict[str, list[int]] = defaultdict(list)
    for i in range(len(ws.rows)):
        if teams and (ws.cell(i, "group") or "").strip():
            groups[_key(ws.cell(i, "group") or "")].append(i)
    for entry in entries:
        if entry.kind == "file":
            continue
        rows = _rows_for(ws, entry, by_number, groups, teams)
        if not rows:
            got.unmatched.append(entry)
        for i in rows:
            got.rows.setdefault(i, entry)
    return got


def _rows_for(ws: Worksheet, entry: Entry, by_number: dict, groups: dict[str, list[int]], teams: bool) -> list[int]:
    name = _key(entry.moodle_name)
    if not entry.moodle_id:  # "Default group": its members are the rows of that group
        rows = groups.get(name, [])
        if rows:
            entry.group = ws.cell(rows[0], "group") or ""
        return rows
    row = by_number.get(entry.moodle_id)
    if not teams:
        return [row] if row is not None else []
    if row is not None:  # a member's own entry (pre-4.1: "<group>-<full name>", or "<group>-Participant")
        full, grp = _key(ws.cell(row, "fullname") or ""), _key(ws.cell(row, "group") or "")
        blind = _key(PARTICIPANT)
        if name in {full, f"{grp}-{full}", blind, f"{grp}-{blind}"}:
            entry.group = ws.cell(row, "group") or ""
            return [row]
    if name in groups and entry.form != "pre-4.1":  # 4.1+: the number is the group's id
        rows = groups[name]
        entry.kind, entry.group = "group", ws.cell(rows[0], "group") or ""
        return rows
    if row is not None and entry.form == "pre-4.1":  # before 4.1 the number is always a participant's
        return [row]
    return []


def points(score: float, max_score: float, worksheet_max: str | None) -> tuple[str, str | None]:
    """The grade to write, on the worksheet's scale, and the maximum as shown ("8.50", "10.00").

    Moodle's importer skips a grade above the assignment's maximum and takes a lower one at face
    value (feedback/offline/locallib.php ``process_import_grades``), so a 0-100 score is
    converted to the worksheet's ``Maximum Grade``, rounded to the decimals Moodle shows it with
    (gradingtable.php ``col_grademax``: ``format_float(grade, decimals)``), never above it, in its
    decimal separator. Without the column the grader's own scale is written."""
    if worksheet_max is None or unformat_float(worksheet_max) is None:
        return f"{score:.2f}", None
    shown = worksheet_max.strip()
    maximum = unformat_float(shown) or 0.0
    sep = "," if "," in shown and "." not in shown else "."
    decimals = len(re.split(r"[.,]", shown, maxsplit=1)[1]) if re.search(r"[.,]", shown) else 0
    value = Decimal(repr(score / max_score * maximum)) if max_score else Decimal(0)
    value = min(max(value, Decimal(0)), Decimal(repr(maximum)))
    q = value.quantize(Decimal(1).scaleb(-decimals), rounding=ROUND_HALF_UP)
    return f"{q:.{decimals}f}".replace(".", sep), shown


class MoodleWorksheetExporter(Exporter):
    """The offline grading worksheet with Grade and Feedback comments filled (see :mod:`.worksheet`)."""

    name = "moodle-worksheet"

    def enabled(self, ctx: ExportContext) -> bool:
        return ctx.options.get(WORKSHEET) is not None

    def write(self, ctx: ExportContext) -> None:
        ws: Worksheet = ctx.options[WORKSHEET]
        report = WorksheetReport()
        result_of = {id(row.entry): row.result for row in ctx.summary.rows}
        matches = match_rows(ws, [row.entry for row in ctx.summary.rows])
        grades: dict[int, str] = {}  # id(entry) -> "8.50 / 10.00", for the feedback pages
        for i in range(len(ws.rows)):
            entry = matches.rows.get(i)
            if entry is None:
                if any(v.strip() for v in ws.rows[i].values()):
                    report.unmatched_rows.append(ws.cell(i, "identifier") or f"row {i + 2}")
                continue
            shown = fill_row(ws, i, entry, result_of.get(id(entry)), ctx.options, report)
            if shown:
                grades[id(entry)] = shown
        report.unmatched_entries = [f"{e.moodle_name} ({e.moodle_id or 'no id'})" for e in matches.unmatched]
        target = ctx.out / ws.path.name
        if target.resolve() == ws.path.resolve():  # never write over the worksheet that was read
            target = ctx.out / f"{ws.path.stem}-filled{ws.path.suffix}"
        atomic_write(ctx.wrote(target), ws.render())
        report.path = target
        ctx.shared["worksheet"] = report
        ctx.shared["grades"] = grades


def fill_row(ws: Worksheet, i: int, entry: Entry, result, options: dict, report: WorksheetReport) -> str | None:
    """Fill row ``i`` from ``entry``'s result, by the rules above; returns the grade as shown
    against the worksheet's maximum ("8.50 / 10.00") when one was written."""
    if result is None:  # the run was interrupted before this entry
        return None
    if (ws.cell(i, "canchange") or "").strip().lower() in ws_mod.NO_ANSWERS:
        report.locked += 1  # Moodle would skip it (grading_disabled)
        return None
    why = unusable(result, entry)
    zero = bool(why) and options.get("missing_as_zero", False)
    text, shown_max = points(0.0 if why else entry.final_score(result), result.max_score, ws.cell(i, "maxgrade"))
    if why and not zero:
        text = ""
    existing = (ws.cell(i, "grade") or "").strip()
    if existing not in ("", "-"):
        if not options.get("overwrite") or not text:
            report.kept += 1  # a grade entered in Moodle stays, and the row with it
            return None
        report.overwritten += unformat_float(existing) != unformat_float(text)
    shown = f"{text} / {shown_max}" if shown_max is not None and text else None
    ws.set(i, "grade", text)
    ws.set(i, "feedback", feedback_html(result, entry, grade=shown, zero=zero, lang=options.get("lang")))
    if text:
        report.filled += 1
    else:
        report.blank += 1
    return shown


def read_submission_times(ws: Worksheet, matches: Matches, zone: str) -> None:
    """Each matched entry's submission time, from the worksheet's "Last modified (submission)"
    column in the forms Moodle writes in English and Japanese (:mod:`.moodletime`), read in the
    course's ``zone`` (Moodle writes the downloading user's zone and does not name it: the
    instructor's, which is the course's). A group's entry takes its members' latest. A cell
    that does not read refuses the run, naming the row: a lateness guessed wrong is a grade
    wrong. "-" (no submission) leaves the entry without a time (on time)."""
    if "submitted" not in ws.roles:
        raise WorksheetError("--due needs the worksheet's Last modified (submission) column (lastmodifiedsubmission); "
                             "download the grading worksheet again from Moodle")
    for i, entry in sorted(matches.rows.items()):
        at = _row_time(ws, i, ws.cell(i, "submitted") or "", zone, "the submission time {text}")
        if at is not None and (entry.submitted_at is None or at > entry.submitted_at):
            entry.submitted_at = at


def _row_time(ws: Worksheet, i: int, text: str, zone: str, what: str) -> datetime | None:
    """A time Moodle wrote in row ``i`` (None for its "no time"); one that does not read refuses
    the run, naming the row and ``what`` it was (``{text}``: the cell's text, quoted)."""
    try:
        return parse_moodle_time(text, zone)
    except MoodleTimeError as exc:
        who = ws.cell(i, "identifier") or ""
        raise WorksheetError(f"worksheet row {i + 2} ({who}): {what.format(text=repr(text))} cannot be read "
                             f"({exc}); nothing was graded") from None


def by_email(ws: Worksheet, i: int, known: dict[str, T]) -> T | None:
    """What ``known`` (keyed by case-folded student id and e-mail address) holds for the student
    of row ``i``: the row's e-mail address, else its local part as a student id. How a row names
    a student of the course's data directory (its extensions, the service's grades)."""
    email = (ws.cell(i, "email") or "").strip().casefold()
    return known.get(email) or (known.get(email.partition("@")[0]) if email else None)


def read_extensions(ws: Worksheet, matches: Matches, zone: str, stored: dict[str, datetime]) -> None:
    """Each matched entry's own due: the extension Moodle granted, from its row's Status cell
    (:func:`.worksheet.extension_in_status`, read like the submission times), else the course's
    extension for the student whose id or e-mail address is the row's e-mail address
    (``stored``, case folded). A group's entry takes its members' latest. A time in the cell that
    does not read refuses the run, naming the row."""
    for i, entry in sorted(matches.rows.items()):
        text = ws_mod.extension_in_status(ws.cell(i, "status") or "")
        at = _row_time(ws, i, text, zone, "the extension {text} in its Status") if text is not None else None
        if at is None:
            at = by_email(ws, i, stored)
        if at is not None and (entry.extension_due is None or at > entry.extension_due):
            entry.extension_due = at


# --- feedback files --------------------------------------------------------------------------------

def feedback_folder(entry: Entry) -> str | None:
    """The folder Moodle's "Upload multiple feedback files in a zip" gives to this entry's
    participant (or group): ``<name>_<number>_assignfeedback_file_``.

    importziplib.php splits each path part with ``explode('_', part, 5)``: ``[1]`` must be a
    number it knows (a participant's unique id; under 4.1+ group submissions a group's id), and
    ``[2]``/``[3]`` name the feedback plugin (``assignfeedback``, ``file``); what follows the
    fourth ``_`` and the rest of the path is the file's name. The trailing ``_`` is the form both
    the 4.1+ importer and older ones take. None for an entry with no number (Default group)."""
    if not entry.moodle_id:
        return None
    name = prefix_name(entry.moodle_name) or PARTICIPANT
    return f"{name}_{entry.moodle_id}_assignfeedback_file_"


class MoodleFeedbackZipExporter(Exporter):
    """A ZIP for "Upload multiple feedback files in a zip": one self-contained HTML page per
    entry (grade, summary, each visible case's pictures, the compiler's messages)."""

    name = "moodle-feedback-zip"
    pictures = True

    def enabled(self, ctx: ExportContext) -> bool:
        return ctx.options.get("feedback_zip", True) and any(row.entry.moodle_id for row in ctx.summary.rows)

    def write(self, ctx: ExportContext) -> None:
        """Each page is built, compressed and written to the file in turn (zipfile streams to
        the open file), so memory holds one page however big the class."""
        a = ctx.assignment.name
        grades = ctx.shared.get("grades", {})
        pictures_of = ctx.shared.get("pictures_of", lambda key: {})
        path = ctx.wrote(ctx.out / f"{a}-moodle-feedback.zip")
        written, without = 0, []
        with atomic_open(path, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
            for row in ctx.summary.rows:
                folder = feedback_folder(row.entry)
                if row.result is None:
                    continue
                if folder is None:
                    without.append(row.entry.full_name)
                    continue
                page = feedback_page(row.result, row.entry, title=f"{a}: {row.entry.full_name}",
                                     grade=grades.get(id(row.entry)), pictures=pictures_of(row.key),
                                     lang=ctx.options.get("lang"))
                zf.writestr(f"{folder}/{a}-feedback.html", page.encode("utf-8"))
                written += 1
        ctx.shared["feedback_zip"] = path
        ctx.messages.append(f"feedback files: {path} ({written} entries; upload with \"Upload multiple feedback files in a zip\")")
        if without:
            ctx.messages.append(f"  no feedback file for {', '.join(without)}: Moodle's importer needs a number in the "
                                "folder's name (the members' feedback is in the worksheet's comments)")


class NoRowMatches(WorksheetError):
    """The worksheet and the download have no participant in common."""


def check_worksheet_matches(ws: Worksheet, entries: list[Entry]) -> Matches:
    """The matches, or a :class:`WorksheetError` when a Moodle download fills no row at all
    (the worksheet of another assignment or course, or a worksheet for a folder of files)."""
    m = match_rows(ws, entries)
    if not m.rows:
        moodle_entries = [e for e in entries if e.kind != "file"]
        if not moodle_entries:
            raise NoRowMatches("the worksheet needs a Moodle download (\"Download all submissions\"): "
                                 "the entries of this source carry no participant numbers")
        raise NoRowMatches(f"no row of {ws.path.name} matches any of the {len(moodle_entries)} submissions "
                             "(is it the worksheet of this assignment? Download both from the same assignment's "
                             "Submissions page)")
    return m
