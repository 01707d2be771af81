"""A folder (or ZIP) of shader files: ``alice.frag`` is the student ``alice``; a sub-folder
``bob/`` with files in it is the student ``bob`` (his files chosen by :mod:`.pick`)."""

from __future__ import annotations

from pathlib import PurePosixPath

from grader.instructor.lms.archive import Files
from grader.instructor.lms.base import Collector
from grader.instructor.run import Entry


class FolderCollector(Collector):
    name = "folder"

    def accepts(self, files: Files) -> bool:
        return True

    def entries(self, files: Files, skipped: list[str], student_file: str) -> list[Entry]:
        by_key: dict[str, Entry] = {}
        singles: set[str] = set()
        for name, member in files:
            top, _, inner = name.partition("/")
            if "/" in name:  # a file in a sub-folder (or the folder itself, empty): the folder is the student
                entry = by_key.setdefault(top, Entry(top, top, "file"))
                if inner and not inner.endswith("/"):
                    entry.files[inner] = member
            else:
                stem = PurePosixPath(top).stem
                entry = by_key.setdefault(stem, Entry(stem, stem, "file"))
                entry.files[top] = member
                singles.add(stem)
        for key, entry in by_key.items():
            entry.choose(student_file, named=key not in singles)
        return list(by_key.values())
