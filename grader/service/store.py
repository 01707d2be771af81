"""The service's data directory: SQLite (WAL) plus content-addressed files.

Layout of ``DATA_DIR`` (default ``submissions/``, env ``GRADER_DATA_DIR``: :class:`grader.settings.Settings`)::

    grader.db                 accounts (token and session hashes only), submissions, results, timings;
                              LTI 1.3: LMS users, resource links, the score-post queue, short-lived
                              launch state (grader/service/lti, docs/LTI.md)
    lti/                      the LTI tool's key pair and registered platforms (grader/service/lti/config.py)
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

import contextlib
import errno
import hashlib
import math
import os
import secrets
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator
from urllib.parse import urlsplit

from grader.errors import GraderError
from grader.fileio import atomic_write
from grader.i18n import N_, Text
from grader.settings import Settings

_SCHEMA = """
CREATE TABLE IF NOT EXISTS users (
    id INTEGER PRIMARY KEY,
    student_id TEXT NOT NULL UNIQUE,
    name TEXT NOT NULL DEFAULT '',
    email TEXT NOT NULL DEFAULT '',
    role TEXT NOT NULL CHECK (role IN ('student', 'instructor')),
    created_at REAL NOT NULL,
    origin TEXT NOT NULL DEFAULT 'roster' CHECK (origin IN ('roster', 'lti'))  -- who made it: see _ORIGIN
);
CREATE TABLE IF NOT EXISTS tokens (
    token_hash TEXT PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS sessions (
    session_hash TEXT PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL,
    expires_at REAL NOT NULL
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
    attempts INTEGER NOT NULL DEFAULT 0,
    detail TEXT  -- why an unfinished submission waits (the result could not be stored): shown to the student
);
CREATE INDEX IF NOT EXISTS submissions_by_user ON submissions (user_id, assignment, created_at);
CREATE INDEX IF NOT EXISTS submissions_by_state ON submissions (state, created_at);
"""

# An account's origin: ``roster`` (a roster import, ``grader token create``, ``serve --demo``: it
# signs in with a token) or ``lti`` (made by an LMS launch: it signs in from the LMS and never gets a
# token). A data directory from before has no column: it is added, and the accounts with an
# lti_users row (only a launch ever made one) are marked ``lti``.
_ORIGIN = ("ALTER TABLE users ADD COLUMN origin TEXT NOT NULL DEFAULT 'roster' CHECK (origin IN ('roster', 'lti'))",
           "UPDATE users SET origin = 'lti' WHERE id IN (SELECT user_id FROM lti_users)")

# LTI 1.3 (grader/service/lti): who an LMS's user is here, where their scores go, and the queue of
# score posts. CREATE ... IF NOT EXISTS: a data directory from before gets them at its next start.
_LTI_SCHEMA = """
CREATE TABLE IF NOT EXISTS lti_users (          -- an LMS user (issuer, sub) is one store user
    iss TEXT NOT NULL,
    sub TEXT NOT NULL,
    user_id INTEGER NOT NULL REFERENCES users(id),
    created_at REAL NOT NULL,
    PRIMARY KEY (iss, sub)
);
CREATE TABLE IF NOT EXISTS lti_links (          -- a user launched an assignment from a resource link
    id INTEGER PRIMARY KEY,
    user_id INTEGER NOT NULL REFERENCES users(id),
    assignment TEXT NOT NULL,
    iss TEXT NOT NULL,
    client_id TEXT NOT NULL,
    deployment_id TEXT NOT NULL,
    sub TEXT NOT NULL,
    resource_link_id TEXT NOT NULL,
    context_title TEXT NOT NULL DEFAULT '',
    lineitem TEXT NOT NULL DEFAULT '',          -- the AGS claim: the line item scores go to,
    lineitems TEXT NOT NULL DEFAULT '',         -- the context's line items,
    scopes TEXT NOT NULL DEFAULT '',            -- and the scopes granted (space-separated)
    launched_at REAL NOT NULL,
    UNIQUE (user_id, assignment, iss, client_id, resource_link_id)
);
CREATE TABLE IF NOT EXISTS lti_scores (         -- score posts: pending ones are retried, across restarts
    id INTEGER PRIMARY KEY,
    link_id INTEGER NOT NULL REFERENCES lti_links(id),
    submission_id TEXT NOT NULL,
    score_given REAL NOT NULL,
    score_maximum REAL NOT NULL,
    comment TEXT NOT NULL DEFAULT '',
    timestamp TEXT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('pending', 'posted', 'failed')),
    rev INTEGER NOT NULL DEFAULT 0,             -- bumped when a newer score replaces a pending one
    attempts INTEGER NOT NULL DEFAULT 0,
    next_try_at REAL NOT NULL,
    last_error TEXT,
    created_at REAL NOT NULL,
    posted_at REAL
);
CREATE INDEX IF NOT EXISTS lti_scores_due ON lti_scores (state, next_try_at);
CREATE INDEX IF NOT EXISTS lti_scores_by_link ON lti_scores (link_id, id);
CREATE TABLE IF NOT EXISTS lti_policies (       -- which score counts, per assignment (default: latest)
    assignment TEXT PRIMARY KEY,
    policy TEXT NOT NULL CHECK (policy IN ('latest', 'best'))
);
CREATE TABLE IF NOT EXISTS lti_instructors (    -- the LMS users an Instructor launch may make instructors here
    iss TEXT NOT NULL,                          -- (grader lti allow-instructor): no one else, whatever the LMS says
    sub TEXT NOT NULL,
    created_at REAL NOT NULL,
    PRIMARY KEY (iss, sub)
);
CREATE TABLE IF NOT EXISTS lti_kv (             -- short-lived: issued nonces, used nonces, launches, entry codes
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL,
    expires_at REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS lti_kv_expiry ON lti_kv (expires_at);
"""


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class User:
    id: int
    student_id: str
    name: str
    email: str
    role: str
    origin: str = "roster"  # or "lti": made by an LMS launch (no token, ever)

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
    detail: str | None = None  # why it is still unfinished, e.g. the result could not be stored


@dataclass(frozen=True)
class LtiLink:
    """A user's launch of an assignment from an LMS resource link: where their scores go."""

    id: int
    user_id: int
    assignment: str
    iss: str
    client_id: str
    deployment_id: str
    sub: str
    resource_link_id: str
    context_title: str
    lineitem: str
    lineitems: str
    scopes: str
    launched_at: float


@dataclass(frozen=True)
class ScorePost:
    """A score queued for (or sent to) a link's line item, with its link and student."""

    id: int
    link_id: int
    submission_id: str
    score_given: float
    score_maximum: float
    comment: str
    timestamp: str
    state: str
    rev: int
    attempts: int
    next_try_at: float
    last_error: str | None
    created_at: float
    posted_at: float | None
    assignment: str = ""
    iss: str = ""
    client_id: str = ""
    sub: str = ""
    lineitem: str = ""
    lineitems: str = ""
    scopes: str = ""
    student_id: str = ""
    name: str = ""


def _write_once(path: Path, data: bytes, *, durable: bool) -> bool:
    """Write a content-addressed file unless it is already there (atomically, fsynced with its
    folder when ``durable``; a failed write leaves no temporary file). True if this call wrote it."""
    if path.is_file() and path.stat().st_size == len(data):
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data, durable=durable)
    return True


