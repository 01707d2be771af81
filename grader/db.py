"""The database, below the course and the service: one writer under a lock, a WAL reader per
thread, and the one transaction helper every part of the store writes through (:class:`Database`).
Also the two ways a write is refused without harm: :class:`StoreBusy` (another process holds the
lock) and :class:`DiskFull` (:func:`is_disk_full` tells one from any other error).

The tables belong to the parts that use them (grader/course/store.py, grader/service/accounts.py,
submissions.py, lti/store.py), each a :class:`Part` over one shared :class:`Database`, given what
else it reads when it is made (the LTI part gets the course's); :class:`grader.service.store.Store`
composes them. Also
the store's :class:`Clock` ("now" for every time a rule reads), which :mod:`grader.course.clock`
names for the course: a floor below it, the database imports nothing of the course.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sqlite3
import threading
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Protocol

from grader.errors import GraderError
from grader.i18n import N_
from grader.settings import Settings

DISK_FULL = N_("the grader's disk is full; your file was not accepted, try again later")
STORE_BUSY = N_("the grader's database is busy; nothing was changed, try again in a few seconds")


class Clock(Protocol):
    def now(self) -> datetime:
        """The current time, aware, in UTC."""
        ...


class SystemClock:
    def now(self) -> datetime:
        return datetime.now(UTC)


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


class Database:
    """Thread-safe access to one data directory's database: what every part of the store shares.

    ``schemas`` are run in order at every open (``CREATE ... IF NOT EXISTS``: a data directory
    from before gets new tables); the store that composes the parts then runs their migrations.
    ``clock`` is "now" for every time a rule reads (a submission's time, the rate window, the
    audit): the system's, or the app's clock_for(GRADER_CLOCK_FILE); tests set a FixedClock."""

    def __init__(self, root: str | os.PathLike | None = None, *, busy_s: float | None = None,
                 schemas: tuple[str, ...] = ()):
        settings = Settings() if root is None or busy_s is None else None
        self.clock: Clock = SystemClock()
        self.root = Path(root) if root is not None else settings.data_dir  # type: ignore[union-attr]
        self.root.mkdir(parents=True, exist_ok=True)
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
        for script in schemas:
            self._db.executescript(script)

    @staticmethod
    def _columns(db: sqlite3.Connection, table: str) -> set[str]:
        return {r["name"] for r in db.execute(f"PRAGMA table_info({table})")}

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
        """One statement as its own :meth:`_transaction`."""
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


class Part:
    """One owner's tables and methods over a shared :class:`Database` (composition, not a mix-in):
    the helpers below are the database's, named as every part's methods use them, and whatever
    else a part reads it is given when it is made."""

    def __init__(self, database: Database):
        self.database = database

    @property
    def root(self) -> Path:
        return self.database.root

    @property
    def clock(self) -> Clock:
        return self.database.clock

    @property
    def _db(self) -> sqlite3.Connection:
        return self.database._db

    _columns = staticmethod(Database._columns)

    def _writing(self) -> contextlib.AbstractContextManager[None]:
        return self.database._writing()

    def _transaction(self) -> contextlib.AbstractContextManager[sqlite3.Connection]:
        return self.database._transaction()

    def _tx(self, sql: str, args: tuple = ()) -> sqlite3.Cursor:
        return self.database._tx(sql, args)

    def _reader(self) -> sqlite3.Connection:
        return self.database._reader()

    def _query(self, sql: str, args: tuple = ()) -> list[sqlite3.Row]:
        return self.database._query(sql, args)
