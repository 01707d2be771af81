"""What the JSON API and the pages both show and check: a submission as the caller may see it,
ownership (another student's submission is 404), known assignments, and the hourly limits."""

from __future__ import annotations

import logging
from datetime import datetime

from fastapi import HTTPException, Request, status

from grader import i18n
from grader.course import changes
from grader.course.term import Rules, closed_reason, raw_grade, standing_of
from grader.engine.assignment import SpecError
from grader.engine.result import Result
from grader.i18n import N_, Text
from grader.service.catalogue import Catalogue
from grader.service.models import RateInfo, SubmissionOut
from grader.service.refusal import Refusal
from grader.service.store import RateLimited, Store, Submission, User, retry_after
from grader.settings import Settings

log = logging.getLogger("grader.service")

IMAGE_KINDS = ("student", "reference", "diff")


def rate_info(store: Store, settings: Settings, user: User, assignment: str) -> tuple[RateInfo, float]:
    """Remaining submissions in the window (the lower of the per-assignment and the total cap),
    and seconds until the next one is allowed. Informative only: the cap that counts is checked
    with the INSERT (store.create_submission)."""
    now = store.clock.now().timestamp()  # the course's clock, as the caps count by
    since = now - settings.rate_window_s
    times = store.recent_times(user, assignment, since)
    remaining = max(settings.rate_limit - len(times), 0)
    retry = retry_after(times, settings.rate_limit, settings.rate_window_s, now)
    total, total_remaining = settings.rate_limit_total, None
    if total > 0:
        every = store.recent_times(user, None, since)
        total_remaining = max(total - len(every), 0)
        remaining = min(remaining, total_remaining)
        retry = max(retry, retry_after(every, total, settings.rate_window_s, now))
    return RateInfo(limit=settings.rate_limit, remaining=remaining, window_s=settings.rate_window_s,
                    total_limit=total, total_remaining=total_remaining), retry


def too_many(exc: RateLimited, lang: str | None = None) -> HTTPException:
    return Refusal(status.HTTP_429_TOO_MANY_REQUESTS, exc.text, headers={"Retry-After": str(exc.retry_after)})


def check_rate(store: Store, settings: Settings, user: User, assignment: str, lang: str | None = None) -> RateInfo:
    """The caller's rate information, or 429 with Retry-After when a student's limit is reached:
    a quick answer before the body is read (the check that holds is the INSERT's)."""
    if not user.is_instructor:
        try:
            store.check_limits(user, assignment, limit=settings.rate_limit, total_limit=settings.rate_limit_total,
                               window_s=settings.rate_window_s, zone=settings.timezone)
        except RateLimited as exc:
            raise too_many(exc, lang) from None
    return rate_info(store, settings, user, assignment)[0]


def known_assignment(catalogue: Catalogue, name: str) -> str:
    """``name``, if it is installed (its spec may not load); else 404."""
    if name not in catalogue:
        raise Refusal(status.HTTP_404_NOT_FOUND, Text(N_("no assignment %(name)s"), {"name": repr(name)}))
    return name


SPEC_RETRY_S = 300  # Retry-After while an assignment's spec does not load: an instructor must mend it


def gradable_assignment(catalogue: Catalogue, name: str) -> str:
    """``name``, if it is installed and its spec loads as the workers will load it. Otherwise an
    upload would be accepted only to fail in every worker and be retried for ever: it is
    refused (503, nothing stored, no submission counted), and the error is logged for the
    instructor, who sees it in full from the regrade calls (:func:`loadable_spec`)."""
    known_assignment(catalogue, name)
    try:
        catalogue.load(name)
    except SpecError as exc:
        log.error("uploads to %s refused: its spec does not load: %s", name, exc)
        raise Refusal(status.HTTP_503_SERVICE_UNAVAILABLE,
                      Text(N_("%(name)s cannot be graded right now: its specification has an error that the instructor "
                              "must fix; your file was not accepted, try again later"), {"name": name}),
                      headers={"Retry-After": str(SPEC_RETRY_S)}) from None
    return name


