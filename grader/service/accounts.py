"""Accounts: users (a roster's, or made by an LMS launch), their tokens and page sessions.

Only hashes of tokens and session ids are stored. An account keeps its origin: a roster row
never joins an account a launch made (:meth:`AccountStore.roster_user`), and such an account
never gets a token.
"""

from __future__ import annotations

import hashlib
import secrets
import sqlite3
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

from grader.course import store as course_store
from grader.db import Part

SCHEMA = """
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
"""

# An account's origin: ``roster`` (a roster import, ``grader token create``, ``serve --demo``: it
# signs in with a token) or ``lti`` (made by an LMS launch: it signs in from the LMS and never gets a
# token). A data directory from before has no column: it is added, and the accounts with an
# lti_users row (only a launch ever made one) are marked ``lti``.
_ORIGIN = ("ALTER TABLE users ADD COLUMN origin TEXT NOT NULL DEFAULT 'roster' CHECK (origin IN ('roster', 'lti'))",
           "UPDATE users SET origin = 'lti' WHERE id IN (SELECT user_id FROM lti_users)")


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

    @classmethod
    def from_row(cls, r: sqlite3.Row) -> User:
        return cls(r["id"], r["student_id"], r["name"], r["email"], r["role"],
                   r["origin"] if "origin" in r.keys() else "roster")


class LaunchedAccount(ValueError):
    """A token (or a roster row) for an account an LMS launch made: refused, it is not the roster's."""

    def __init__(self, user: User):
        super().__init__(f"the account {user.student_id} was made by an LMS launch: it gets no token and joins no "
                         "roster row (its user signs in from the LMS)")
        self.user = user


def launch_ids(iss: str, sub: str, hint: str) -> list[str]:
    """The student ids a launch of (``iss``, ``sub``) takes, first free first: ``hint`` (the LMS's
    person id or user name), ``hint@host`` of the issuer, ``lti-`` and a hash of (iss, sub)."""
    digest = hashlib.sha256(f"{iss}\0{sub}".encode()).hexdigest()[:12]
    hint = "".join(ch for ch in hint.strip() if ch.isprintable())[:64]
    ids = [hint, f"{hint}@{lms_host(iss)}"] if hint else []
    return ids + [f"lti-{digest}"] + [f"lti-{digest}-{i}" for i in range(2, 10)] + [f"lti-{secrets.token_hex(8)}"]


def lms_host(iss: str) -> str:
    return urlsplit(iss).hostname or "lms"


def free_id(db: sqlite3.Connection, candidates: list[str]) -> str:
    """The first of ``candidates`` no account has."""
    taken = {r["student_id"] for r in db.execute(
        f"SELECT student_id FROM users WHERE student_id IN ({','.join('?' * len(candidates))})", candidates)}
    return next(c for c in candidates if c not in taken)


class AccountStore(Part):
    """Users, tokens and page sessions (the ``users``, ``tokens`` and ``sessions`` tables)."""

    def _add_origin(self) -> None:
        """users.origin for a data directory from before (needs lti_users: run after its schema)."""
        if "origin" not in self._columns(self._db, "users"):
            with self._transaction() as db:  # checked again inside: two processes may open it at once
                if "origin" not in self._columns(db, "users"):
                    for sql in _ORIGIN:
                        db.execute(sql)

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
            user = User.from_row(db.execute("SELECT * FROM users WHERE student_id = ?", (student_id,)).fetchone())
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
        iss, host = row["iss"] or "", lms_host(row["iss"] or "")
        # its own id, and not id@host@host for an id that already ends with the host
        skip = {student_id, f"{student_id}@{host}"} if student_id.endswith(f"@{host}") else {student_id}
        ids = [c for c in launch_ids(iss, row["sub"] or student_id, student_id) if c not in skip]
        new_id = free_id(db, ids)
        db.execute("UPDATE users SET student_id = ? WHERE id = ?", (new_id, row["id"]))
        course_store.move_student(db, student_id, new_id, self.clock.now().timestamp())  # its term goes with it
        return User.from_row(db.execute("SELECT * FROM users WHERE id = ?", (row["id"],)).fetchone())

    def user(self, student_id: str) -> User | None:
        rows = self._query("SELECT * FROM users WHERE student_id = ?", (student_id,))
        return User.from_row(rows[0]) if rows else None

    def user_by_id(self, user_id: int) -> User | None:
        rows = self._query("SELECT * FROM users WHERE id = ?", (user_id,))
        return User.from_row(rows[0]) if rows else None

    def users(self, role: str | None = None) -> list[User]:
        sql = "SELECT * FROM users" + (" WHERE role = ?" if role else "") + " ORDER BY student_id"
        return [User.from_row(r) for r in self._query(sql, (role,) if role else ())]

    def has_token(self, user: User) -> bool:
        return bool(self._query("SELECT 1 FROM tokens WHERE user_id = ? LIMIT 1", (user.id,)))

    def issue_token(self, user: User) -> str:
        """A new token for ``user``; only its hash is stored. This is rotation: the user's earlier
        tokens, and every page session opened with them, stop working. An account an LMS launch
        made gets none (:class:`LaunchedAccount`)."""
        token = secrets.token_urlsafe(24)
        with self._transaction() as db:
            row = db.execute("SELECT * FROM users WHERE id = ?", (user.id,)).fetchone()
            if row is not None and row["origin"] != "roster":  # its user signs in from the LMS
                raise LaunchedAccount(User.from_row(row))
            db.execute("DELETE FROM tokens WHERE user_id = ?", (user.id,))
            db.execute("DELETE FROM sessions WHERE user_id = ?", (user.id,))
            db.execute("INSERT INTO tokens (token_hash, user_id, created_at) VALUES (?, ?, ?)",
                       (hash_token(token), user.id, time.time()))
        return token

    def user_for_token(self, token: str) -> User | None:
        rows = self._query("SELECT u.* FROM tokens t JOIN users u ON u.id = t.user_id WHERE t.token_hash = ?",
                           (hash_token(token),))
        return User.from_row(rows[0]) if rows else None

    # page sessions: the cookie holds a random session id, never the token

    def create_session(self, user: User, ttl_s: float) -> str:
        """A new session id for ``user`` (only its hash is stored), valid for ``ttl_s`` seconds."""
        session = secrets.token_urlsafe(32)
        now = time.time()
        with self._transaction() as db:
            db.execute("DELETE FROM sessions WHERE expires_at <= ?", (now,))
            db.execute("INSERT INTO sessions (session_hash, user_id, created_at, expires_at) VALUES (?, ?, ?, ?)",
                       (hash_token(session), user.id, now, now + ttl_s))
        return session

    def user_for_session(self, session: str) -> User | None:
        rows = self._query("SELECT u.* FROM sessions x JOIN users u ON u.id = x.user_id "
                           "WHERE x.session_hash = ? AND x.expires_at > ?", (hash_token(session), time.time()))
        return User.from_row(rows[0]) if rows else None

    def delete_session(self, session: str) -> None:
        """Log out: the session is revoked on the server, so a copy of the cookie is worthless."""
        self._tx("DELETE FROM sessions WHERE session_hash = ?", (hash_token(session),))
