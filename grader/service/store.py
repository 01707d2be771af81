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

Each owner keeps its tables and methods: :mod:`grader.db` (connections, the one transaction helper),
``accounts``, ``submissions``, ``lti/store`` and :mod:`grader.course.store`. This module puts them together, so that the app,
the CLI and the tests hold one object, and names what they import.
"""

from __future__ import annotations

from grader.course import store as course_store
from grader.course.store import CourseStore
from grader.db import (
    DISK_FULL,
    STORE_BUSY,
    DiskFull,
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


class Store(AccountStore, SubmissionStore, LtiStore, CourseStore):
    """Thread-safe access to one data directory."""

    # in this order, as one script was before: a new grader.db is laid out as it always was, and
    # the origin migration below reads lti_users
    SCHEMAS = (accounts.SCHEMA, submissions.SCHEMA, lti_store.SCHEMA, course_store.SCHEMA)

    def _migrate(self) -> None:
        self._add_detail()
        self._add_origin()
        self._adopt_lti_policies()