def loadable_spec(catalogue: Catalogue, name: str) -> str:
    """``name``, if its spec loads; else 422 with the error, before a regrade takes any stored
    result away (a broken edit must not turn a class's grades into an endless retry)."""
    try:
        catalogue.load(name)
    except SpecError as exc:
        raise HTTPException(422,
                            f"{name} does not load, nothing was regraded: {exc}") from exc
    return name


def view(sub: Submission, user: User, lang: str | None = None, store: Store | None = None,
         terms: dict[str, Rules] | None = None) -> SubmissionOut:
    """``sub`` as ``user`` may see it, its student-facing texts in ``lang`` (none: English); with
    the ``store``, its lateness, penalty and final score under the course's rules (``terms``: a
    list's cache, each assignment's rules read once for all its submissions)."""
    result = full = None
    images: dict[str, dict[str, str]] = {}
    if sub.result_json:
        full = Result.model_validate_json(sub.result_json)
        result = full if user.is_instructor else full.for_student()
        result = result.localized(lang)
        if full.status.value == "graded":
            images = {c.name: {k: f"/api/v1/submissions/{sub.id}/images/{c.name}/{k}" for k in IMAGE_KINDS}
                      for c in full.cases if c.visible}
    term = {}
    if store is not None:
        raw = raw_grade(sub.state, sub.status, sub.score) if full is not None else None
        rules_now = None
        if terms is not None:
            if sub.assignment not in terms:
                terms[sub.assignment] = Rules.read(store.course, sub.assignment)
            rules_now = terms[sub.assignment]
        final = standing_of(store.course, sub.id, sub.student_id, sub.assignment, sub.created_at, raw,
                            full.max_score if full is not None else 0.0, rules_now)
        term = {"late_seconds": final.late_seconds, "penalty_points": final.penalty_points, "final_score": final.final_score}
    return SubmissionOut(id=sub.id, assignment=sub.assignment, state=sub.state, student_id=sub.student_id,
                         filename=sub.filename, size=sub.size, created_at=sub.created_at, finished_at=sub.finished_at,
                         grade_s=sub.grade_s, status=sub.status, score=sub.score, result=result, images=images,
                         detail=i18n.say(sub.detail, lang) if sub.state != "done" and sub.detail else None, **term)


def check_open(store: Store, settings: Settings, user: User, assignment: str, at: datetime | None = None,
               term: Rules | None = None) -> None:
    """404 for a student's upload to an assignment the course does not use (``grader course set
    --assignments``); 403, nothing stored and no submission counted, when the assignment takes no upload from
    this student at ``at`` (default now: before it opens, after it closes); instructors may
    always submit. An upload passes ``at``, the time its request began, and is stored with that
    same time: the time that decides "open or closed" is the submission's own."""
    if user.is_instructor:
        return
    if settings.course_assignments and assignment not in settings.course_assignments:  # not one the course uses
        raise Refusal(status.HTTP_404_NOT_FOUND, Text(N_("no assignment %(name)s"), {"name": repr(assignment)}))
    why = closed_reason(store.course, user.student_id, assignment, at or store.clock.now(), settings.timezone, term)
    if why is not None:
        raise Refusal(status.HTTP_403_FORBIDDEN, why)


def owned(store: Store, sid: str, user: User) -> Submission:
    sub = store.get(sid)
    if sub is None or (sub.user_id != user.id and not user.is_instructor):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such submission")  # the same answer for "not yours"
    return sub


def term_of(request: Request, store: Store, settings: Settings, catalogue: Catalogue) -> changes.Term:
    """The one door for term changes (:mod:`grader.course.changes`) as this app holds it: its
    store, the course's zone, the installed assignments and, where it runs, the LMS poster,
    told of each change at once."""
    lti = getattr(request.app.state, "lti", None)

    def max_score(name: str) -> float:
        if name not in catalogue:
            raise KeyError(name)
        return catalogue.load(name).spec.assignment.max_score

    return changes.Term(store.course, is_student=lambda sid: store.user(sid) is not None, zone=settings.timezone,
                        max_score=max_score, notify=lti.poster.queue_assignment if lti is not None else None)
