"""The one door for every change to the course term: a schedule set or cleared, an extension
granted or revoked, an override set or cleared, a class regrade recorded. The CLI, the JSON API
and the instructor page are thin adapters over these functions (docs/COURSE.md, "One door").

Each takes who, a reason and the values as a person typed them (a time as text in the course's
zone, or an aware datetime), checks the whole rule once, inside the write's own transaction:

- the assignment is installed; the student exists (extensions, overrides);
- every time reads, is kept and shown without error (:data:`grader.course.clock.RANGE`) and exists
  in the course's zone (a skipped local time is refused, an ambiguous one unless it has an offset);
- opens <= due <= close, for the class and for every student with an extension (a schedule change
  is checked against the extensions already granted, an extension against the schedule);
- 0 <= an override <= the assignment's max_score, a finite number, with a reason;

and refuses with one error, :class:`ChangeRefused`, whose sentence is a translatable
:class:`~grader.i18n.Text`; nothing is written or audited then. A change and its audit entry are
one transaction (:class:`grader.course.store.CourseStore`); then the term's ``notify`` is told the
assignment at once (the service's LMS poster: the scores the change moved are posted again).

A partial change changes only what it names: ``set_schedule(term, a, who, counts="best")`` keeps
the times and the late policy; a time given as None removes it; ``clear_schedule`` removes all.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass, fields, replace
from datetime import datetime
from typing import Any

from grader.course import rules
from grader.course.clock import TimeRefused, kept, parse_time, show
from grader.course.store import CourseStore, Extension, Override
from grader.errors import GraderError
from grader.i18n import N_, Text

TIMES = ("opens", "due", "close")
# what a time is called in a sentence (the forms and the CLI say "closes" for close)
FIELD_WORDS = {"opens": N_("opens"), "due": N_("due"), "close": N_("closes"), "late_penalty": N_("late penalty"),
               "late_floor": N_("floor"), "score": N_("score")}
TimeIn = str | datetime | None


class ChangeRefused(GraderError, ValueError):
    """A term change refused, nothing written: ``text`` says why (render it in the reader's
    language). ``missing``: what was to be removed is not there (the API answers 404)."""

    def __init__(self, text: Text, missing: bool = False):
        super().__init__(text.render())
        self.text = text
        self.missing = missing


@dataclass
class Term:
    """What a change is checked against and whom it tells: the course's part of the store (where
    the change and its audit entry are written), whether a student id is one of the course's
    (``is_student``: the accounts, which live above the course), the course's zone, the installed
    assignments (``max_score`` of one, or KeyError for a name not installed; any other error: its
    spec does not load) and the LMS poster's ``notify(assignment)``, where one runs in this
    process."""

    course: CourseStore
    _: KW_ONLY  # the rest by name: a call in the old order (the store, the zone, ...) fails at once
    is_student: Callable[[str], bool]
    zone: str
    max_score: Callable[[str], float]
    notify: Callable[[str], None] | None = None

    def known(self, assignment: str) -> str:
        try:
            self.max_score(assignment)
        except KeyError:
            raise ChangeRefused(Text(N_("no assignment %(name)s"), {"name": repr(assignment)})) from None
        except Exception:  # installed, but its spec does not load: its term can still be set
            pass
        return assignment

    def student(self, student_id: str) -> str:
        sid = student_id.strip()
        if not sid or not self.is_student(sid):
            raise ChangeRefused(Text(N_("no student %(id)s"), {"id": repr(student_id)}))
        return sid

    def told(self, assignment: str) -> None:
        if self.notify is not None:
            self.notify(assignment)


def read_time(value: TimeIn, zone: str, field: str) -> datetime | None:
    """A time as typed (ISO; no offset: the course's ``zone``) or given, in UTC; None for none.
    Refused, naming the field: a text that is not a time, one outside the kept range, a local
    time the clocks skip or show twice."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        return parse_time(value, zone) if isinstance(value, str) else kept(value)
    except TimeRefused as exc:
        problem = {"field": Text(FIELD_WORDS[field]), "problem": exc.text}
        raise ChangeRefused(Text(N_("%(field)s: %(problem)s"), problem)) from None


def _percent(value: Any, field: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and 0 <= number <= 100):
        raise ChangeRefused(Text(N_("%(field)s must be a number from %(low)s to %(high)s"),
                                 {"field": Text(FIELD_WORDS[field]), "low": "0", "high": "100"}))
    return number


def order_problem(s: rules.Schedule) -> Text | None:
    """Why the schedule's times cannot be (opens after due, close before due or opens), or None."""
    if s.opens and s.due and s.opens > s.due:
        return Text(N_("the assignment cannot open after it is due"))
    if s.due and s.close and s.close < s.due:
        return Text(N_("the assignment cannot close before it is due"))
    if s.opens and s.close and s.close < s.opens:
        return Text(N_("the assignment cannot close before it opens"))
    return None


def schedule_from(old: rules.Schedule | None, values: dict[str, Any], zone: str) -> rules.Schedule:
    """``old`` (or the defaults) with only the named ``values`` changed, each checked."""
    known = {f.name for f in fields(rules.Schedule)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ChangeRefused(Text(N_("a schedule has no %(field)s"), {"field": ", ".join(unknown)}))
    changed: dict[str, Any] = {}
    for name, value in values.items():
        if name in TIMES:
            changed[name] = read_time(value, zone, name)
        elif name in ("late_penalty", "late_floor"):
            changed[name] = _percent(value, name)
        elif name == "per" and value not in rules.INTERVAL_S:
            raise ChangeRefused(Text(N_("the interval is hour or day, not %(value)s"), {"value": repr(value)}))
        elif name == "counts" and value not in ("latest", "best"):
            raise ChangeRefused(Text(N_("what counts is latest or best, not %(value)s"), {"value": repr(value)}))
        else:
            changed[name] = value
    new = replace(old or rules.Schedule(), **changed)
    problem = order_problem(new)
    if problem is not None:
        raise ChangeRefused(problem)
    return new


def extension_problem(schedule: rules.Schedule | None, ext: Extension | tuple[datetime, datetime | None],
                      zone: str) -> Text | None:
    """Why an extension (its due and own close) cannot stand with the class's ``schedule``."""
    due, close = (ext.due, ext.close) if isinstance(ext, Extension) else ext
    if close is not None and close < due:
        return Text(N_("the assignment cannot close before it is due"))
    if schedule is not None and schedule.opens and due < schedule.opens:
        return Text(N_("an extension's due (%(due)s) cannot be before the assignment opens (%(opens)s)"),
                    {"due": show(due, zone), "opens": show(schedule.opens, zone)})
    return None


def set_schedule(term: Term, assignment: str, who: str, reason: str = "", *, whole: bool = False,
                 **values: Any) -> rules.Schedule:
    """Change the named parts of the assignment's schedule (``whole``: the rest back to the
    defaults, as a PUT of the whole schedule); the extensions already granted must still fit."""
    name = term.known(assignment)

    def make(old: rules.Schedule | None) -> rules.Schedule:
        new = schedule_from(None if whole else old, values, term.zone)
        for ext in term.course.extensions(name):
            problem = extension_problem(new, ext, term.zone)
            if problem is not None:
                raise ChangeRefused(Text(N_("%(student)s's extension: %(problem)s; change or revoke it first"),
                                         {"student": ext.student_id, "problem": problem}))
        return new

    new = term.course.change_schedule(name, make, who, reason.strip())
    term.told(name)
    return new


def clear_schedule(term: Term, assignment: str, who: str, reason: str = "") -> None:
    """Remove the assignment's schedule: always open, nothing late (extensions stay; each is the
    student's due under no class schedule)."""
    name = term.known(assignment)
    term.course.change_schedule(name, lambda old: None, who, reason.strip())
    term.told(name)


def set_counts(term: Term, assignment: str, counts: str, who: str, reason: str = "") -> rules.Schedule:
    """Only which submission counts (``grader lti score-policy``, the LMS box)."""
    return set_schedule(term, assignment, who, reason, counts=counts)


def grant_extension(term: Term, student_id: str, assignment: str, due: TimeIn, close: TimeIn, who: str,
                    reason: str = "") -> Extension:
    """The student's own due (and close; None: the later of the class's close and their due)."""
    name, sid = term.known(assignment), term.student(student_id)
    at = read_time(due, term.zone, "due")
    if at is None:
        raise ChangeRefused(Text(N_("%(field)s is required"), {"field": Text(FIELD_WORDS["due"])}))
    until = read_time(close, term.zone, "close")

    def check(schedule: rules.Schedule | None) -> None:
        problem = extension_problem(schedule, (at, until), term.zone)
        if problem is not None:
            raise ChangeRefused(problem)

    term.course.grant_extension(sid, name, at, until, who, reason.strip(), check=check)
    term.told(name)
    return Extension(sid, name, at, until)


def revoke_extension(term: Term, student_id: str, assignment: str, who: str, reason: str = "") -> None:
    name, sid = term.known(assignment), student_id.strip()
    if not term.course.revoke_extension(sid, name, who, reason.strip()):
        raise ChangeRefused(Text(N_("%(id)s has no extension for %(name)s"), {"id": sid, "name": name}), missing=True)
    term.told(name)


def _reason(reason: str) -> str:
    if not reason.strip():
        raise ChangeRefused(Text(N_("a reason is required")))
    return reason.strip()


def set_override(term: Term, student_id: str, assignment: str, score: Any, reason: str, who: str) -> Override:
    """The student's final score for the assignment everywhere (with or without a submission),
    until cleared: a finite number from 0 to the assignment's max_score, with a reason."""
    name, sid = term.known(assignment), term.student(student_id)
    try:
        top = term.max_score(name)
    except Exception:
        raise ChangeRefused(Text(N_("%(name)s does not load: its max_score is not known"), {"name": name})) from None
    try:
        points = float(score)
    except (TypeError, ValueError):
        points = math.nan
    if not (math.isfinite(points) and 0 <= points <= top):
        raise ChangeRefused(Text(N_("%(field)s must be a number from %(low)s to %(high)s"),
                                 {"field": Text(FIELD_WORDS["score"]), "low": "0", "high": f"{top:g}"}))
    why = _reason(reason)
    term.course.set_override(sid, name, points, why, who)
    term.told(name)
    return Override(sid, name, points, why)


def clear_override(term: Term, student_id: str, assignment: str, reason: str, who: str) -> None:
    name, sid = term.known(assignment), student_id.strip()
    why = _reason(reason)
    if not term.course.set_override(sid, name, None, why, who):
        raise ChangeRefused(Text(N_("%(id)s has no override for %(name)s"), {"id": sid, "name": name}), missing=True)
    term.told(name)


def record_regrade(course: CourseStore, assignment: str, who: str, requeued: int,
                   notify: Callable[[str], None] | None = None) -> None:
    """A class regrade in the audit log (who asked, how many were queued)."""
    course.audit_regrade(assignment, who, requeued)
    if notify is not None:
        notify(assignment)
