"""Which plugins a run uses, named by import path (``module:Class``, as otter-grader names its
plugins), and :func:`collect`, which reads a source with the first collector that accepts it.
Loading by name keeps the base module and ``bulk`` free of any concrete format: a new format is
one class and its line here."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path

from grader.instructor.lms.archive import open_source, unwrap
from grader.instructor.lms.base import Collector, Exporter
from grader.instructor.run import Collected

# most specific first: the folder of files accepts anything
COLLECTORS = (
    "grader.instructor.lms.moodle:MoodleCollector",
    "grader.instructor.lms.folder:FolderCollector",
)
# in the order they run: the Moodle worksheet before the feedback files (which show its grades),
# the class report last (it lists what the others left unmatched)
EXPORTERS = (
    "grader.instructor.lms.exporters:GradesCsvExporter",
    "grader.instructor.lms.moodle:MoodleWorksheetExporter",
    "grader.instructor.lms.moodle:MoodleFeedbackZipExporter",
    "grader.instructor.lms.gradescope:GradescopeExporter",
    "grader.instructor.lms.exporters:ReportExporter",
)


def load(name: str) -> type:
    """The class that ``"package.module:Class"`` names."""
    module, _, attr = name.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"no plugin {name!r}: {exc}") from exc


def collectors(names: Sequence[str] = COLLECTORS) -> list[Collector]:
    return [load(n)() for n in names]


def exporters(names: Sequence[str] = EXPORTERS) -> list[Exporter]:
    return [load(n)() for n in names]


def collect(source: Path, student_file: str, using: Sequence[Collector] | None = None) -> Collected:
    """Entries of a Moodle ZIP, an unpacked Moodle folder or a folder of shader files (or what
    ``using`` reads), each with its file chosen while the source is open (nothing else of it is
    read); raises :class:`~grader.instructor.lms.archive.SourceError` for input that is none of these."""
    with open_source(source) as (files, skipped):
        for collector in (collectors() if using is None else using):
            unwrapped = unwrap(files, collector.is_entry)
            if collector.accepts(unwrapped):
                entries = collector.entries(unwrapped, skipped, student_file)
                entries.sort(key=lambda e: (e.full_name.lower(), e.identifier))
                return Collected(entries, skipped, collector.name)
    return Collected([], skipped)
