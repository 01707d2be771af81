"""A student's standing in the term: the schedule that applies to them (the class's, moved by
their extension), whether uploads are taken now, and a submission's lateness, penalty and final
score (an override is the final score). Reads the course's tables through the store."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime
from typing import Protocol

from grader.course import rules
from grader.course.clock import from_epoch, show
from grader.course.store import CourseStore, Extension, Override, audit_data
from grader.i18n import N_, Text


def schedule_for(store: CourseStore, student_id: str, assignment: str) -> rules.Schedule | None:
    """The class's schedule with the student's extension applied; None where there is neither."""
    schedule = store.schedule(assignment)
    ext = store.extension(student_id, assignment)
    if ext is not None:
        schedule = (schedule or rules.Schedule()).extended(ext.due, ext.close)
    return schedule


def closed_reason(store: CourseStore, student_id: str, assignment: str, now: datetime, zone: str,
                  term: Rules | None = None) -> Text | None:
    """Why ``assignment`` takes no upload from this student now (it has not opened, or it has
    closed, with the time in the course's zone), or None when it does (``term``: the
    assignment's rules already read for this request; else read here)."""
    schedule = term.schedule_for(student_id) if term is not None else schedule_for(store, student_id, assignment)
    if schedule is None:
        return None
    state = rules.state(schedule, now)
    if state == "before":
        return Text(N_("%(assignment)s opens at %(time)s; your file was not accepted"),
                    {"assignment": assignment, "time": show(schedule.opens, zone)})
    if state == "closed":
        return Text(N_("%(assignment)s closed at %(time)s; your file was not accepted"),
                    {"assignment": assignment, "time": show(schedule.close, zone)})
    return None


def raw_grade(state: str, status: str | None, score: float | None) -> float | None:
    """A submission's grade for the rules: its score once graded, 0 for another verdict (a
    compile error earns nothing), None while it has no verdict (no grade, no penalty)."""
    if state != "done":
        return None
    return score if status == "graded" and score is not None else 0.0


def standing_of(store: CourseStore, sub_id: str, student_id: str, assignment: str, created_at: float,
                raw: float | None, max_score: float, term: Rules | None = None) -> rules.Final:
    """One submission's lateness (from its own submission time, never a regrade's), penalty and
    final score under the student's schedule and override (``term``: the assignment's rules
    already read, for a list of submissions; else read here)."""
    if term is not None:
        schedule, override = term.schedule_for(student_id) or rules.Schedule(), term.overrides.get(student_id)
    else:
        schedule = schedule_for(store, student_id, assignment) or rules.Schedule()
        override = store.override(student_id, assignment)
    return rules.standing(schedule, rules.Graded(sub_id, from_epoch(created_at), raw), max_score,
                          override.score if override else None)


class Graded(Protocol):
    """What the rules read of a stored submission (the service's ``Submission`` has it)."""

    id: str
    student_id: str
    state: str
    status: str | None
    score: float | None
    created_at: float


@dataclass
class Standing:
    """One student's standing in one assignment: every submission (oldest first) with its own
    lateness, penalty and final score, the one that counts under the assignment's rule, the
    best final score, and the extension and override that apply. The one place that decides
    which grade counts: the student page, grades.csv, the instructor table and LTI passback all
    read it."""

    student_id: str
    submissions: list  # of Graded, oldest first
    finals: dict[str, rules.Final]  # by submission id, without the override
    counting_id: str | None  # the submission that counts (None: none before close, or none yet)
    best: float | None  # the best final score after penalties (no override)
    override: Override | None
    extension: Extension | None
    schedule: rules.Schedule | None  # with the extension applied; None: no schedule

    @property
    def counting(self) -> Graded | None:
        return next((s for s in self.submissions if s.id == self.counting_id), None)

    @property
    def latest(self) -> Graded | None:
        return self.submissions[-1] if self.submissions else None

    @property
    def final_score(self) -> float | None:
        """The student's grade for the assignment: the override, else the counting submission's
        final score (None before anything counts)."""
        if self.override is not None:
            return self.override.score
        return self.finals[self.counting_id].final_score if self.counting_id else None


@dataclass(frozen=True)
class Rules:
    """An assignment's term as read once (one query each): the class's schedule, every
    extension and every override, by student. What a page needs for any number of students."""

    schedule: rules.Schedule | None
    extensions: dict[str, Extension]
    overrides: dict[str, Override]

    @classmethod
    def read(cls, store: CourseStore, assignment: str, student_id: str | None = None) -> Rules:
        """The assignment's term; with ``student_id``, only that student's extension and
        override (one request about one student: an upload, its answer), the class's schedule
        all the same."""
        if student_id is None:
            return cls(store.schedule(assignment), {e.student_id: e for e in store.extensions(assignment)},
                       store.overrides(assignment))
        ext, over = store.extension(student_id, assignment), store.override(student_id, assignment)
        return cls(store.schedule(assignment), {student_id: ext} if ext is not None else {},
                   {student_id: over} if over is not None else {})

    def schedule_for(self, student_id: str) -> rules.Schedule | None:
        """The class's schedule with the student's extension applied (total: never raises)."""
        ext = self.extensions.get(student_id)
        if ext is None:
            return self.schedule
        return (self.schedule or rules.Schedule()).extended(ext.due, ext.close)


def standing(store: CourseStore, student_id: str, assignment: str, subs: Iterable[Graded], max_score: float,
             term: Rules | None = None) -> Standing:
    """``student_id``'s standing from their submissions of ``assignment`` (any order); ``term``:
    the assignment's rules already read (else they are read here)."""
    term = term or Rules.read(store, assignment)
    mine = sorted(subs, key=lambda s: (s.created_at, s.id))
    schedule = term.schedule_for(student_id)
    rule = schedule or rules.Schedule()
    graded = [rules.Graded(s.id, from_epoch(s.created_at), raw_grade(s.state, s.status, s.score)) for s in mine]
    finals = {g.id: rules.standing(rule, g, max_score) for g in graded}
    counts = rules.counting(rule, [g for g in graded if g.raw is not None], max_score)
    best = max((f.final_score for f in finals.values() if f.final_score is not None), default=None)
    return Standing(student_id, mine, finals, counts.id if counts else None, best,
                    term.overrides.get(student_id), term.extensions.get(student_id), schedule)


def standings(store: CourseStore, assignment: str, subs: Iterable[Graded], max_score: float) -> list[Standing]:
    """Every student's standing in ``assignment``, by student id: everyone who submitted, and
    everyone with an override (a grade without a submission: an oral exam). The term is read
    once for all of them."""
    term = Rules.read(store, assignment)
    by_student: dict[str, list[Graded]] = {sid: [] for sid in term.overrides}
    for s in subs:
        by_student.setdefault(s.student_id, []).append(s)
    return [standing(store, sid, assignment, by_student[sid], max_score, term) for sid in sorted(by_student)]


def describe(value: str | None, zone: str, what: str = "") -> str:
    """An audit entry's old or new value (of the kind ``what``) as a person reads it: a
    schedule's or an extension's times in the course's zone (``due 2027-01-15 23:59 JST, close
    ...; late 10% per day, floor 50%; counts latest``), an override's score (``85``), a regrade's
    count (``12 requeued``), other values as stored; ``-`` for none."""
    data = audit_data(what, value)
    if value is None:
        return "-"
    if not isinstance(data, dict):
        return value
    if what == "override" and isinstance(data.get("score"), (int, float)):
        return f"{data['score']:g}"
    if what == "regrade" and isinstance(data.get("requeued"), int):
        return f"{data['requeued']} requeued"
    times = ", ".join(f"{k} {_when(data[k], zone)}" for k in ("opens", "due", "close") if data.get(k) is not None)
    if "counts" not in data:  # an extension
        return times or "-"
    rules_text = f"late {_number(data.get('late_penalty', 0))}% per {data.get('per', 'day')}, floor {_number(data.get('late_floor', 0))}%"
    return "; ".join(p for p in (times, rules_text, f"counts {data.get('counts', 'latest')}") if p)


def _when(value, zone: str) -> str:
    """A stored time as people read it; a value that is not one (an old or foreign entry) as it is."""
    return show(from_epoch(value), zone) if isinstance(value, (int, float)) else str(value)


def _number(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)
