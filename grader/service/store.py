"""The service's data directory: SQLite (WAL) plus content-addressed files, as one :class:`Store`.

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

Each owner keeps its tables and methods in a part of its own (:class:`grader.db.Part`):
``accounts``, ``submissions``, ``lti/store`` and :mod:`grader.course.store`, all over one
:class:`grader.db.Database` (its connections and the one transaction helper). :class:`Store`
composes them, each part given what else it reads (the LTI part gets the course's), so that the
app, the CLI and the tests hold one object; new code names the part it means
(``store.course.extensions(...)``), and the parts' methods are also the store's own, each found
in the one part that has it.
"""

from __future__ import annotations

import os
import sqlite3
from contextlib import AbstractContextManager
from pathlib import Path

from grader.course import store as course_store
from grader.course.store import CourseStore
from grader.db import (
    DISK_FULL,
    STORE_BUSY,
    Clock,
    Database,
    DiskFull,
    Part,
    StoreBusy,
    is_disk_full,
)
from grader.service import accounts, submissions
from grader.service.accounts import AccountStore, LaunchedAccount, User, hash_token
from grader.service.lti import store as lti_store
from grader.service.lti.store import LtiLink, LtiStore, ScorePost
from grader.service.submissions import (
    RateLimited,
    Submission,
    SubmissionStore,
    retry_after,
)

__all__ = ["DISK_FULL", "STORE_BUSY", "DiskFull", "LaunchedAccount", "LtiLink", "RateLimited", "ScorePost", "Store",
           "StoreBusy", "Submission", "User", "hash_token", "is_disk_full", "retry_after"]


class Store:
    """Thread-safe access to one data directory: its database and the four parts over it."""

    # in this order, as one script was before: a new grader.db is laid out as it always was, and
    # the origin migration below reads lti_users
    SCHEMAS = (accounts.SCHEMA, submissions.SCHEMA, lti_store.SCHEMA, course_store.SCHEMA)

    def __init__(self, root: str | os.PathLike | None = None, *, busy_s: float | None = None):
        self.db = Database(root, busy_s=busy_s, schemas=self.SCHEMAS)
        self.accounts = AccountStore(self.db)
        self.submissions = SubmissionStore(self.db)
        self.course = CourseStore(self.db)
        self.lti = LtiStore(self.db, self.course)
        # the tables of a data directory from before, brought up to date in this order
        self.submissions._add_detail()
        self.accounts._add_origin()
        self.lti._adopt_lti_policies()

    @property
    def root(self) -> Path:
        return self.db.root

    @property
    def clock(self) -> Clock:
        """"now" for every time a rule reads; the app sets the course's (``clock_for``)."""
        return self.db.clock

    @clock.setter
    def clock(self, clock: Clock) -> None:
        self.db.clock = clock

    def close(self) -> None:
        self.db.close()

    def _query(self, sql: str, args: tuple = ()) -> list[sqlite3.Row]:
        return self.db._query(sql, args)

    def _transaction(self) -> AbstractContextManager[sqlite3.Connection]:
        return self.db._transaction()

    def __getattr__(self, name: str):
        """A part's method as the store's own: called only for a name the store itself lacks."""
        part = _OWNER.get(name)
        if part is None or part not in self.__dict__:  # not a part's, or asked before the parts are made
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(self.__dict__[part], name)


_PARTS = {"accounts": AccountStore, "submissions": SubmissionStore, "lti": LtiStore, "course": CourseStore}


def _owners() -> dict[str, str]:
    """Which part has each public method; a name in two parts would make the store's flat name
    ambiguous, so it is refused here, when the module is imported."""
    owner: dict[str, str] = {}
    for attr, cls in _PARTS.items():
        for name in dir(cls):
            if name.startswith("_") or name in dir(Part) or not callable(getattr(cls, name)):
                continue
            if name in owner:
                raise TypeError(f"store parts {owner[name]} and {attr} both define {name}()")
            owner[name] = attr
    return owner


_OWNER = _owners()
