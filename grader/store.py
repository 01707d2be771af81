"""The service's data directory: SQLite (WAL) plus content-addressed files.

Layout of ``DATA_DIR`` (default ``submissions/``, env ``GRADER_DATA_DIR``)::

    grader.db                 accounts (token hashes only), submissions, results, timings
    sources/ab/abcdef...      every submitted source, named by its SHA-256
    pictures/ab/abcdef....jpg  every picture once, named by its SHA-256 (.png for difference maps)
    images/<id>/<case>-<kind>.jpg   a submission's pictures of visible cases: hard links into
                              pictures/ (the reference's pictures, and a perfect render, are
                              stored once however many submissions show them)

A submission is accepted only after its source file is fsynced and its row committed, so a
crash after the answer loses nothing; rows left ``queued`` or ``running`` by a crash are graded
again at the next start.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ENV_VAR = "GRADER_DATA_DIR"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS users (
    id INTEGER PRIMARY KEY,
    student_id TEXT NOT NULL UNIQUE,
    name TEXT NOT NULL DEFAULT '',
    email TEXT NOT NULL DEFAULT '',
    role TEXT NOT NULL CHECK (role IN ('student', 'instructor')),
    created_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS tokens (
    token_hash TEXT PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL
);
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
    attempts INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS submissions_by_user ON submissions (user_id, assignment, created_at);
CREATE INDEX IF NOT EXISTS submissions_by_state ON submissions (state, created_at);
"""


def default_dir() -> Path:
    return Path(os.environ.get(ENV_VAR) or "submissions")


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class User:
    id: int
    student_id: str
    name: str
    email: str
    role: str

    @property
    def is_instructor(self) -> bool:
        return self.role == "instructor"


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


