"""The course's own tables in grader.db: each assignment's schedule, students' extensions,
instructors' overrides, and the audit log of every change to them (appended, never rewritten:
the store has no UPDATE or DELETE for it). Part of :class:`grader.service.store.Store`; the
rules that read them are :mod:`grader.course.rules`."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from datetime import datetime
from typing import Any

from grader.course.clock import as_utc, from_epoch
from grader.course.rules import Schedule
from grader.db import Part

SCHEMA = """
CREATE TABLE IF NOT EXISTS course_schedules (
    assignment TEXT PRIMARY KEY,
    schedule TEXT NOT NULL,           -- JSON: Schedule's fields, times as UNIX seconds (UTC)
    updated_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS course_extensions (
    student_id TEXT NOT NULL,
    assignment TEXT NOT NULL,
    due REAL NOT NULL,
    close REAL,
    PRIMARY KEY (student_id, assignment)
);
CREATE TABLE IF NOT EXISTS course_overrides (
    student_id TEXT NOT NULL,
    assignment TEXT NOT NULL,
    score REAL NOT NULL,
    reason TEXT NOT NULL,
    PRIMARY KEY (student_id, assignment)
);
CREATE TABLE IF NOT EXISTS course_audit (
    id INTEGER PRIMARY KEY,
    at REAL NOT NULL,
    who TEXT NOT NULL,
    what TEXT NOT NULL,               -- schedule, extension, override, regrade
    assignment TEXT NOT NULL,
    student_id TEXT,
    old TEXT,
    new TEXT,
    reason TEXT NOT NULL DEFAULT ''
);
"""

_TIMES = ("due", "opens", "close")


def schedule_json(s: Schedule | None) -> str | None:
    if s is None:
        return None
    data = asdict(s)
    for k in _TIMES:
        data[k] = data[k].timestamp() if data[k] is not None else None
    return json.dumps(data, sort_keys=True)


def schedule_from_json(text: str) -> Schedule:
    data = json.loads(text)
    for k in _TIMES:
        data[k] = from_epoch(data[k]) if data.get(k) is not None else None
    return Schedule(**data)


def _readable_schedule(text: str) -> Schedule:
    """A stored schedule; one that does not read (written by hand, or by something else) is
    read as its times alone, never an error on every page."""
    try:
        return schedule_from_json(text)
    except (ValueError, TypeError, KeyError):
        try:
            data = json.loads(text)
        except ValueError:
            data = None
        data = data if isinstance(data, dict) else {}
        return Schedule(**{k: from_epoch(data[k]) for k in _TIMES if isinstance(data.get(k), (int, float))})


@dataclass(frozen=True)
class Extension:
    student_id: str
    assignment: str
    due: datetime
    close: datetime | None


@dataclass(frozen=True)
class Override:
    student_id: str
    assignment: str
    score: float
    reason: str


@dataclass(frozen=True)
class AuditEntry:
    at: datetime
    who: str
    what: str
    assignment: str
    student_id: str | None
    old: str | None
    new: str | None
    reason: str


class CourseStore(Part):
    """Schedules, extensions, overrides and their audit log; each change and its audit entry
    are one transaction; their times are the database's clock's (:class:`grader.db.Database`)."""

    def _audit(self, db, who: str, what: str, assignment: str, student_id: str | None, old: str | None,
               new: str | None, reason: str = "") -> None:
        db.execute("INSERT INTO course_audit (at, who, what, assignment, student_id, old, new, reason) "
                   "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", (self.clock.now().timestamp(), who, what, assignment, student_id, old, new, reason))

    def schedule(self, assignment: str) -> Schedule | None:
        rows = self._query("SELECT schedule FROM course_schedules WHERE assignment = ?", (assignment,))
        return _readable_schedule(rows[0]["schedule"]) if rows else None

    def set_schedule(self, assignment: str, schedule: Schedule | None, who: str, reason: str = "") -> None:
        """Set (None: remove) an assignment's schedule as given; audited with the old and new
        value. Unchecked: every door goes through :func:`grader.course.changes.set_schedule`."""
        self.change_schedule(assignment, lambda old: schedule, who, reason)

    def change_schedule(self, assignment: str, make: Callable[[Schedule | None], Schedule | None], who: str,
                        reason: str = "") -> Schedule | None:
        """The schedule ``make(old)`` gives (None: none), in one transaction with its audit
        entry: ``make`` runs under the write lock, so what it checked (the extensions, the old
        schedule) is what the write meets; an exception from it writes nothing."""
        with self._transaction() as db:
            row = db.execute("SELECT schedule FROM course_schedules WHERE assignment = ?", (assignment,)).fetchone()
            schedule = make(_readable_schedule(row["schedule"]) if row else None)
            old, new = (row["schedule"] if row else None), schedule_json(schedule)
            if new is None:
                db.execute("DELETE FROM course_schedules WHERE assignment = ?", (assignment,))
            else:
                db.execute("INSERT INTO course_schedules (assignment, schedule, updated_at) VALUES (?, ?, ?) "
                           "ON CONFLICT(assignment) DO UPDATE SET schedule = excluded.schedule, updated_at = excluded.updated_at",
                           (assignment, new, self.clock.now().timestamp()))
            self._audit(db, who, "schedule", assignment, None, old, new, reason)
        return schedule

    def counts(self, assignment: str) -> str:
        """Which submission counts for ``assignment``: ``latest`` (the default) or ``best``."""
        schedule = self.schedule(assignment)
        return schedule.counts if schedule else "latest"

    def set_counts(self, assignment: str, counts: str, who: str, reason: str = "") -> None:
        """Change only the rule for which submission counts (``grader lti score-policy`` and the
        instructor page's LTI box say the same through this); the rest of the schedule stays,
        and an assignment without one gets a schedule of just this rule (always open)."""
        self.set_schedule(assignment, replace(self.schedule(assignment) or Schedule(), counts=counts), who, reason)  # type: ignore[arg-type]

    def extension(self, student_id: str, assignment: str) -> Extension | None:
        rows = self._query("SELECT * FROM course_extensions WHERE student_id = ? AND assignment = ?", (student_id, assignment))
        return _extension(rows[0]) if rows else None

    def extensions(self, assignment: str | None = None) -> list[Extension]:
        sql = "SELECT * FROM course_extensions" + (" WHERE assignment = ?" if assignment else "") + " ORDER BY assignment, student_id"
        return [_extension(r) for r in self._query(sql, (assignment,) if assignment else ())]

    def grant_extension(self, student_id: str, assignment: str, due: datetime, close: datetime | None, who: str,
                        reason: str = "", check: Callable[[Schedule | None], None] | None = None) -> None:
        """The student's own due and close, audited; ``check(the class's schedule)`` runs under
        the write lock first (an exception from it writes nothing)."""
        due_s, close_s = as_utc(due).timestamp(), (as_utc(close).timestamp() if close else None)
        with self._transaction() as db:
            if check is not None:
                row = db.execute("SELECT schedule FROM course_schedules WHERE assignment = ?", (assignment,)).fetchone()
                check(_readable_schedule(row["schedule"]) if row else None)
            old = db.execute("SELECT due, close FROM course_extensions WHERE student_id = ? AND assignment = ?",
                             (student_id, assignment)).fetchone()
            db.execute("INSERT INTO course_extensions (student_id, assignment, due, close) VALUES (?, ?, ?, ?) "
                       "ON CONFLICT(student_id, assignment) DO UPDATE SET due = excluded.due, close = excluded.close",
                       (student_id, assignment, due_s, close_s))
            self._audit(db, who, "extension", assignment, student_id, json.dumps(dict(old)) if old else None,
                        json.dumps({"due": due_s, "close": close_s}), reason)

    def revoke_extension(self, student_id: str, assignment: str, who: str, reason: str = "") -> bool:
        with self._transaction() as db:
            old = db.execute("SELECT due, close FROM course_extensions WHERE student_id = ? AND assignment = ?",
                             (student_id, assignment)).fetchone()
            if old is None:
                return False
            db.execute("DELETE FROM course_extensions WHERE student_id = ? AND assignment = ?", (student_id, assignment))
            self._audit(db, who, "extension", assignment, student_id, json.dumps(dict(old)), None, reason)
        return True

    def override(self, student_id: str, assignment: str) -> Override | None:
        rows = self._query("SELECT * FROM course_overrides WHERE student_id = ? AND assignment = ?", (student_id, assignment))
        return Override(**dict(rows[0])) if rows else None

    def overrides(self, assignment: str) -> dict[str, Override]:
        rows = self._query("SELECT * FROM course_overrides WHERE assignment = ?", (assignment,))
        return {r["student_id"]: Override(**dict(r)) for r in rows}

    def set_override(self, student_id: str, assignment: str, score: float | None, reason: str, who: str) -> bool:
        """Set (None: clear) the student's final score for the assignment, with a reason (required)."""
        if not reason.strip():
            raise ValueError("an override needs a reason")
        with self._transaction() as db:
            old = db.execute("SELECT score FROM course_overrides WHERE student_id = ? AND assignment = ?",
                             (student_id, assignment)).fetchone()
            if score is None:
                if old is None:
                    return False
                db.execute("DELETE FROM course_overrides WHERE student_id = ? AND assignment = ?", (student_id, assignment))
            else:
                db.execute("INSERT INTO course_overrides (student_id, assignment, score, reason) VALUES (?, ?, ?, ?) "
                           "ON CONFLICT(student_id, assignment) DO UPDATE SET score = excluded.score, reason = excluded.reason",
                           (student_id, assignment, score, reason))
            self._audit(db, who, "override", assignment, student_id, None if old is None else _score_json(old["score"]),
                        None if score is None else _score_json(score), reason)
        return True

    def audit(self, assignment: str | None = None) -> list[AuditEntry]:
        sql = "SELECT * FROM course_audit" + (" WHERE assignment = ?" if assignment else "") + " ORDER BY id"
        return [AuditEntry(from_epoch(r["at"]), r["who"], r["what"], r["assignment"], r["student_id"], r["old"], r["new"],
                           r["reason"]) for r in self._query(sql, (assignment,) if assignment else ())]

    def audit_mark(self) -> int:
        """The newest audit entry's id (0 without one): a change to the course's rules from
        another process (the CLI) is seen by comparing marks."""
        rows = self._query("SELECT MAX(id) AS m FROM course_audit")
        return int(rows[0]["m"] or 0)

    def audit_regrade(self, assignment: str, who: str, requeued: int) -> None:
        with self._transaction() as db:
            self._audit(db, who, "regrade", assignment, None, None, json.dumps({"requeued": requeued}))


def _score_json(score: float) -> str:
    return json.dumps({"score": float(score)})


def audit_data(what: str, text: str | None) -> Any:
    """An audit entry's old or new value as typed data, one shape per kind: an override's
    ``{"score": 85.0}``, a regrade's ``{"requeued": 12}``, a schedule's or an extension's fields
    (:func:`schedule_json`). What an older version wrote (``"85"``, ``"12 requeued"``) reads into
    the same shape; None for none; a text nothing reads is that text."""
    if text is None:
        return None
    try:
        data: Any = json.loads(text)
    except ValueError:
        data = text
    if what == "override" and isinstance(data, (int, float)) and not isinstance(data, bool):
        return {"score": float(data)}
    if what == "regrade" and isinstance(data, str):
        found = re.fullmatch(r"(\d+) requeued", data.strip())
        return {"requeued": int(found.group(1))} if found else data
    return data


def _extension(r) -> Extension:
    return Extension(r["student_id"], r["assignment"], from_epoch(r["due"]), from_epoch(r["close"]) if r["close"] else None)


def move_student(db, old_id: str, new_id: str, at: float) -> int:
    """Inside a transaction of the caller's: the extensions and overrides of ``old_id`` become
    ``new_id``'s (an account given another id keeps its term; whoever gets ``old_id`` next gets
    none of it), each move in the audit log. How many moved."""
    moved = 0
    for table, what in (("course_extensions", "extension"), ("course_overrides", "override")):
        rows = db.execute(f"SELECT assignment FROM {table} WHERE student_id = ?", (old_id,)).fetchall()
        db.execute(f"UPDATE {table} SET student_id = ? WHERE student_id = ?", (new_id, old_id))
        for r in rows:
            db.execute("INSERT INTO course_audit (at, who, what, assignment, student_id, old, new, reason) "
                       "VALUES (?, 'roster import', ?, ?, ?, NULL, NULL, ?)",
                       (at, what, r["assignment"], new_id, f"moved with the account from {old_id}"))
        moved += len(rows)
    return moved
