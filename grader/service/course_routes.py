"""The course term in the JSON API, for instructors: an assignment's schedule, students'
extensions and overrides, the standings they give, and the audit log (docs/COURSE.md).

Writes take a bearer token (the API has no CSRF check; the instructor page has its own forms).
Times in a body are ISO 8601; one without an offset is in the course's time zone
(``GRADER_TIMEZONE``); answers give them in UTC (``...Z``) and, beside each, as people read them
in the course's zone. A change takes effect at once: final scores are computed from it when read,
and every LTI link whose counting score changed is queued to be posted again (nothing is
rendered again)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from grader.course import changes, rules
from grader.course.clock import show
from grader.course.store import AuditEntry, Extension
from grader.course.term import describe, schedule_for, standings
from grader.service.deps import BearerInstructor, CatalogueDep, InstructorUser, SettingsDep, StoreDep
from grader.service.views import known_assignment, term_of

router = APIRouter(prefix="/api/v1", tags=["course"])


class ScheduleIn(BaseModel):
    due: str | None = Field(None, description="ISO time; without an offset, in the course's time zone")
    opens: str | None = None
    close: str | None = None
    late_penalty: float = Field(0.0, description="percent of max_score per started interval after due")
    per: Literal["hour", "day"] = "day"
    late_floor: float = Field(0.0, description="percent of max_score a penalty never takes a grade below")
    counts: Literal["latest", "best"] = "latest"
    reason: str = ""


class ScheduleOut(BaseModel):
    assignment: str
    scheduled: bool = Field(description="false: no schedule (always open, nothing late)")
    due: str | None = None
    opens: str | None = None
    close: str | None = None
    shown: dict[str, str | None] = Field(default_factory=dict, description="due/opens/close in the course's time zone")
    late_penalty: float = 0.0
    per: str = "day"
    late_floor: float = 0.0
    counts: str = "latest"


class ExtensionIn(BaseModel):
    due: str
    close: str | None = None
    reason: str = ""


class ExtensionOut(BaseModel):
    student_id: str
    assignment: str
    due: str
    close: str | None = Field(description="the close that applies to the student: their own, else the later of the "
                                          "class's close and their due")
    shown: dict[str, str | None]


class OverrideIn(BaseModel):
    score: float = Field(description="a finite number from 0 to the assignment's max_score")
    reason: str = Field("", description="required: why, for the student and the audit log")


class Reason(BaseModel):
    reason: str = Field("", description="required")


class StandingOut(BaseModel):
    student_id: str
    submissions: int
    counting_id: str | None
    final_score: float | None
    late_seconds: int | None
    penalty_points: float | None
    best: float | None
    override: float | None
    override_reason: str | None
    extension_due: str | None


class AuditOut(BaseModel):
    at: str
    shown: str
    who: str
    what: str
    assignment: str
    student_id: str | None
    old: str | None = Field(description="as stored (a schedule or extension as JSON, times in UNIX seconds)")
    new: str | None
    old_shown: str = Field(description="the old value as people read it, times in the course's zone")
    new_shown: str
    reason: str


def _utc(t: datetime | None) -> str | None:
    return None if t is None else t.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _schedule_out(name: str, s: rules.Schedule | None, zone: str) -> ScheduleOut:
    if s is None:
        return ScheduleOut(assignment=name, scheduled=False)
    return ScheduleOut(assignment=name, scheduled=True, due=_utc(s.due), opens=_utc(s.opens), close=_utc(s.close),
                       shown={k: show(getattr(s, k), zone) for k in ("due", "opens", "close")},
                       late_penalty=s.late_penalty, per=s.per, late_floor=s.late_floor, counts=s.counts)


def _extension_out(store, e: Extension, zone: str) -> ExtensionOut:
    """An extension with the close that applies to the student (their own, else the later of
    the class's close and their due)."""
    mine = schedule_for(store.course, e.student_id, e.assignment)
    close = mine.close if mine else e.close
    return ExtensionOut(student_id=e.student_id, assignment=e.assignment, due=_utc(e.due) or "", close=_utc(close),
                        shown={"due": show(e.due, zone), "close": show(close, zone)})


def who(user) -> str:
    return f"api:{user.student_id}"


@router.get("/assignments/{assignment}/schedule", response_model=ScheduleOut)
def get_schedule(assignment: str, user: InstructorUser, store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: the assignment's schedule (``scheduled: false`` without one)."""
    name = known_assignment(catalogue, assignment)
    return _schedule_out(name, store.schedule(name), settings.timezone)


def _schedule_change(request: Request, assignment: str, body: ScheduleIn, user, store, settings, catalogue,
                     whole: bool) -> ScheduleOut:
    name = known_assignment(catalogue, assignment)
    named = body.model_fields_set - {"reason"}
    values = {k: getattr(body, k) for k in (ScheduleIn.model_fields.keys() - {"reason"} if whole else named)}
    schedule = changes.set_schedule(term_of(request, store, settings, catalogue), name, who(user), body.reason,
                                    whole=whole, **values)
    return _schedule_out(name, schedule, settings.timezone)


@router.put("/assignments/{assignment}/schedule", response_model=ScheduleOut)
def put_schedule(assignment: str, body: ScheduleIn, request: Request, user: BearerInstructor, store: StoreDep,
                 settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: set the whole schedule (what the body leaves out is the default). 422, with
    the sentence, for a time that does not read, is not kept or does not exist in the course's
    zone, an order that cannot be, or an extension the schedule would break."""
    return _schedule_change(request, assignment, body, user, store, settings, catalogue, whole=True)


@router.patch("/assignments/{assignment}/schedule", response_model=ScheduleOut)
def patch_schedule(assignment: str, body: ScheduleIn, request: Request, user: BearerInstructor, store: StoreDep,
                   settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: change only what the body names (``null`` removes a time); the rest stays."""
    return _schedule_change(request, assignment, body, user, store, settings, catalogue, whole=False)


@router.delete("/assignments/{assignment}/schedule", response_model=ScheduleOut)
def delete_schedule(assignment: str, request: Request, user: BearerInstructor, store: StoreDep, settings: SettingsDep,
                    catalogue: CatalogueDep, reason: str = ""):
    """Instructor: remove the schedule (always open, nothing late)."""
    name = known_assignment(catalogue, assignment)
    changes.clear_schedule(term_of(request, store, settings, catalogue), name, who(user), reason)
    return _schedule_out(name, None, settings.timezone)


@router.get("/assignments/{assignment}/extensions", response_model=list[ExtensionOut])
def list_extensions(assignment: str, user: InstructorUser, store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: the assignment's extensions."""
    return [_extension_out(store, e, settings.timezone) for e in store.extensions(known_assignment(catalogue, assignment))]


@router.put("/assignments/{assignment}/extensions/{student_id}", response_model=ExtensionOut)
def put_extension(assignment: str, student_id: str, body: ExtensionIn, request: Request, user: BearerInstructor,
                  store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: the student's own due (and close; without one, the later of the class's
    close and their due). 422 for a student not in the course, a time as for the schedule, a
    close before the due, or a due before the assignment opens."""
    name = known_assignment(catalogue, assignment)
    ext = changes.grant_extension(term_of(request, store, settings, catalogue), student_id, name, body.due,
                                  body.close, who(user), body.reason)
    return _extension_out(store, ext, settings.timezone)


@router.delete("/assignments/{assignment}/extensions/{student_id}", status_code=204)
def delete_extension(assignment: str, student_id: str, request: Request, user: BearerInstructor, store: StoreDep,
                     settings: SettingsDep, catalogue: CatalogueDep, reason: str = ""):
    """Instructor: revoke the student's extension (404 when they have none)."""
    name = known_assignment(catalogue, assignment)
    changes.revoke_extension(term_of(request, store, settings, catalogue), student_id, name, who(user), reason)


@router.put("/assignments/{assignment}/overrides/{student_id}", response_model=StandingOut)
def put_override(assignment: str, student_id: str, body: OverrideIn, request: Request, user: BearerInstructor,
                 store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: the student's final score for the assignment (a finite number from 0 to
    max_score), with a reason; it stands through later uploads and regrades until cleared."""
    name = known_assignment(catalogue, assignment)
    changes.set_override(term_of(request, store, settings, catalogue), student_id, name, body.score, body.reason,
                         who(user))
    return _standing_of(store, catalogue, name, student_id)


@router.delete("/assignments/{assignment}/overrides/{student_id}", response_model=StandingOut)
def delete_override(assignment: str, student_id: str, body: Reason, request: Request, user: BearerInstructor,
                    store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """Instructor: clear the override (with a reason); 404 when there is none."""
    name = known_assignment(catalogue, assignment)
    changes.clear_override(term_of(request, store, settings, catalogue), student_id, name, body.reason, who(user))
    return _standing_of(store, catalogue, name, student_id)


def _standing_of(store, catalogue, name: str, student_id: str) -> StandingOut:
    rows = [s for s in _standings(store, catalogue, name) if s.student_id == student_id]
    if rows:
        return rows[0]
    o = store.override(student_id, name)
    return StandingOut(student_id=student_id, submissions=0, counting_id=None, final_score=o.score if o else None,
                       late_seconds=None, penalty_points=None, best=None, override=o.score if o else None,
                       override_reason=o.reason if o else None, extension_due=None)


def _standings(store, catalogue, name: str) -> list[StandingOut]:
    max_score = catalogue.load(name).spec.assignment.max_score
    out = []
    for st in standings(store.course, name, store.for_assignment(name), max_score):
        f = st.finals.get(st.counting_id) if st.counting_id else None
        out.append(StandingOut(student_id=st.student_id, submissions=len(st.submissions), counting_id=st.counting_id,
                               final_score=st.final_score, late_seconds=f.late_seconds if f else None,
                               penalty_points=f.penalty_points if f else None, best=st.best,
                               override=st.override.score if st.override else None,
                               override_reason=st.override.reason if st.override else None,
                               extension_due=_utc(st.extension.due) if st.extension else None))
    return out


@router.get("/assignments/{assignment}/standings", response_model=list[StandingOut])
def get_standings(assignment: str, user: InstructorUser, store: StoreDep, catalogue: CatalogueDep):
    """Instructor: every student's standing: the submission that counts, its lateness and
    penalty, the final score (the override where there is one), their count and best."""
    return _standings(store, catalogue, known_assignment(catalogue, assignment))


def _audit_out(e: AuditEntry, zone: str) -> AuditOut:
    return AuditOut(at=_utc(e.at) or "", shown=show(e.at, zone) or "", who=e.who, what=e.what, assignment=e.assignment,
                    student_id=e.student_id, old=e.old, new=e.new, old_shown=describe(e.old, zone, e.what),
                    new_shown=describe(e.new, zone, e.what), reason=e.reason)


@router.get("/audit", response_model=list[AuditOut])
def get_audit(user: InstructorUser, store: StoreDep, settings: SettingsDep, assignment: str | None = None):
    """Instructor: the audit log (every schedule, extension and override change and every class
    regrade), oldest first, optionally of one assignment."""
    return [_audit_out(e, settings.timezone) for e in store.audit(assignment)]
