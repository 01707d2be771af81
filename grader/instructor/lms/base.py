"""Formats as plugins, after nbgrader's exchange and export plugins: a :class:`Collector` reads a
class in one format (a Moodle download, a folder of shader files) into :class:`Entry` objects,
and an :class:`Exporter` writes one output of a graded run (grades.csv, the report, the Moodle
worksheet, Moodle's feedback-files ZIP, Gradescope results). ``grader bulk`` reads with the first
collector that accepts the source and then runs every exporter that is enabled for the run, so a
new format is one class here and nothing in ``bulk``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from grader.instructor.lms.archive import Files, Member, open_source, unwrap
from grader.instructor.lms.pick import Pick, pick

if TYPE_CHECKING:
    from grader.engine.assignment import Assignment
    from grader.instructor.bulk import Summary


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
    problem: str | None = None  # why nothing could be chosen
    notes: list[str] = field(default_factory=list)
    # where it came from in a Moodle download (the feedback-files ZIP and the worksheet use it)
    moodle_name: str = ""  # the name part of the folder: full name, "Participant", group name, "<group>-<full name>"
    moodle_id: str = ""  # the number in the folder's name: a participant's, or a Moodle 4.1+ group's ("" for Default group)
    form: str = ""  # "4.1" (<name>_<id>_assignsubmission_file/), "pre-4.1" (…_file_/), "flat" (…_file_<file>)
    group: str = ""  # the Moodle group it belongs to, once the worksheet has told

    def choose(self, student_file: str, *, named: bool = True) -> None:
        got: Pick = pick(self.files, student_file, onlinetext=self.onlinetext, named=named)
        self.chosen, self.data, self.problem = got.chosen, got.data, got.problem
        self.notes.extend(got.notes)


@dataclass
class Collected:
    entries: list[Entry]
    skipped: list[str]  # unsafe or oversize members, clutter, names that are no entry, with the reason
    format: str = ""  # the collector's name


class Collector:
    """Reads one source format into entries."""

    name: ClassVar[str] = ""

    def is_entry(self, top: str) -> bool:
        """Whether a top-level name is one entry of this format (wrapper folders are taken off until one is)."""
        return False

    def accepts(self, files: Files) -> bool:
        raise NotImplementedError

    def entries(self, files: Files, skipped: list[str], student_file: str) -> list[Entry]:
        raise NotImplementedError


def collectors() -> list[Collector]:
    """Every collector, most specific first (the folder of files accepts anything)."""
    from grader.instructor.lms.folder import FolderCollector
    from grader.instructor.lms.moodle import MoodleCollector

    return [MoodleCollector(), FolderCollector()]


def collect(source: Path, student_file: str) -> Collected:
    """Entries of a Moodle ZIP, an unpacked Moodle folder or a folder of shader files, each with
    its file chosen while the source is open (nothing else of it is read); raises
    :class:`~grader.instructor.lms.archive.SourceError` for input that is none of these."""
    with open_source(source) as (files, skipped):
        for collector in collectors():
            unwrapped = unwrap(files, collector.is_entry)
            if collector.accepts(unwrapped):
                entries = collector.entries(unwrapped, skipped, student_file)
                entries.sort(key=lambda e: (e.full_name.lower(), e.identifier))
                return Collected(entries, skipped, collector.name)
    return Collected([], skipped)


@dataclass
class ExportContext:
    """What an exporter sees: the graded run and the options it was started with."""

    summary: "Summary"
    assignment: "Assignment"
    out: Path
    options: dict[str, Any] = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)  # every file the exporters wrote (for the manifest)
    messages: list[str] = field(default_factory=list)  # lines for the command's summary
    shared: dict[str, Any] = field(default_factory=dict)  # what one exporter leaves for a later one

    def wrote(self, path: Path) -> Path:
        self.written.append(path)
        return path


class Exporter:
    """Writes one output of a graded run."""

    name: ClassVar[str] = ""

    def enabled(self, ctx: ExportContext) -> bool:
        return True

    def write(self, ctx: ExportContext) -> None:
        raise NotImplementedError
