"""Submissions: their sources and pictures (content-addressed files) and their rows, from the
durable accept (with the hourly caps) through grading to a requeue.

A submission is accepted only after its source file is fsynced and its row committed, so a
crash after the answer loses nothing; rows left ``queued`` or ``running`` by a crash are graded
again at the next start.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import secrets
import sqlite3
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from grader.course.clock import from_epoch, show
from grader.db import Database, Part, is_disk_full
from grader.fileio import atomic_write
from grader.i18n import N_, Text
from grader.service.accounts import User

SCHEMA = """
CREATE TABLE IF NOT EXISTS submissions (
    id TEXT PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users(id),
    assignment TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    filename TEXT NOT NULL DEFAULT '',
    size INTEGER NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    status TEXT,
    score REAL,
    result_json TEXT,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    grade_s REAL,
    attempts INTEGER NOT NULL DEFAULT 0,
    detail TEXT  -- why an unfinished submission waits (the result could not be stored): shown to the student
);
CREATE INDEX IF NOT EXISTS submissions_by_user ON submissions (user_id, assignment, created_at);
CREATE INDEX IF NOT EXISTS submissions_by_state ON submissions (state, created_at);
"""

# every read of submissions: the row and its student's id and name
SELECT = "SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id"

# a finished submission back in the queue, its verdict cleared (requeue, requeue_assignment add the WHERE)
_REQUEUE = ("UPDATE submissions SET state='queued', status=NULL, score=NULL, result_json=NULL, "
            "started_at=NULL, finished_at=NULL, detail=NULL ")


@dataclass
class Submission:
    id: str
    user_id: int
    assignment: str
    sha256: str
    filename: str
    size: int
    state: str
    status: str | None
    score: float | None
    result_json: str | None
    created_at: float
    started_at: float | None
    finished_at: float | None
    grade_s: float | None
    attempts: int
    student_id: str = ""
    name: str = ""
    detail: str | None = None  # why it is still unfinished, e.g. the result could not be stored

    @classmethod
    def from_row(cls, r: sqlite3.Row) -> Submission:
        keys = r.keys()
        return cls(**{k: r[k] for k in ("id", "user_id", "assignment", "sha256", "filename", "size", "state", "status",
                                        "score", "result_json", "created_at", "started_at", "finished_at", "grade_s",
                                        "attempts")},
                   student_id=r["student_id"] if "student_id" in keys else "", name=r["name"] if "name" in keys else "",
                   detail=r["detail"] if "detail" in keys else None)


class RateLimited(Exception):
    """A submission over the hourly cap; ``retry_after`` is whole seconds until one is allowed."""

    def __init__(self, text: Text, retry_after: int, limit: int, scope: str):
        super().__init__(text.render())
        self.text, self.message = text, text.render()
        self.retry_after, self.limit, self.scope = retry_after, limit, scope


def retry_after(times: list[float], limit: int, window_s: float, now: float) -> float:
    """Seconds until fewer than ``limit`` of ``times`` (oldest first) are inside the window."""
    if limit <= 0 or len(times) < limit:
        return 0.0
    return max(times[len(times) - limit] + window_s - now, 0.0)


def _write_once(path: Path, data: bytes, *, durable: bool) -> bool:
    """Write a content-addressed file unless it is already there (atomically, fsynced with its
    folder when ``durable``; a failed write leaves no temporary file). True if this call wrote it."""
    if path.is_file() and path.stat().st_size == len(data):
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data, durable=durable)
    return True


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:80]


class SubmissionStore(Part):
    """The ``submissions`` table and the files under ``sources/``, ``pictures/`` and ``images/``."""

    def __init__(self, database: Database):
        super().__init__(database)
        (self.root / "sources").mkdir(exist_ok=True)
        (self.root / "images").mkdir(exist_ok=True)
        # sid -> detail for submissions whose note the disk would not take (a full disk refuses even
        # a small UPDATE): they read as queued with that detail until a write succeeds
        self._notes: dict[str, str] = {}

    def _add_detail(self) -> None:
        """submissions.detail for a data directory from before."""
        if "detail" not in self._columns(self._db, "submissions"):
            self._db.execute("ALTER TABLE submissions ADD COLUMN detail TEXT")

    # --- sources and pictures ----------------------------------------------------------------

    def source_path(self, sha256: str) -> Path:
        return self.root / "sources" / sha256[:2] / sha256

    def put_source(self, data: bytes) -> str:
        """Write ``data`` under its SHA-256 (durably) and return the hash."""
        sha = hashlib.sha256(data).hexdigest()
        _write_once(self.source_path(sha), data, durable=True)
        return sha

    def read_source(self, sha256: str) -> bytes:
        return self.source_path(sha256).read_bytes()

    def _link_picture(self, picture: bytes, ext: str, target: Path) -> Path | None:
        """Store ``picture`` once under its hash and hard-link it at ``target`` (a copy where
        the file system has no hard links). Pictures can be made again, so no fsync.

        Whatever ``target`` held before is replaced, atomically (a link or copy at a temporary
        name, then a rename): a regrade after the assets changed shows its own pictures. Returns
        the stored picture's path when this call created it (so that a failed result can take
        it away again), else None."""
        sha = hashlib.sha256(picture).hexdigest()
        blob = self.root / "pictures" / sha[:2] / f"{sha}.{ext}"
        created = _write_once(blob, picture, durable=False)
        try:
            if os.path.samefile(blob, target):  # a redelivered grading: the same picture, in place
                return blob if created else None
        except OSError:
            pass  # no picture there yet
        tmp = target.with_name(f"{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            try:
                os.link(blob, tmp)
            except OSError as exc:
                if is_disk_full(exc):
                    raise
                tmp.write_bytes(picture)  # no hard links on this file system
            os.replace(tmp, target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        return blob if created else None

    def _place_pictures(self, folder: Path, images: dict[str, dict[str, bytes]], placed: list[Path],
                        created: list[Path]) -> None:
        """Link a result's pictures into ``folder`` and remove those it does not have; ``placed``
        and ``created`` collect what this call linked and stored (for :meth:`finish` to undo)."""
        for case, pictures in images.items():
            folder.mkdir(exist_ok=True)
            for kind, picture in pictures.items():
                ext = "png" if picture.startswith(b"\x89PNG") else "jpg"
                target = folder / f"{_safe(case)}-{_safe(kind)}.{ext}"
                blob = self._link_picture(picture, ext, target)
                placed.append(target)
                if blob is not None:
                    created.append(blob)
        if folder.is_dir():
            keep = {t.name for t in placed}
            for old in folder.iterdir():
                if old.name not in keep:  # a case (or picture) the new result does not have
                    old.unlink(missing_ok=True)

    @staticmethod
    def _remove_pictures(folder: Path, placed: list[Path], created: list[Path]) -> None:
        """Undo :meth:`_place_pictures` after a result could not be stored."""
        for t in placed:
            t.unlink(missing_ok=True)
        for blob in created:
            with contextlib.suppress(OSError):
                if blob.stat().st_nlink == 1:  # no other submission shows it
                    blob.unlink()
        with contextlib.suppress(OSError):
            folder.rmdir()  # only if empty

    def image_path(self, sid: str, case: str, kind: str) -> Path:
        """Where a picture is: ``.jpg`` for renders, ``.png`` for difference maps."""
        base = self.root / "images" / sid / f"{_safe(case)}-{_safe(kind)}"
        png = base.with_name(base.name + ".png")
        return png if png.is_file() else base.with_name(base.name + ".jpg")

    # --- accepting, with the hourly caps ------------------------------------------------------

    def create_submission(self, user: User, assignment: str, data: bytes, filename: str = "", *,
                          limit: int = 0, total_limit: int = 0, window_s: float = 3600.0, zone: str = "UTC",
                          at: datetime | None = None) -> Submission:
        """Durably accept a submission: source fsynced, row committed, state ``queued``.

        ``limit`` (per assignment) and ``total_limit`` (across assignments) cap the user's
        submissions in the last ``window_s`` seconds; 0 means no cap (instructors). The count and
        the INSERT are one ``BEGIN IMMEDIATE`` transaction, so concurrent uploads cannot all pass
        a count taken before any of them was stored: over a cap raises :class:`RateLimited`."""
        sid = secrets.token_urlsafe(16)
        with self._transaction() as db:
            # the course's clock (or the time the request began, which the open check used):
            # lateness and "before close" are read from this time
            now = (at or self.clock.now()).timestamp()
            self._check_limits(db, user, assignment, limit, total_limit, window_s, now, zone)
            sha = self.put_source(data)  # only once the caps allow it: a refused upload leaves no file
            db.execute("INSERT INTO submissions (id, user_id, assignment, sha256, filename, size, state, created_at) "
                       "VALUES (?, ?, ?, ?, ?, ?, 'queued', ?)",
                       (sid, user.id, assignment, sha, filename[:200], len(data), now))
        return self.get(sid)  # type: ignore[return-value]

    def check_limits(self, user: User, assignment: str, *, limit: int = 0, total_limit: int = 0,
                     window_s: float = 3600.0, zone: str = "UTC") -> None:
        """Raise :class:`RateLimited` if a submission now would be over a cap. A plain read, for a
        quick answer before an upload is read; the check that holds is create_submission's."""
        self._check_limits(self._reader(), user, assignment, limit, total_limit, window_s, self.clock.now().timestamp(),
                           zone)

    def _check_limits(self, db: sqlite3.Connection, user: User, assignment: str, limit: int, total_limit: int,
                      window_s: float, now: float, zone: str = "UTC") -> None:
        """Raise :class:`RateLimited` when a cap is reached. The student is told when they may
        submit again as a clock time in the course's ``zone`` (rounded up to the minute, so that
        it is never early), not as a count of seconds; ``Retry-After`` keeps the seconds."""
        if limit <= 0 and total_limit <= 0:
            return
        rows = db.execute("SELECT assignment, created_at FROM submissions WHERE user_id = ? AND created_at >= ? "
                          "ORDER BY created_at", (user.id, now - window_s)).fetchall()
        mine = [r["created_at"] for r in rows if r["assignment"] == assignment]
        every = [r["created_at"] for r in rows]
        waits = []
        if limit > 0 and len(mine) >= limit:
            waits.append((retry_after(mine, limit, window_s, now), limit, "assignment",
                          N_("limit of %(limit)s submissions per hour reached; you can submit again from %(time)s")))
        if total_limit > 0 and len(every) >= total_limit:
            waits.append((retry_after(every, total_limit, window_s, now), total_limit, "total",
                          N_("limit of %(limit)s submissions per hour across all assignments reached; "
                             "you can submit again from %(time)s")))
        if waits:
            wait, cap, scope, text = max(waits, key=lambda w: w[0])
            seconds = max(math.ceil(wait), 1)
            again = from_epoch(math.ceil((now + seconds) / 60) * 60)
            raise RateLimited(Text(text, {"limit": cap, "time": show(again, zone)}), seconds, cap, scope)

    def recent_times(self, user: User, assignment: str | None, since: float) -> list[float]:
        """Creation times of the user's submissions since ``since``, oldest first (of one
        assignment, or of all when ``assignment`` is None)."""
        sql = "SELECT created_at FROM submissions WHERE user_id = ? AND created_at >= ?"
        args: tuple = (user.id, since)
        if assignment is not None:
            sql, args = sql + " AND assignment = ?", args + (assignment,)
        return [r["created_at"] for r in self._query(sql + " ORDER BY created_at", args)]

    # --- reading ------------------------------------------------------------------------------

    def get(self, sid: str) -> Submission | None:
        rows = self._submissions("WHERE s.id = ?", (sid,))
        return rows[0] if rows else None

    def _submissions(self, where: str, args: tuple = ()) -> list[Submission]:
        """Submissions with their student's id and name: ``where`` (and any ORDER BY or LIMIT)
        is appended to the one query that joins them."""
        return [self._row(r) for r in self._query(f"{SELECT} {where}", args)]

    def _row(self, r: sqlite3.Row) -> Submission:
        sub = Submission.from_row(r)
        note = self._notes.get(sub.id)
        if note is not None and sub.state != "done":  # the row could not be updated; this is the truth
            sub.state, sub.detail = "queued", note
        return sub

    def unfinished(self) -> list[Submission]:
        """Submissions a previous run accepted but did not finish, oldest first."""
        return self._submissions("WHERE s.state != 'done' ORDER BY s.created_at")

    def for_user(self, user: User, assignment: str | None = None, limit: int = 100) -> list[Submission]:
        where = "WHERE s.user_id = ?"
        args: tuple = (user.id,)
        if assignment:
            where += " AND s.assignment = ?"
            args += (assignment,)
        return self._submissions(where + " ORDER BY s.created_at DESC LIMIT ?", args + (limit,))

    def for_assignment(self, assignment: str) -> list[Submission]:
        return self._submissions("WHERE s.assignment = ? ORDER BY s.created_at DESC", (assignment,))

    def latest_per_student(self, assignment: str) -> list[Submission]:
        return self._submissions(
            "WHERE s.assignment = ? AND s.created_at = (SELECT MAX(created_at) FROM submissions s2 "
            "WHERE s2.user_id = s.user_id AND s2.assignment = s.assignment) ORDER BY u.student_id", (assignment,))

    def has_unfinished(self, user_id: int, assignment: str) -> bool:
        """Whether this student has a submission of ``assignment`` still queued or being graded."""
        return bool(self._query("SELECT 1 FROM submissions WHERE user_id = ? AND assignment = ? AND state != 'done' LIMIT 1",
                                (user_id, assignment)))

    # --- grading ------------------------------------------------------------------------------

    def mark_running(self, sid: str) -> int | None:
        """Claim a queued submission for grading: the attempt number, or None when it is not
        queued (finished, or another dispatcher has it). The UPDATE is conditional, so however
        often an id was queued, one grading wins it."""
        with self._writing():
            # a held note means queued in truth, though the row may still say running
            cond = "state != 'done'" if sid in self._notes else "state = 'queued'"
            cur = self._tx(f"UPDATE submissions SET state='running', started_at=?, attempts=attempts+1 WHERE id=? AND {cond}",
                           (time.time(), sid))
            if cur.rowcount != 1:
                return None
            self._notes.pop(sid, None)
            return self._query("SELECT attempts FROM submissions WHERE id = ?", (sid,))[0]["attempts"]

    def finish(self, sid: str, result_json: str, status: str, score: float, grade_s: float,
               images: dict[str, dict[str, bytes]] | None = None, *, attempt: int | None = None) -> bool:
        """Store a result (images first, then the row: a row marked done always has its files).
        True if it was stored.

        First result wins: a redelivered or duplicated grading never replaces or adds a result
        (nor pictures). With ``attempt`` (mark_running's number), only that grading's result
        counts, and only while it is still running: a grading overtaken by a regrade is dropped.
        A regrade's pictures are its own: they replace the earlier ones, and pictures of cases
        the new result does not have are removed. If storing fails (a full disk), the pictures
        this call wrote are removed again and the error is raised; the row is not touched."""
        cond, args = ("state = 'running' AND attempts = ?", (attempt,)) if attempt is not None else ("state != 'done'", ())
        folder = self.root / "images" / sid
        with self._writing():  # pictures and row together: no requeue or second grading in between
            if not self._query(f"SELECT 1 FROM submissions WHERE id = ? AND {cond}", (sid, *args)):
                return False
            placed: list[Path] = []  # pictures linked at folder/ by this call
            created: list[Path] = []  # stored pictures this call created
            try:
                self._place_pictures(folder, images or {}, placed, created)
                cur = self._tx("UPDATE submissions SET state='done', status=?, score=?, result_json=?, finished_at=?, "
                               f"grade_s=?, detail=NULL WHERE id=? AND {cond}",
                               (status, score, result_json, time.time(), grade_s, sid, *args))
            except BaseException:
                self._remove_pictures(folder, placed, created)
                raise
            self._notes.pop(sid, None)
            return cur.rowcount == 1

    def requeue(self, sid: str) -> bool:
        """Queue a finished submission for grading again (True); one still queued or being graded
        is left as it is (False): it is graded once, as it would be anew."""
        cur = self._tx(_REQUEUE + "WHERE id=? AND state='done'", (sid,))
        return cur.rowcount == 1

    def requeue_assignment(self, assignment: str) -> list[str]:
        """Queue every finished submission of ``assignment`` for grading again, in one transaction
        (a class of thousands is one commit, not one each): their ids, oldest first. Those still
        queued or being graded are left as they are, as :meth:`requeue` leaves them."""
        with self._transaction() as db:
            rows = db.execute(_REQUEUE + "WHERE assignment=? AND state='done' RETURNING id, created_at",
                              (assignment,)).fetchall()
        return [r["id"] for r in sorted(rows, key=lambda r: r["created_at"])]

    def set_retrying(self, sid: str, detail: str) -> None:
        """Put an unfinished submission back in the queue with ``detail`` (why it waits) for the
        student to read. Never raises: if the disk (or a busy database) refuses even this, it is
        held in memory."""
        try:
            with self._writing():
                self._tx("UPDATE submissions SET state='queued', detail=? WHERE id=? AND state != 'done'", (detail, sid))
                self._notes.pop(sid, None)
        except sqlite3.Error:  # StoreBusy is one too
            self._notes[sid] = detail

    def recover(self) -> int:
        """At start-up, before any grading: rows a stopped run left ``running`` are queued again."""
        return self._tx("UPDATE submissions SET state='queued' WHERE state='running'").rowcount

    def disk_problem(self, min_free_bytes: int) -> str:
        """Why the data directory cannot take results now ("" when it can): it has less than
        ``min_free_bytes`` free, or a small write fails."""
        probe = self.root / f".probe-{os.getpid()}-{threading.get_ident()}"
        try:
            st = os.statvfs(self.root)
            with open(probe, "wb", buffering=0) as fh:
                fh.write(b"\0" * 4096)
        except OSError as exc:
            return f"the data directory {self.root} cannot be written: {exc.strerror or exc}"
        finally:
            with contextlib.suppress(OSError):
                probe.unlink()
        free = st.f_bavail * st.f_frsize
        if free < min_free_bytes:
            return (f"the data directory {self.root} has {free / 2**20:.1f} MiB free, "
                    f"less than the {min_free_bytes / 2**20:g} MiB required (GRADER_MIN_FREE_MB)")
        return ""
