"""A graded run's data model, shared by ``bulk``, its report and feedback texts and every LMS
plugin (:mod:`grader.instructor.lms`): what a collector read (:class:`Entry`, :class:`Collected`),
an entry with its result (:class:`Row`), the whole run (:class:`Summary`) and what the worksheet
exporter did (:class:`WorksheetReport`). Data only, so a plugin depends on this module and never
on ``bulk`` (after nbgrader, whose plugins depend only on its data model)."""

from __future__ import annotations

import hashlib
import re
import statistics
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from grader.course.rules import Final, Schedule
from grader.engine.result import Result, Status, texture_label
from grader.i18n import Text
from grader.instructor.lms.archive import Member
from grader.instructor.lms.pick import Pick, pick

NO_GRADE = (Status.rejected, Status.crashed)  # no verdict on the shader: no grade (feedback.unusable)
KEY_CHARS = 100
# a key is a file name with ".json" and atomic_write's ".<8 hex>.tmp" after it: 255 bytes in all
KEY_BYTES = 255 - len(".json") - len(".00000000.tmp")
RESERVED_KEYS = {"", ".", "..", "_reference"}  # pictures/_reference/ holds the reference's pictures


def file_key(identifier: str, *, hashed: bool = False) -> str:
    """The name of an entry's files (``json/<key>.json``, ``thumbs/``, ``pictures/``,
    ``gradescope/``): the identifier with every character a file name should not hold made
    ``_`` (a Moodle number stays as it is). One longer than 100 characters (or than a file name's
    255 bytes allow), a name the output folders reserve (``_reference``, ``..``), or ``hashed``,
    is cut and followed by ``-`` and ten hex digits of the full identifier's SHA-256:
    identifiers that share their first 100 characters never share files, and a rerun finds the
    same names."""
    safe = re.sub(r"[^\w.-]", "_", identifier)
    if not hashed and len(safe) <= KEY_CHARS and len(safe.encode()) <= KEY_BYTES and safe not in RESERVED_KEYS:
        return safe
    digest = hashlib.sha256(identifier.encode("utf-8", errors="surrogatepass")).hexdigest()[:10]
    cut = safe[:KEY_CHARS - 11]
    while len(cut.encode()) > KEY_BYTES - 11:
        cut = cut[:-1]
    return f"{cut}-{digest}"


def texture_sets(results: Iterable[Result]) -> Counter[tuple[str, str]]:
    """How many graded results each texture set graded: ``{(assets kind, texture set id): n}``
    (the id is empty for a result stored before it was recorded). Results without a grade used
    no texture that counts for a score, so they are left out."""
    return Counter((r.assets, r.textures) for r in results if r.status == Status.graded)


def describe_sets(sets: Counter[tuple[str, str]]) -> str:
    """``12 graded with course textures 70db5538a749026f, 3 with built-in textures 44ea1d03356be5c5``."""
    parts = [f"{n} with {texture_label(kind)}" + (f" {ts}" if ts else " (set not recorded)")
             for (kind, ts), n in sets.most_common()]
    return ", ".join(parts)


class MixedTextures(Exception):
    """A run whose results were graded with more than one texture set: its grades are not one
    class's grades, so nothing is exported unless the instructor says so (``--allow-mixed``)."""

    def __init__(self, sets: Counter[tuple[str, str]], what: str) -> None:
        self.sets = sets
        super().__init__(f"{what}: results graded with different texture sets ({describe_sets(sets)}); grade them "
                         "again with one set (the course's: grader course show), or pass --allow-mixed")


