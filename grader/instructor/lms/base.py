"""Formats as plugins, after nbgrader's exchange and export plugins: a :class:`Collector` reads a
class in one format (a Moodle download, a folder of shader files) into
:class:`~grader.instructor.run.Entry` objects, and an :class:`Exporter` writes one output of a
graded run (grades.csv, the report, the Moodle worksheet, Moodle's feedback-files ZIP, Gradescope
results). Plugins depend on these base classes and the run model (:mod:`grader.instructor.run`)
only; :mod:`.registry` names the plugins a run uses, so a new format is one class and nothing in
``bulk``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from grader.instructor.lms.archive import Files
from grader.instructor.run import Entry, Summary

if TYPE_CHECKING:
    from grader.engine.assignment import Assignment


class Collector:
    """Reads one source format into entries. ``prepare`` and ``check`` let a format bring inputs
    of its own (the Moodle worksheet); they run for every registered collector, whichever one
    reads the source, so an input that needs this format is refused for another."""

    name: ClassVar[str] = ""

    def is_entry(self, top: str) -> bool:
        """Whether a top-level name is one entry of this format (wrapper folders are taken off until one is)."""
        return False

    def accepts(self, files: Files) -> bool:
        raise NotImplementedError

    def entries(self, files: Files, skipped: list[str], student_file: str) -> list[Entry]:
        raise NotImplementedError

    def prepare(self, options: dict[str, Any]) -> None:
        """Read and check this format's own inputs named in the run's ``options`` before the
        source is read or anything graded, leaving what was read in ``options`` for the exporters."""

    def check(self, entries: list[Entry], options: dict[str, Any]) -> None:
        """Hold those inputs against the entries collected (by any collector); raise when they
        cannot belong together."""


@dataclass
class ExportContext:
    """What an exporter sees: the graded run and the options it was started with."""

    summary: Summary
    assignment: Assignment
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
    pictures: ClassVar[bool] = False  # needs each visible case's render, reference and difference graded
    folders: ClassVar[tuple[str, ...]] = ()  # folders of ``out`` it writes per-entry files into (tidied by bulk)

    def enabled(self, ctx: ExportContext) -> bool:
        """Whether it runs; asked before grading too (the summary's rows hold no results yet)."""
        return True

    def write(self, ctx: ExportContext) -> None:
        raise NotImplementedError