class Store:
    """Thread-safe access to one data directory."""

    def __init__(self, root: str | os.PathLike | None = None, *, busy_s: float | None = None):
        settings = Settings() if root is None or busy_s is None else None
        self.root = Path(root) if root is not None else settings.data_dir  # type: ignore[union-attr]
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / "sources").mkdir(exist_ok=True)
        (self.root / "images").mkdir(exist_ok=True)
        # Writes go through one connection under this lock; each thread reads through a connection
        # of its own, which in WAL mode never waits for a writer (here or in another process).
        # A write waits at most busy_s for the lock and as long for SQLite's, then StoreBusy.
        self._busy_s = busy_s if busy_s is not None else settings.db_busy_s  # type: ignore[union-attr]
        self._lock = threading.RLock()
        self._readers = threading.local()
        self._reader_conns: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._db = sqlite3.connect(self.root / "grader.db", check_same_thread=False, isolation_level=None,
                                   timeout=self._busy_s)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_SCHEMA)
        self._db.executescript(_LTI_SCHEMA)
        if "detail" not in {r["name"] for r in self._db.execute("PRAGMA table_info(submissions)")}:
            self._db.execute("ALTER TABLE submissions ADD COLUMN detail TEXT")  # a data directory from before
        if not self._has_origin(self._db):
            with self._transaction() as db:  # checked again inside: two processes may open it at once
                if not self._has_origin(db):
                    for sql in _ORIGIN:
                        db.execute(sql)
        # sid -> detail for submissions whose note the disk would not take (a full disk refuses even
        # a small UPDATE): they read as queued with that detail until a write succeeds
        self._notes: dict[str, str] = {}

    def close(self) -> None:
        with self._lock:
            self._db.close()
            with self._readers_lock:
                for conn in self._reader_conns:
                    conn.close()
                self._reader_conns.clear()

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        """The store's write lock, or :class:`StoreBusy` after ``busy_s``: a request waits for
        another request's write, never for ever behind one stuck on another process's lock."""
        if not self._lock.acquire(timeout=self._busy_s):
            raise StoreBusy()
        try:
            yield
        finally:
            self._lock.release()

    @staticmethod
    def _has_origin(db: sqlite3.Connection) -> bool:
        return "origin" in {r["name"] for r in db.execute("PRAGMA table_info(users)")}

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction under the store's lock: committed when the block
        ends, rolled back when it raises, unless SQLite has rolled back itself (it does on a
        full disk, and a second ROLLBACK would replace the disk's error with its own). Another
        process holding the database's write lock past ``busy_s`` is :class:`StoreBusy`, and
        nothing was written."""
        with self._writing():
            try:
                self._db.execute("BEGIN IMMEDIATE")
            except sqlite3.OperationalError as exc:
                if exc.sqlite_errorcode in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED):
                    raise StoreBusy() from exc
                raise
            try:
                yield self._db
                self._db.execute("COMMIT")
            except BaseException:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise

    def _tx(self, sql: str, args: tuple = ()) -> sqlite3.Cursor:
        with self._transaction() as db:
            return db.execute(sql, args)

    def _reader(self) -> sqlite3.Connection:
        """This thread's read connection (made on its first read): reads take no lock."""
        conn = getattr(self._readers, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.root / "grader.db", check_same_thread=False, isolation_level=None,
                                   timeout=self._busy_s)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA query_only=ON")
            self._readers.conn = conn
            with self._readers_lock:  # not the write lock: a reader never waits for a writer
                self._reader_conns.append(conn)
        return conn

    def _query(self, sql: str, args: tuple = ()) -> list[sqlite3.Row]:
        return self._reader().execute(sql, args).fetchall()

    # --- accounts ----------------------------------------------------------------------------

    def upsert_user(self, student_id: str, name: str = "", email: str = "", role: str = "student") -> User:
        """Create the roster account, or update an existing one. An empty ``name`` or ``email`` keeps
        what is stored: issuing a token or importing a roster without those columns must not wipe
        them. Never an account an LMS launch made: see :meth:`roster_user`."""
        return self.roster_user(student_id, name, email, role)[0]

    def roster_user(self, student_id: str, name: str = "", email: str = "",
                    role: str = "student") -> tuple[User, User | None]:
        """The roster account ``student_id`` (origin ``roster``), created or updated as
        :meth:`upsert_user` says, and the account an LMS launch made that had this student id, if
        one had. A roster row never joins a launched account: that account (its submissions, links
        and sessions with it) moves to the id a launch would have given it had the roster come
        first (``id@lms-host``, else ``lti-`` and a hash), and the roster student gets an account of
        their own. One transaction."""
        with self._transaction() as db:
            moved = self._move_launched(db, student_id)
            db.execute("INSERT INTO users (student_id, name, email, role, created_at, origin) "
                       "VALUES (?, ?, ?, ?, ?, 'roster') ON CONFLICT(student_id) DO UPDATE SET "
                       "name=CASE WHEN excluded.name != '' THEN excluded.name ELSE users.name END, "
                       "email=CASE WHEN excluded.email != '' THEN excluded.email ELSE users.email END, "
                       "role=excluded.role WHERE users.origin = 'roster'",
                       (student_id, name, email, role, time.time()))
            user = _user(db.execute("SELECT * FROM users WHERE student_id = ?", (student_id,)).fetchone())
            if user.origin != "roster":  # cannot be: it was moved above
                raise LaunchedAccount(user)
        return user, moved

    def _move_launched(self, db: sqlite3.Connection, student_id: str) -> User | None:
        """Give the launched account with ``student_id`` (if any) another id; the moved account."""
        row = db.execute("SELECT u.id, l.iss, l.sub FROM users u LEFT JOIN lti_users l ON l.user_id = u.id "
                         "WHERE u.student_id = ? AND u.origin = 'lti' ORDER BY l.created_at LIMIT 1",
                         (student_id,)).fetchone()
        if row is None:
            return None
        iss, host = row["iss"] or "", _lms_host(row["iss"] or "")
        # its own id, and not id@host@host for an id that already ends with the host
        skip = {student_id, f"{student_id}@{host}"} if student_id.endswith(f"@{host}") else {student_id}
        ids = [c for c in _launch_ids(iss, row["sub"] or student_id, student_id) if c not in skip]
        db.execute("UPDATE users SET student_id = ? WHERE id = ?", (_free_id(db, ids), row["id"]))
        return _user(db.execute("SELECT * FROM users WHERE id = ?", (row["id"],)).fetchone())

    def user(self, student_id: str) -> User | None:
        rows = self._query("SELECT * FROM users WHERE student_id = ?", (student_id,))
        return _user(rows[0]) if rows else None

    def user_by_id(self, user_id: int) -> User | None:
        rows = self._query("SELECT * FROM users WHERE id = ?", (user_id,))
        return _user(rows[0]) if rows else None

    def has_token(self, user: User) -> bool:
        return bool(self._query("SELECT 1 FROM tokens WHERE user_id = ? LIMIT 1", (user.id,)))

    def issue_token(self, user: User) -> str:
        """A new token for ``user``; only its hash is stored. This is rotation: the user's earlier
        tokens, and every page session opened with them, stop working. An account an LMS launch
        made gets none (:class:`LaunchedAccount`)."""
        token = secrets.token_urlsafe(24)
        with self._transaction():
            row = self._db.execute("SELECT * FROM users WHERE id = ?", (user.id,)).fetchone()
            if row is not None and row["origin"] != "roster":  # its user signs in from the LMS
                raise LaunchedAccount(_user(row))
            self._db.execute("DELETE FROM tokens WHERE user_id = ?", (user.id,))
            self._db.execute("DELETE FROM sessions WHERE user_id = ?", (user.id,))
            self._db.execute("INSERT INTO tokens (token_hash, user_id, created_at) VALUES (?, ?, ?)",
                             (hash_token(token), user.id, time.time()))
        return token

    # --- page sessions: the cookie holds a random session id, never the token ------------------

    def create_session(self, user: User, ttl_s: float) -> str:
        """A new session id for ``user`` (only its hash is stored), valid for ``ttl_s`` seconds."""
        session = secrets.token_urlsafe(32)
        now = time.time()
        with self._transaction():
            self._db.execute("DELETE FROM sessions WHERE expires_at <= ?", (now,))
            self._db.execute("INSERT INTO sessions (session_hash, user_id, created_at, expires_at) VALUES (?, ?, ?, ?)",
                             (hash_token(session), user.id, now, now + ttl_s))
        return session

    def user_for_session(self, session: str) -> User | None:
        rows = self._query("SELECT u.* FROM sessions x JOIN users u ON u.id = x.user_id "
                           "WHERE x.session_hash = ? AND x.expires_at > ?", (hash_token(session), time.time()))
        return _user(rows[0]) if rows else None

    def delete_session(self, session: str) -> None:
        """Log out: the session is revoked on the server, so a copy of the cookie is worthless."""
        self._tx("DELETE FROM sessions WHERE session_hash = ?", (hash_token(session),))

    def user_for_token(self, token: str) -> User | None:
        rows = self._query("SELECT u.* FROM tokens t JOIN users u ON u.id = t.user_id WHERE t.token_hash = ?",
                           (hash_token(token),))
        return _user(rows[0]) if rows else None

    def users(self, role: str | None = None) -> list[User]:
        sql = "SELECT * FROM users" + (" WHERE role = ?" if role else "") + " ORDER BY student_id"
        return [_user(r) for r in self._query(sql, (role,) if role else ())]

    # --- sources -----------------------------------------------------------------------------

    def source_path(self, sha256: str) -> Path:
        return self.root / "sources" / sha256[:2] / sha256

    def put_source(self, data: bytes) -> str:
        """Write ``data`` under its SHA-256 (durably) and return the hash."""
        sha = hashlib.sha256(data).hexdigest()
        _write_once(self.source_path(sha), data, durable=True)
        return sha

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

    def read_source(self, sha256: str) -> bytes:
        return self.source_path(sha256).read_bytes()

    # --- submissions -------------------------------------------------------------------------

    def create_submission(self, user: User, assignment: str, data: bytes, filename: str = "", *,
                          limit: int = 0, total_limit: int = 0, window_s: float = 3600.0) -> Submission:
        """Durably accept a submission: source fsynced, row committed, state ``queued``.

        ``limit`` (per assignment) and ``total_limit`` (across assignments) cap the user's
        submissions in the last ``window_s`` seconds; 0 means no cap (instructors). The count and
        the INSERT are one ``BEGIN IMMEDIATE`` transaction, so concurrent uploads cannot all pass
        a count taken before any of them was stored: over a cap raises :class:`RateLimited`."""
        sid = secrets.token_urlsafe(16)
        with self._transaction():
            now = time.time()
            self._check_limits(self._db, user, assignment, limit, total_limit, window_s, now)
            sha = self.put_source(data)  # only once the caps allow it: a refused upload leaves no file
            self._db.execute("INSERT INTO submissions (id, user_id, assignment, sha256, filename, size, state, created_at) "
                             "VALUES (?, ?, ?, ?, ?, ?, 'queued', ?)",
                             (sid, user.id, assignment, sha, filename[:200], len(data), now))
        return self.get(sid)  # type: ignore[return-value]

    def check_limits(self, user: User, assignment: str, *, limit: int = 0, total_limit: int = 0,
                     window_s: float = 3600.0) -> None:
        """Raise :class:`RateLimited` if a submission now would be over a cap. A plain read, for a
        quick answer before an upload is read; the check that holds is create_submission's."""
        self._check_limits(self._reader(), user, assignment, limit, total_limit, window_s, time.time())

    def _check_limits(self, db: sqlite3.Connection, user: User, assignment: str, limit: int, total_limit: int,
                      window_s: float, now: float) -> None:
        if limit <= 0 and total_limit <= 0:
            return
        rows = db.execute("SELECT assignment, created_at FROM submissions WHERE user_id = ? AND created_at >= ? "
                                "ORDER BY created_at", (user.id, now - window_s)).fetchall()
        mine = [r["created_at"] for r in rows if r["assignment"] == assignment]
        every = [r["created_at"] for r in rows]
        waits = []
        if limit > 0 and len(mine) >= limit:
            waits.append((retry_after(mine, limit, window_s, now), limit, "assignment",
                          N_("limit of %(limit)s submissions per hour reached; try again in %(seconds)s s")))
        if total_limit > 0 and len(every) >= total_limit:
            waits.append((retry_after(every, total_limit, window_s, now), total_limit, "total",
                          N_("limit of %(limit)s submissions per hour across all assignments reached; "
                             "try again in %(seconds)s s")))
        if waits:
            wait, cap, scope, text = max(waits, key=lambda w: w[0])
            seconds = max(math.ceil(wait), 1)
            raise RateLimited(Text(text, {"limit": cap, "seconds": seconds}), seconds, cap, scope)

    def get(self, sid: str) -> Submission | None:
        rows = self._submissions("WHERE s.id = ?", (sid,))
        return rows[0] if rows else None

    def _submissions(self, where: str, args: tuple = ()) -> list[Submission]:
        """Submissions with their student's id and name: ``where`` (and any ORDER BY or LIMIT)
        is appended to the one query that joins them."""
        return [self._row(r) for r in self._query(f"{_SUBMISSIONS} {where}", args)]

    def _row(self, r: sqlite3.Row) -> Submission:
        sub = _submission(r)
        note = self._notes.get(sub.id)
        if note is not None and sub.state != "done":  # the row could not be updated; this is the truth
            sub.state, sub.detail = "queued", note
        return sub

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
                for case, pictures in (images or {}).items():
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
                cur = self._tx("UPDATE submissions SET state='done', status=?, score=?, result_json=?, finished_at=?, "
                               f"grade_s=?, detail=NULL WHERE id=? AND {cond}",
                               (status, score, result_json, time.time(), grade_s, sid, *args))
            except BaseException:
                for t in placed:
                    t.unlink(missing_ok=True)
                for blob in created:
                    with contextlib.suppress(OSError):
                        if blob.stat().st_nlink == 1:  # no other submission shows it
                            blob.unlink()
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty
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

    def has_unfinished(self, user_id: int, assignment: str) -> bool:
        """Whether this student has a submission of ``assignment`` still queued or being graded."""
        return bool(self._query("SELECT 1 FROM submissions WHERE user_id = ? AND assignment = ? AND state != 'done' LIMIT 1",
                                (user_id, assignment)))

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

    def recent_times(self, user: User, assignment: str | None, since: float) -> list[float]:
        """Creation times of the user's submissions since ``since``, oldest first (of one
        assignment, or of all when ``assignment`` is None)."""
        sql = "SELECT created_at FROM submissions WHERE user_id = ? AND created_at >= ?"
        args: tuple = (user.id, since)
        if assignment is not None:
            sql, args = sql + " AND assignment = ?", args + (assignment,)
        return [r["created_at"] for r in self._query(sql + " ORDER BY created_at", args)]

    def image_path(self, sid: str, case: str, kind: str) -> Path:
        """Where a picture is: ``.jpg`` for renders, ``.png`` for difference maps."""
        base = self.root / "images" / sid / f"{_safe(case)}-{_safe(kind)}"
        png = base.with_name(base.name + ".png")
        return png if png.is_file() else base.with_name(base.name + ".jpg")

    # --- LTI 1.3: LMS users, resource links, the score-post queue, short-lived launch state -----

    def lti_user(self, iss: str, sub: str) -> User | None:
        rows = self._query("SELECT u.* FROM lti_users l JOIN users u ON u.id = l.user_id WHERE l.iss = ? AND l.sub = ?",
                           (iss, sub))
        return _user(rows[0]) if rows else None

    def lti_allow_instructor(self, iss: str, sub: str) -> bool:
        """Let the LMS user (``iss``, ``sub``) become an instructor of this grader when they launch
        with the Instructor role (no LTI launch grants it otherwise); False if they were allowed already."""
        with self._writing():
            cur = self._db.execute("INSERT OR IGNORE INTO lti_instructors (iss, sub, created_at) VALUES (?, ?, ?)",
                                   (iss, sub, time.time()))
        return cur.rowcount > 0

    def lti_instructor_allowed(self, iss: str, sub: str) -> bool:
        return bool(self._query("SELECT 1 FROM lti_instructors WHERE iss = ? AND sub = ?", (iss, sub)))

    def lti_upsert_user(self, iss: str, sub: str, *, hint: str, name: str, email: str, role: str) -> User:
        """The store user of the LMS user (``iss``, ``sub``), created at their first launch with the
        LMS's name, email and role, which later launches update (an empty name or email keeps the
        stored one). A new user's student id is ``hint`` (the LMS's person id or user name) when no
        one has it yet, else ``hint@host`` of the issuer, else ``lti-`` and a hash of (iss, sub):
        a launch never takes over an account it did not create (a roster student with the same id
        keeps theirs), and its account has origin ``lti``: no roster row joins it later
        (:meth:`roster_user`)."""
        with self._transaction():
            row = self._db.execute("SELECT user_id FROM lti_users WHERE iss = ? AND sub = ?", (iss, sub)).fetchone()
            now = time.time()
            if row is not None:
                uid = row["user_id"]
                self._db.execute("UPDATE users SET name=CASE WHEN ? != '' THEN ? ELSE name END, "
                                 "email=CASE WHEN ? != '' THEN ? ELSE email END, role=? WHERE id=?",
                                 (name, name, email, email, role, uid))
            else:
                student_id = _free_id(self._db, _launch_ids(iss, sub, hint))
                uid = self._db.execute("INSERT INTO users (student_id, name, email, role, created_at, origin) "
                                       "VALUES (?, ?, ?, ?, ?, 'lti')", (student_id, name, email, role, now)).lastrowid
                self._db.execute("INSERT INTO lti_users (iss, sub, user_id, created_at) VALUES (?, ?, ?, ?)",
                                 (iss, sub, uid, now))
            user = _user(self._db.execute("SELECT * FROM users WHERE id = ?", (uid,)).fetchone())
        return user

    def lti_upsert_link(self, user: User, assignment: str, *, iss: str, client_id: str, deployment_id: str, sub: str,
                        resource_link_id: str, context_title: str = "", lineitem: str = "", lineitems: str = "",
                        scopes: str = "") -> LtiLink:
        """Record (or refresh: the AGS endpoint may change) that ``user`` launched ``assignment`` from
        a resource link; its scores go to the link's line item."""
        with self._writing():
            self._tx("INSERT INTO lti_links (user_id, assignment, iss, client_id, deployment_id, sub, resource_link_id, "
                     "context_title, lineitem, lineitems, scopes, launched_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
                     "ON CONFLICT(user_id, assignment, iss, client_id, resource_link_id) DO UPDATE SET "
                     "deployment_id=excluded.deployment_id, sub=excluded.sub, context_title=excluded.context_title, "
                     "lineitem=excluded.lineitem, lineitems=excluded.lineitems, scopes=excluded.scopes, "
                     "launched_at=excluded.launched_at",
                     (user.id, assignment, iss, client_id, deployment_id, sub, resource_link_id, context_title, lineitem,
                      lineitems, scopes, time.time()))
            return self.lti_links(user.id, assignment, resource_link_id=resource_link_id, iss=iss, client_id=client_id)[0]

    def lti_links(self, user_id: int | None = None, assignment: str | None = None, **match: str) -> list[LtiLink]:
        """Resource links, of one user and/or assignment; ``match`` narrows by column (iss=...)."""
        where, args = [], []
        for col, val in (("user_id", user_id), ("assignment", assignment), *match.items()):
            if val is not None:
                where.append(f"{col} = ?")
                args.append(val)
        sql = "SELECT * FROM lti_links" + (" WHERE " + " AND ".join(where) if where else "") + " ORDER BY id"
        return [LtiLink(**{k: r[k] for k in r.keys()}) for r in self._query(sql, tuple(args))]

    def lti_policy(self, assignment: str) -> str:
        """Which of a student's scores goes to the LMS for ``assignment``: ``latest`` (default) or ``best``."""
        rows = self._query("SELECT policy FROM lti_policies WHERE assignment = ?", (assignment,))
        return rows[0]["policy"] if rows else "latest"

    def set_lti_policy(self, assignment: str, policy: str) -> None:
        if policy not in ("latest", "best"):
            raise ValueError(f"score policy must be latest or best, not {policy!r}")
        self._tx("INSERT INTO lti_policies (assignment, policy) VALUES (?, ?) "
                 "ON CONFLICT(assignment) DO UPDATE SET policy=excluded.policy", (assignment, policy))

    def lti_counting(self, user_id: int, assignment: str, policy: str) -> Submission | None:
        """The graded submission whose score counts: the newest finished one (``latest``), or the
        highest-scoring (``best``; the newer of equals)."""
        order = "s.created_at DESC" if policy == "latest" else "s.score DESC, s.created_at DESC"
        rows = self._submissions("WHERE s.user_id = ? AND s.assignment = ? AND s.state = 'done' AND s.score IS NOT NULL "
                                 f"ORDER BY {order} LIMIT 1", (user_id, assignment))
        return rows[0] if rows else None

    def lti_last_score(self, link_id: int) -> ScorePost | None:
        rows = self._query(f"{_SCORES} WHERE p.link_id = ? ORDER BY p.id DESC LIMIT 1", (link_id,))
        return _score_post(rows[0]) if rows else None

    def lti_queue_score(self, link_id: int, submission_id: str, score_given: float, score_maximum: float,
                        comment: str, timestamp: str) -> int:
        """Queue a score for a link's line item, due now. A pending post for the same link is
        replaced (its revision bumped, so a poster that is sending the older one does not mark the
        newer one posted): the LMS gets the newest score, once."""
        now = time.time()
        with self._transaction():
            row = self._db.execute("SELECT id FROM lti_scores WHERE link_id = ? AND state = 'pending' "
                                   "ORDER BY id DESC LIMIT 1", (link_id,)).fetchone()
            if row is not None:
                pid = row["id"]
                self._db.execute("UPDATE lti_scores SET submission_id=?, score_given=?, score_maximum=?, comment=?, "
                                 "timestamp=?, rev=rev+1, next_try_at=?, attempts=0, last_error=NULL WHERE id=?",
                                 (submission_id, score_given, score_maximum, comment, timestamp, now, pid))
            else:
                pid = self._db.execute(
                    "INSERT INTO lti_scores (link_id, submission_id, score_given, score_maximum, comment, timestamp, "
                    "state, next_try_at, created_at) VALUES (?, ?, ?, ?, ?, ?, 'pending', ?, ?)",
                    (link_id, submission_id, score_given, score_maximum, comment, timestamp, now, now)).lastrowid
        return pid

    def lti_due_scores(self, now: float | None = None, limit: int = 50) -> list[ScorePost]:
        rows = self._query(f"{_SCORES} WHERE p.state = 'pending' AND p.next_try_at <= ? ORDER BY p.next_try_at, p.id "
                           "LIMIT ?", (time.time() if now is None else now, limit))
        return [_score_post(r) for r in rows]

    def lti_next_due(self) -> float | None:
        """When the next pending score post is due (None: nothing pending)."""
        rows = self._query("SELECT MIN(next_try_at) AS t FROM lti_scores WHERE state = 'pending'")
        return rows[0]["t"]

    def lti_score_done(self, post: ScorePost, *, error: str | None = None, retry_at: float | None = None) -> bool:
        """After a try: posted (no ``error``), to be retried at ``retry_at``, or failed for good
        (an error and no ``retry_at``). False if a newer score replaced the post meanwhile: it
        stays pending, with the newer score, and is sent next."""
        now = time.time()
        if error is None:
            sql, args = "state='posted', posted_at=?, last_error=NULL", (now,)
        elif retry_at is not None:
            sql, args = "next_try_at=?, last_error=?", (retry_at, error[:1000])
        else:
            sql, args = "state='failed', last_error=?", (error[:1000],)
        cur = self._tx(f"UPDATE lti_scores SET {sql}, attempts=attempts+1 WHERE id=? AND rev=? AND state='pending'",
                       (*args, post.id, post.rev))
        return cur.rowcount == 1

    def lti_open_scores(self, assignment: str | None = None) -> list[ScorePost]:
        """Score posts the LMS does not have: pending ones, and failed ones that no later post of
        their link replaced; oldest first."""
        where = ("WHERE (p.state = 'pending' OR (p.state = 'failed' AND p.id = "
                 "(SELECT MAX(id) FROM lti_scores q WHERE q.link_id = p.link_id)))")
        args: tuple = ()
        if assignment is not None:
            where, args = where + " AND l.assignment = ?", (assignment,)
        return [_score_post(r) for r in self._query(f"{_SCORES} {where} ORDER BY p.created_at, p.id", args)]

    def lti_due_now(self) -> int:
        """Make every pending post due now (at start-up: whatever kept the LMS away may be over)."""
        return self._tx("UPDATE lti_scores SET next_try_at=? WHERE state='pending' AND next_try_at > ?",
                        (time.time(), time.time())).rowcount

    def lti_retry_failed(self, assignment: str) -> int:
        """Queue again, due now, the assignment's failed posts that no later post replaced."""
        return self._tx("UPDATE lti_scores SET state='pending', next_try_at=?, attempts=0, rev=rev+1 WHERE state='failed' "
                        "AND id = (SELECT MAX(id) FROM lti_scores q WHERE q.link_id = lti_scores.link_id) "
                        "AND link_id IN (SELECT id FROM lti_links WHERE assignment = ?)", (time.time(), assignment)).rowcount

    def lti_score_posts(self, link_id: int) -> list[ScorePost]:
        return [_score_post(r) for r in self._query(f"{_SCORES} WHERE p.link_id = ? ORDER BY p.id", (link_id,))]

    # short-lived values (the LTI library's launch data, issued and used nonces, entry codes)

    def kv_put(self, key: str, value: str, ttl_s: float) -> None:
        now = time.time()
        with self._transaction():
            self._db.execute("DELETE FROM lti_kv WHERE expires_at <= ?", (now,))
            self._db.execute("INSERT INTO lti_kv (key, value, expires_at) VALUES (?, ?, ?) ON CONFLICT(key) DO UPDATE "
                             "SET value=excluded.value, expires_at=excluded.expires_at", (key, value, now + ttl_s))

    def kv_add(self, key: str, value: str, ttl_s: float) -> bool:
        """Store ``key`` only if it is not there (unexpired): True if this call stored it. Atomic,
        so of two concurrent calls exactly one wins (a nonce is used once)."""
        now = time.time()
        with self._transaction():
            self._db.execute("DELETE FROM lti_kv WHERE expires_at <= ?", (now,))
            cur = self._db.execute("INSERT OR IGNORE INTO lti_kv (key, value, expires_at) VALUES (?, ?, ?)",
                                   (key, value, now + ttl_s))
        return cur.rowcount == 1

    def kv_get(self, key: str) -> str | None:
        rows = self._query("SELECT value FROM lti_kv WHERE key = ? AND expires_at > ?", (key, time.time()))
        return rows[0]["value"] if rows else None

    def kv_pop(self, key: str) -> str | None:
        """Take ``key`` away and return its value (None if absent or expired): one caller gets it."""
        with self._transaction():
            row = self._db.execute("SELECT value FROM lti_kv WHERE key = ? AND expires_at > ?",
                                   (key, time.time())).fetchone()
            self._db.execute("DELETE FROM lti_kv WHERE key = ?", (key,))
        return row["value"] if row else None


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


DISK_FULL = N_("the grader's disk is full; your file was not accepted, try again later")
STORE_BUSY = N_("the grader's database is busy; nothing was changed, try again in a few seconds")


class StoreBusy(GraderError, sqlite3.OperationalError):
    """Another process held the database's write lock past the busy timeout; nothing was
    written (HTTP 503 with Retry-After). A :class:`sqlite3.OperationalError` too, so that what
    retries on a database error (the dispatcher, set_retrying) retries on this."""

    retry_after = 5

    def __init__(self, message: str = STORE_BUSY):
        super().__init__(message)
        self.message = message


class DiskFull(Exception):
    """An upload refused because the data directory is full (HTTP 507)."""

    def __init__(self, message: str = DISK_FULL):
        super().__init__(message)
        self.message = message


def is_disk_full(exc: BaseException | None) -> bool:
    """ENOSPC/EDQUOT from a file, or SQLite's "database or disk is full", here or in the
    exception's cause or context (a failed ROLLBACK after SQLite rolled back by itself)."""
    seen = 0
    while exc is not None and seen < 8:
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if isinstance(exc, sqlite3.Error) and getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


# every read of submissions: the row and its student's id and name
_SUBMISSIONS = "SELECT s.*, u.student_id, u.name FROM submissions s JOIN users u ON u.id = s.user_id"


# every read of score posts: the post, its link and its student
# a finished submission back in the queue, its verdict cleared (requeue, requeue_assignment add the WHERE)
_REQUEUE = ("UPDATE submissions SET state='queued', status=NULL, score=NULL, result_json=NULL, "
            "started_at=NULL, finished_at=NULL, detail=NULL ")
_SCORES = ("SELECT p.*, l.assignment, l.iss, l.client_id, l.sub, l.lineitem, l.lineitems, l.scopes, u.student_id, u.name "
           "FROM lti_scores p JOIN lti_links l ON l.id = p.link_id JOIN users u ON u.id = l.user_id")


def _score_post(r: sqlite3.Row) -> ScorePost:
    return ScorePost(**{k: r[k] for k in r.keys()})


def _user(r: sqlite3.Row) -> User:
    return User(r["id"], r["student_id"], r["name"], r["email"], r["role"],
                r["origin"] if "origin" in r.keys() else "roster")


class LaunchedAccount(ValueError):
    """A token (or a roster row) for an account an LMS launch made: refused, it is not the roster's."""

    def __init__(self, user: User):
        super().__init__(f"the account {user.student_id} was made by an LMS launch: it gets no token and joins no "
                         "roster row (its user signs in from the LMS)")
        self.user = user


def _launch_ids(iss: str, sub: str, hint: str) -> list[str]:
    """The student ids a launch of (``iss``, ``sub``) takes, first free first: ``hint`` (the LMS's
    person id or user name), ``hint@host`` of the issuer, ``lti-`` and a hash of (iss, sub)."""
    digest = hashlib.sha256(f"{iss}\0{sub}".encode()).hexdigest()[:12]
    hint = "".join(ch for ch in hint.strip() if ch.isprintable())[:64]
    ids = [hint, f"{hint}@{_lms_host(iss)}"] if hint else []
    return ids + [f"lti-{digest}"] + [f"lti-{digest}-{i}" for i in range(2, 10)] + [f"lti-{secrets.token_hex(8)}"]


def _lms_host(iss: str) -> str:
    return urlsplit(iss).hostname or "lms"


def _free_id(db: sqlite3.Connection, candidates: list[str]) -> str:
    """The first of ``candidates`` no account has."""
    taken = {r["student_id"] for r in db.execute(
        f"SELECT student_id FROM users WHERE student_id IN ({','.join('?' * len(candidates))})", candidates)}
    return next(c for c in candidates if c not in taken)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:80]


def _submission(r: sqlite3.Row) -> Submission:
    keys = r.keys()
    return Submission(*(r[k] for k in ("id", "user_id", "assignment", "sha256", "filename", "size", "state", "status",
                                       "score", "result_json", "created_at", "started_at", "finished_at", "grade_s",
                                       "attempts")),
                      student_id=r["student_id"] if "student_id" in keys else "", name=r["name"] if "name" in keys else "",
                      detail=r["detail"] if "detail" in keys else None)
