"""LTI's tables in grader.db: who an LMS's user is here, where their scores go (resource links and
the score-post queue, retried across restarts), which LMS users may be instructors, and the
short-lived values of a launch (nonces, launch data, entry codes). A part of
:class:`grader.service.store.Store` over its one database, given the course's part: which score
goes to the LMS is the course's counting rule.
"""

from __future__ import annotations

import sqlite3
import time
from dataclasses import dataclass

from grader.course.store import CourseStore
from grader.db import Database, Part
from grader.service.accounts import User, free_id, launch_ids

# CREATE ... IF NOT EXISTS: a data directory from before gets them at its next start.
SCHEMA = """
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

# every read of score posts: the post, its link and its student
_SCORES = ("SELECT p.*, l.assignment, l.iss, l.client_id, l.sub, l.lineitem, l.lineitems, l.scopes, u.student_id, u.name "
           "FROM lti_scores p JOIN lti_links l ON l.id = p.link_id JOIN users u ON u.id = l.user_id")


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

    @classmethod
    def from_row(cls, r: sqlite3.Row) -> ScorePost:
        return cls(**{k: r[k] for k in r.keys()})


class LtiStore(Part):
    """LMS users and instructors, resource links, score policies and posts, short-lived values.
    Given the course's part (``course``): which score goes to the LMS is the course's counting
    rule (:meth:`lti_policy` reads it, the old policy table migrates into it)."""

    def __init__(self, database: Database, course: CourseStore):
        super().__init__(database)
        self.course = course

    # --- LMS users ----------------------------------------------------------------------------

    def lti_user(self, iss: str, sub: str) -> User | None:
        rows = self._query("SELECT u.* FROM lti_users l JOIN users u ON u.id = l.user_id WHERE l.iss = ? AND l.sub = ?",
                           (iss, sub))
        return User.from_row(rows[0]) if rows else None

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
        (:meth:`~grader.service.accounts.AccountStore.roster_user`)."""
        with self._transaction() as db:
            row = db.execute("SELECT user_id FROM lti_users WHERE iss = ? AND sub = ?", (iss, sub)).fetchone()
            now = time.time()
            if row is not None:
                uid = row["user_id"]
                db.execute("UPDATE users SET name=CASE WHEN ? != '' THEN ? ELSE name END, "
                           "email=CASE WHEN ? != '' THEN ? ELSE email END, role=? WHERE id=?",
                           (name, name, email, email, role, uid))
            else:
                student_id = free_id(db, launch_ids(iss, sub, hint))
                uid = db.execute("INSERT INTO users (student_id, name, email, role, created_at, origin) "
                                 "VALUES (?, ?, ?, ?, ?, 'lti')", (student_id, name, email, role, now)).lastrowid
                db.execute("INSERT INTO lti_users (iss, sub, user_id, created_at) VALUES (?, ?, ?, ?)",
                           (iss, sub, uid, now))
            user = User.from_row(db.execute("SELECT * FROM users WHERE id = ?", (uid,)).fetchone())
        return user

    # --- resource links and which score counts ------------------------------------------------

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
        """Which of a student's scores goes to the LMS: the course's rule for which submission
        counts (``grader schedule set --counts``; :mod:`grader.course.term`), the one rule the
        page, grades.csv and the instructor table use too."""
        return self.course.counts(assignment)

    def set_lti_policy(self, assignment: str, policy: str, who: str = "lti score-policy") -> None:
        """``grader lti score-policy``, kept as an alias of ``grader schedule set --counts``."""
        if policy not in ("latest", "best"):
            raise ValueError(f"score policy must be latest or best, not {policy!r}")
        self.course.set_counts(assignment, policy, who)

    def _adopt_lti_policies(self) -> None:
        """A data directory from before the course term kept the LMS's score policy in its own
        table: each such policy becomes the assignment's counting rule, once (the row is
        removed in the same transaction as the schedule is written)."""
        for row in self._query("SELECT assignment, policy FROM lti_policies"):
            if self.course.schedule(row["assignment"]) is None and row["policy"] != "latest":
                self.course.set_counts(row["assignment"], row["policy"], "migration: lti score policy")
            self._tx("DELETE FROM lti_policies WHERE assignment = ?", (row["assignment"],))

    # --- the score-post queue -----------------------------------------------------------------

    def lti_last_score(self, link_id: int) -> ScorePost | None:
        rows = self._query(f"{_SCORES} WHERE p.link_id = ? ORDER BY p.id DESC LIMIT 1", (link_id,))
        return ScorePost.from_row(rows[0]) if rows else None

    def lti_queue_score(self, link_id: int, submission_id: str, score_given: float, score_maximum: float,
                        comment: str, timestamp: str) -> int:
        """Queue a score for a link's line item, due now. A pending post for the same link is
        replaced (its revision bumped, so a poster that is sending the older one does not mark the
        newer one posted): the LMS gets the newest score, once."""
        now = time.time()
        with self._transaction() as db:
            row = db.execute("SELECT id FROM lti_scores WHERE link_id = ? AND state = 'pending' "
                             "ORDER BY id DESC LIMIT 1", (link_id,)).fetchone()
            if row is not None:
                pid = row["id"]
                db.execute("UPDATE lti_scores SET submission_id=?, score_given=?, score_maximum=?, comment=?, "
                           "timestamp=?, rev=rev+1, next_try_at=?, attempts=0, last_error=NULL WHERE id=?",
                           (submission_id, score_given, score_maximum, comment, timestamp, now, pid))
            else:
                pid = db.execute(
                    "INSERT INTO lti_scores (link_id, submission_id, score_given, score_maximum, comment, timestamp, "
                    "state, next_try_at, created_at) VALUES (?, ?, ?, ?, ?, ?, 'pending', ?, ?)",
                    (link_id, submission_id, score_given, score_maximum, comment, timestamp, now, now)).lastrowid
        return pid

    def lti_due_scores(self, now: float | None = None, limit: int = 50) -> list[ScorePost]:
        rows = self._query(f"{_SCORES} WHERE p.state = 'pending' AND p.next_try_at <= ? ORDER BY p.next_try_at, p.id "
                           "LIMIT ?", (time.time() if now is None else now, limit))
        return [ScorePost.from_row(r) for r in rows]

    def lti_next_due(self) -> float | None:
        """When the next pending score post is due (None: nothing pending)."""
        rows = self._query("SELECT MIN(next_try_at) AS t FROM lti_scores WHERE state = 'pending'")
        return rows[0]["t"]

    def lti_score_done(self, post: ScorePost, *, error: str | None = None, retry_at: float | None = None) -> bool:
        """After a try: posted (no ``error``), to be retried at ``retry_at``, or failed for good
        (an error and no ``retry_at``). False if a newer score replaced the post meanwhile: it
        stays pending, with the newer score, and is sent next."""
        now = time.time()
        args: tuple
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
        return [ScorePost.from_row(r) for r in self._query(f"{_SCORES} {where} ORDER BY p.created_at, p.id", args)]

    def lti_due_now(self) -> int:
        """Make every pending post due now (at start-up: whatever kept the LMS away may be over)."""
        return self._tx("UPDATE lti_scores SET next_try_at=? WHERE state='pending' AND next_try_at > ?",
                        (time.time(), time.time())).rowcount

    def lti_retry_failed(self, assignment: str) -> int:
        """Queue again, due now, the assignment's failed posts that no later post replaced."""
        return self._tx("UPDATE lti_scores SET state='pending', next_try_at=?, attempts=0, rev=rev+1 WHERE state='failed' "
                        "AND id = (SELECT MAX(id) FROM lti_scores q WHERE q.link_id = lti_scores.link_id) "
                        "AND link_id IN (SELECT id FROM lti_links WHERE assignment = ?)", (time.time(), assignment)).rowcount

    # --- short-lived values (the LTI library's launch data, issued and used nonces, entry codes) --

    def kv_put(self, key: str, value: str, ttl_s: float) -> None:
        now = time.time()
        with self._transaction() as db:
            db.execute("DELETE FROM lti_kv WHERE expires_at <= ?", (now,))
            db.execute("INSERT INTO lti_kv (key, value, expires_at) VALUES (?, ?, ?) ON CONFLICT(key) DO UPDATE "
                       "SET value=excluded.value, expires_at=excluded.expires_at", (key, value, now + ttl_s))

    def kv_add(self, key: str, value: str, ttl_s: float) -> bool:
        """Store ``key`` only if it is not there (unexpired): True if this call stored it. Atomic,
        so of two concurrent calls exactly one wins (a nonce is used once)."""
        now = time.time()
        with self._transaction() as db:
            db.execute("DELETE FROM lti_kv WHERE expires_at <= ?", (now,))
            cur = db.execute("INSERT OR IGNORE INTO lti_kv (key, value, expires_at) VALUES (?, ?, ?)",
                             (key, value, now + ttl_s))
        return cur.rowcount == 1

    def kv_get(self, key: str) -> str | None:
        rows = self._query("SELECT value FROM lti_kv WHERE key = ? AND expires_at > ?", (key, time.time()))
        return rows[0]["value"] if rows else None

    def kv_pop(self, key: str) -> str | None:
        """Take ``key`` away and return its value (None if absent or expired): one caller gets it."""
        with self._transaction() as db:
            row = db.execute("SELECT value FROM lti_kv WHERE key = ? AND expires_at > ?",
                             (key, time.time())).fetchone()
            db.execute("DELETE FROM lti_kv WHERE key = ?", (key,))
        return row["value"] if row else None
