"""A student's standing in the term: the schedule that applies to them (the class's, moved by
their extension), whether uploads are taken now, and a submission's lateness, penalty and final
score (an override is the final score). Reads the course's tables through the store."""

from __future__ import annotations

from datetime import datetime

from grader.course import rules
from grader.course.clock import from_epoch, show
from grader.course.store import CourseStore
from grader.i18n import N_, Text


def schedule_for(store: CourseStore, student_id: str, assignment: str) -> rules.Schedule | None:
    """The class's schedule with the student's extension applied; None where there is neither."""
    schedule = store.schedule(assignment)
    ext = store.extension(student_id, assignment)
    if ext is not None:
        schedule = (schedule or rules.Schedule()).extended(ext.due, ext.close)
    return schedule


def closed_reason(store: CourseStore, student_id: str, assignment: str, now: datetime, zone: str) -> Text | None:
    """Why ``assignment`` takes no upload from this student now (it has not opened, or it has
    closed, with the time in the course's zone), or None when it does."""
    schedule = schedule_for(store, student_id, assignment)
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
                raw: float | None, max_score: float) -> rules.Final:
    """One submission's lateness (from its own submission time, never a regrade's), penalty and
    final score under the student's schedule and override."""
    schedule = schedule_for(store, student_id, assignment) or rules.Schedule()
    override = store.override(student_id, assignment)
    return rules.standing(schedule, rules.Graded(sub_id, from_epoch(created_at), raw), max_score,
                          override.score if override else None)