def _write_once(path: Path, data: bytes, *, durable: bool) -> None:
    """Write a content-addressed file unless it is already there: through a temporary name and
    an atomic rename, fsynced (file and folder) when ``durable``."""
    if path.is_file() and path.stat().st_size == len(data):
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{secrets.token_hex(4)}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        if durable:
            fh.flush()
            os.fsync(fh.fileno())
    os.replace(tmp, path)
    if durable:
        _fsync_dir(path.parent)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Store:
    """Thread-safe access to one data directory."""

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else default_dir()
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / "sources").mkdir(exist_ok=True)
        (self.root / "images").mkdir(exist_ok=True)
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.root / "grader.db", check_same_thread=False, isolation_level=None, timeout=30)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _tx(self, sql: str, args: tuple = ()) -> sqlite3.Cursor:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                cur = self._db.execute(sql, args)
                self._db.execute("COMMIT")
                return cur
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    def _query(self, sql: str, args: tuple = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._db.execute(sql, args).fetchall()

    # --- accounts ----------------------------------------------------------------------------

    def upsert_user(self, student_id: str, name: str = "", email: str = "", role: str = "student") -> User:
        with self._lock:
            self._tx("INSERT INTO users (student_id, name, email, role, created_at) VALUES (?, ?, ?, ?, ?) "
                     "ON CONFLICT(student_id) DO UPDATE SET name=excluded.name, email=excluded.email, role=excluded.role",
                     (student_id, name, email, role, time.time()))
            row = self._query("SELECT * FROM users WHERE student_id = ?", (student_id,))[0]
        return User(row["id"], row["student_id"], row["name"], row["email"], row["role"])

    def issue_token(self, user: User) -> str:
        """A new token for ``user`` (earlier ones are revoked); only its hash is stored."""
        token = secrets.token_urlsafe(24)
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute("DELETE FROM tokens WHERE user_id = ?", (user.id,))
                self._db.execute("INSERT INTO tokens (token_hash, user_id, created_at) VALUES (?, ?, ?)",
                                 (hash_token(token), user.id, time.time()))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return token

    def user_for_token(self, token: str) -> User | None:
        rows = self._query("SELECT u.* FROM tokens t JOIN users u ON u.id = t.user_id WHERE t.token_hash = ?",
                           (hash_token(token),))
        if not rows:
            return None
        r = rows[0]
        return User(r["id"], r["student_id"], r["name"], r["email"], r["role"])

    def users(self, role: str | None = None) -> list[User]:
        sql = "SELECT * FROM users" + (" WHERE role = ?" if role else "") + " ORDER BY student_id"
        return [User(r["id"], r["student_id"], r["name"], r["email"], r["role"]) for r in self._query(sql, (role,) if role else ())]

    # --- sources -----------------------------------------------------------------------------

    def source_path(self, sha256: str) -> Path:
        return self.root / "sources" / sha256[:2] / sha256

    def put_source(self, data: bytes) -> str:
        """Write ``data`` under its SHA-256 (durably) and return the hash."""
        sha = hashlib.sha256(data).hexdigest()
        _write_once(self.source_path(sha), data, durable=True)
        return sha

    def _link_picture(self, picture: bytes, ext: str, target: Path) -> None:
        """Store ``picture`` once under its hash and hard-link it at ``target`` (a copy where
        the file system has no hard links). Pictures can be made again, so no fsync."""
        sha = hashlib.sha256(picture).hexdigest()
        blob = self.root / "pictures" / sha[:2] / f"{sha}.{ext}"
        _write_once(blob, picture, durable=False)
        if target.exists():  # a redelivered grading: same pictures, already in place
            return
        try:
            os.link(blob, target)
        except FileExistsError:
            pass
        except OSError:
            target.write_bytes(picture)

    def read_source(self, sha256: str) -> bytes:
        return self.source_path(sha256).read_bytes()

    # --- submissions -------------------------------------------------------------------------

    def create_submission(self, user: User, assignment: str, data: bytes, filename: str = "") -> Submission:
        """Durably accept a submission: source fsynced, row committed, state ``queued``."""
        sha = self.put_source(data)
        sid = secrets.token_urlsafe(16)
        now = time.time()
        self._tx("INSERT INTO submissions (id, user_id, assignment, sha256, filename, size, state, created_at) "
                 "VALUES (?, ?, ?, ?, ?, ?, 'queued', ?)", (sid, user.id, assignment, sha, filename[:200], len(data), now))
        return self.get(sid)  # type: ignore[return-value]

    def get(self, sid: str) -> Submission | None:
        rows = self._query("SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id WHERE s.id = ?", (sid,))
        return _submission(rows[0]) if rows else None

    def mark_running(self, sid: str) -> None:
        self._tx("UPDATE submissions SET state='running', started_at=?, attempts=attempts+1 WHERE id=?", (time.time(), sid))

    def finish(self, sid: str, result_json: str, status: str, score: float, grade_s: float,
               images: dict[str, dict[str, bytes]] | None = None) -> None:
        """Store a result (images first, then the row: a row marked done always has its files)."""
        if images:
            folder = self.root / "images" / sid
            folder.mkdir(exist_ok=True)
            for case, pictures in images.items():
                for kind, picture in pictures.items():
                    ext = "png" if picture.startswith(b"\x89PNG") else "jpg"
                    self._link_picture(picture, ext, folder / f"{_safe(case)}-{_safe(kind)}.{ext}")
        # first result wins: a redelivered or duplicated grading never replaces or adds a result
        self._tx("UPDATE submissions SET state='done', status=?, score=?, result_json=?, finished_at=?, grade_s=? "
                 "WHERE id=? AND state != 'done'", (status, score, result_json, time.time(), grade_s, sid))

    def requeue(self, sid: str) -> None:
        self._tx("UPDATE submissions SET state='queued', status=NULL, score=NULL, result_json=NULL, "
                 "started_at=NULL, finished_at=NULL WHERE id=?", (sid,))

    def unfinished(self) -> list[Submission]:
        """Submissions a previous run accepted but did not finish, oldest first."""
        rows = self._query("SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id "
                           "WHERE s.state != 'done' ORDER BY s.created_at")
        return [_submission(r) for r in rows]

    def for_user(self, user: User, assignment: str | None = None, limit: int = 100) -> list[Submission]:
        sql = "SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id WHERE s.user_id = ?"
        args: tuple = (user.id,)
        if assignment:
            sql += " AND s.assignment = ?"
            args += (assignment,)
        return [_submission(r) for r in self._query(sql + " ORDER BY s.created_at DESC LIMIT ?", args + (limit,))]

    def for_assignment(self, assignment: str) -> list[Submission]:
        rows = self._query("SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id "
                           "WHERE s.assignment = ? ORDER BY s.created_at DESC", (assignment,))
        return [_submission(r) for r in rows]

    def latest_per_student(self, assignment: str) -> list[Submission]:
        rows = self._query(
            "SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id "
            "WHERE s.assignment = ? AND s.created_at = (SELECT MAX(created_at) FROM submissions s2 "
            "WHERE s2.user_id = s.user_id AND s2.assignment = s.assignment) ORDER BY u.student_id", (assignment,))
        return [_submission(r) for r in rows]

    def recent_times(self, user: User, assignment: str, since: float) -> list[float]:
        rows = self._query("SELECT created_at FROM submissions WHERE user_id = ? AND assignment = ? AND created_at >= ? "
                           "ORDER BY created_at", (user.id, assignment, since))
        return [r["created_at"] for r in rows]

    def image_path(self, sid: str, case: str, kind: str) -> Path:
        """Where a picture is: ``.jpg`` for renders, ``.png`` for difference maps."""
        base = self.root / "images" / sid / f"{_safe(case)}-{_safe(kind)}"
        png = base.with_name(base.name + ".png")
        return png if png.is_file() else base.with_name(base.name + ".jpg")


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:80]


def _submission(r: sqlite3.Row) -> Submission:
    keys = r.keys()
    return Submission(*(r[k] for k in ("id", "user_id", "assignment", "sha256", "filename", "size", "state", "status",
                                       "score", "result_json", "created_at", "started_at", "finished_at", "grade_s",
                                       "attempts")),
                      student_id=r["student_id"] if "student_id" in keys else "", name=r["name"] if "name" in keys else "")
