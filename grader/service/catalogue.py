"""The installed assignments as the service sees them: every spec loaded once, not per request.

:class:`CatalogueCache` (one per app) keeps a :class:`Catalogue` and loads it again only when
the spec files change: each request compares the assignment roots and the stat of every
``assignment.toml`` and ``calibration/calibration.toml`` with those it was loaded from (a few
stats, what listing the assignments cost before). So a broken edit is seen by the next request,
and no upload is accepted for a spec that does not load. Routes and pages take the request's
catalogue as ``CatalogueDep`` (grader/service/deps.py); the checks that answer 404, 503 or 422
are in grader/service/views.py.
"""

from __future__ import annotations

import logging
import os
import stat
import threading
from dataclasses import dataclass

from grader.engine import assignment as assignment_mod
from grader.engine.assignment import Assignment, SpecError, UnknownAssignment

log = logging.getLogger("grader")

_Stat = tuple[int, int, int, int] | None  # (device, inode, mtime_ns, size) of a regular file, or None


@dataclass(frozen=True)
class Catalogue:
    """The installed assignments at one moment, by name: each one's loaded spec, or the
    :class:`~grader.engine.assignment.SpecError` its spec raised."""

    specs: dict[str, Assignment | SpecError]

    def names(self) -> list[str]:
        """Every installed assignment, those whose spec does not load too (as ``available()``)."""
        return list(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self.specs

    def loaded(self) -> list[Assignment]:
        """The assignments whose spec loads, by name (as ``catalogue()``): a broken one is left
        out, so that a typo in one assignment takes no page that lists them down."""
        return [a for a in self.specs.values() if isinstance(a, Assignment)]

    def load(self, name: str) -> Assignment:
        """``name``'s assignment, as :func:`grader.engine.assignment.load` gives it; its
        :class:`SpecError` (a new one each time: a cached exception raised again would keep
        every traceback) or :class:`UnknownAssignment`."""
        entry = self.specs.get(name)
        if entry is None:
            raise UnknownAssignment(f"no assignment {name!r} (installed: {', '.join(self.specs) or 'none'})")
        if isinstance(entry, SpecError):
            raise SpecError(*entry.args)
        return entry


def _stat(path: str) -> _Stat:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size) if stat.S_ISREG(st.st_mode) else None


def _files() -> tuple:
    """What a catalogue was loaded from: each assignment root, and in it each folder's spec and
    calibration file (their stat: an edit, or a file replaced by an editor's rename, changes it).
    Taken on every request, so with plain strings and ``os.scandir`` (Path objects made it a
    millisecond of the web process's CPU per upload)."""
    out = []
    for root in assignment_mod.shaders_roots():
        folders = []
        try:
            entries = sorted((e.name, e.path) for e in os.scandir(root) if e.is_dir())
        except OSError:  # no such root (or not a folder): no assignments from it
            entries = []
        for name, path in entries:
            spec = _stat(os.path.join(path, "assignment.toml"))
            if spec is not None:
                folders.append((name, spec, _stat(os.path.join(path, "calibration", "calibration.toml"))))
        out.append((str(root), tuple(folders)))
    return tuple(out)


def _load_all() -> Catalogue:
    specs: dict[str, Assignment | SpecError] = {}
    for name in assignment_mod.available():
        try:
            specs[name] = assignment_mod.load(name)
        except SpecError as exc:
            log.error("assignment %s left out: %s", name, exc)
            specs[name] = exc
        except UnknownAssignment:
            continue  # removed while it was being listed
    return Catalogue(specs)


class CatalogueCache:
    """One app's catalogue, loaded again when its files change (see the module's docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._files: tuple | None = None
        self._catalogue = Catalogue({})

    def current(self) -> Catalogue:
        """The catalogue as the files are now. Their stat is taken before they are read, so an
        edit during a load is seen by the next call."""
        files = _files()
        with self._lock:
            if files != self._files:
                self._catalogue, self._files = _load_all(), files
            return self._catalogue