@dataclass
class Entry:
    """One student's (or group's) submission."""

    identifier: str  # Moodle participant or group id, a group's name when it has no id, or the file's stem
    full_name: str
    kind: str  # "participant" (a student, or a Moodle 4.1+ group: only the worksheet tells), "blind", "group", "file"
    files: dict[str, Member] = field(default_factory=dict)  # name inside the entry -> the file, read only if chosen
    onlinetext: bytes | None = None  # a Moodle online-text submission's onlinetext.html
    chosen: str | None = None
    data: bytes | None = None
    problem: Text | None = None  # why nothing could be chosen (rendered in the reader's language)
    notes: list[Text] = field(default_factory=list)
    # where it came from in a Moodle download (the feedback-files ZIP and the worksheet use it)
    moodle_name: str = ""  # the name part of the folder: full name, "Participant", group name, "<group>-<full name>"
    moodle_id: str = ""  # the number in the folder's name: a participant's, or a Moodle 4.1+ group's ("" for Default group)
    form: str = ""  # "4.1" (<name>_<id>_assignsubmission_file/), "pre-4.1" (…_file_/), "flat" (…_file_<file>)
    group: str = ""  # the Moodle group it belongs to, once the worksheet has told
    submitted_at: datetime | None = None  # when it was submitted (the worksheet's Last modified (submission)), for --due
    extension_due: datetime | None = None  # the student's own due (Moodle's Status cell, or the course's extensions)
    late: Final | None = None  # its lateness, penalty and final score under the run's schedule (bulk --due)

    def final_score(self, result: Result) -> float:
        """The grade to enter: the score after the late penalty when the run has a schedule."""
        return self.late.final_score if self.late is not None and self.late.final_score is not None else result.score

    def choose(self, student_file: str, *, named: bool = True) -> None:
        got: Pick = pick(self.files, student_file, onlinetext=self.onlinetext, named=named)
        self.chosen, self.data, self.problem = got.chosen, got.data, got.problem
        self.notes.extend(got.notes)


@dataclass
class Collected:
    entries: list[Entry]
    skipped: list[str]  # unsafe or oversize members, clutter, names that are no entry, with the reason
    format: str = ""  # the collector's name


@dataclass
class Row:
    entry: Entry
    result: Result | None = None
    thumbnail: bytes | None = None
    reused: bool = False
    key: str = ""  # the name of its files (:func:`file_key`; bulk makes it unique in the class)

    def __post_init__(self) -> None:
        self.key = self.key or file_key(self.entry.identifier)


@dataclass
class WorksheetReport:
    """What filling the Moodle worksheet did, for the report and the command's summary."""

    path: Path | None = None
    filled: int = 0
    blank: int = 0  # no usable submission: grade left empty, the comment says why
    kept: int = 0  # a grade was already entered in Moodle (kept; --overwrite replaces it)
    overwritten: int = 0
    locked: int = 0  # "Grade can be changed: No"
    unmatched_rows: list[str] = field(default_factory=list)  # rows no submission fills (left as they were)
    unmatched_entries: list[str] = field(default_factory=list)  # submissions no row takes


@dataclass
class Summary:
    rows: list[Row]
    skipped: list[str]
    format: str = ""
    wall_s: float = 0.0
    workers: int = 0  # the local grading workers the run started (0: none, or Celery's)
    interrupted: bool = False
    reference_thumbnail: bytes | None = None
    worksheet: WorksheetReport | None = None
    messages: list[str] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)
    textures: Counter[tuple[str, str]] = field(default_factory=Counter)  # graded results per texture set (texture_sets)
    schedule: Schedule | None = None  # bulk --due: the late policy applied to every entry
    zone: str = "Asia/Tokyo"  # the course's: how the run's times are read and shown

    @property
    def unmatched(self) -> list[str]:
        return self.worksheet.unmatched_rows if self.worksheet else []

    def graded(self) -> list[Row]:
        return [r for r in self.rows if r.result and r.result.status == Status.graded]

    def errors(self) -> list[Row]:
        return [r for r in self.rows if r.result and r.result.status != Status.graded]

    def final_scores(self) -> list[float]:
        """The grade that counts of every entry that earns one, as the worksheet and grades.csv
        give it: after the late penalty (:meth:`Entry.final_score`), a compile or link error (or
        an endless loop) a 0 that counts. Entries with nothing gradable, a file that is no
        shader, or a grader failure earn none (their grade stays blank) and are left out."""
        return [r.entry.final_score(r.result) for r in self.rows
                if r.result is not None and r.entry.data is not None and r.result.status not in NO_GRADE]

    def median(self) -> float | None:
        """The median of :meth:`final_scores` (None without any)."""
        scores = self.final_scores()
        return statistics.median(scores) if scores else None
