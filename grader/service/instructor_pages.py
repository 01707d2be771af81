"""The instructor's pages: the class table (``GET /instructor``), one student's every submission
(``GET /instructor/students/{student_id}``), and the forms that change the term: the schedule,
extensions, overrides and regrades. The LMS box's own forms are in
:mod:`grader.service.lti.routes`.

The forms are thin adapters over the one door for term changes (:mod:`grader.course.changes`,
as the CLI and the JSON API are), each change audited with the instructor's account as
``web:<student id>`` and told to the LMS poster at once; which submission counts is
:func:`grader.course.term.standings`, never decided here. Every form is a plain POST (no
JavaScript) behind :func:`grader.service.pages.same_origin`, the pages' CSRF guard: a foreign page
cannot change a grade with an instructor's cookie. A refused form shows its page again, with the
reason in the instructor's language and the status 422.
"""

from __future__ import annotations

from collections.abc import Callable
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from grader.course import changes
from grader.course.term import standing, standings
from grader.engine.assignment import SpecError
from grader.i18n import N_, Text
from grader.service import instructor_views as iv
from grader.service.catalogue import Catalogue
from grader.service.class_stats import class_stats, extension_reasons
from grader.service.deps import CatalogueDep, InstructorUser, PageLang, ServiceDep, SettingsDep, StoreDep
from grader.service.lti.scores import open_posts
from grader.service.pages import _assignments, _local_path, same_origin, templates
from grader.service.store import Store, User
from grader.service.views import known_assignment, loadable_spec, owned, term_of
from grader.settings import Settings

router = APIRouter(include_in_schema=False)

Guard = Depends(same_origin)


def who(user: User) -> str:
    """The audit log's name for a change made on these pages."""
    return f"web:{user.student_id}"


def max_score(catalogue: Catalogue, assignment: str) -> float:
    """The assignment's points; 100 while its spec does not load (the page still shows the class)."""
    try:
        return catalogue.load(assignment).spec.assignment.max_score
    except SpecError:
        return 100.0


def _current(catalogue: Catalogue, settings: Settings, assignment: str | None) -> str:
    return assignment if assignment and assignment in catalogue else settings.default_assignment


def _class_page(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue, lang: str,
                current: str, error: Text | None = None, status_code: int = 200) -> HTMLResponse:
    zone = settings.timezone
    subs = store.for_assignment(current)
    schedule = store.schedule(current)
    students = store.users("student")
    top = max_score(catalogue, current)
    class_standings = standings(store.course, current, subs, top)
    audit = store.audit(current)
    return templates.TemplateResponse(request, "instructor.html", {
        "user": user, "assignments": _assignments(catalogue), "current": current, "zone": zone, "error": error,
        "rows": iv.class_rows(class_standings, students, zone, lang, extension_reasons(audit)),
        "stats": class_stats(class_standings, top, lang),
        "total": len(subs), "students": students, "max_score": top,
        "schedule_text": iv.describe_schedule(schedule, zone, lang), "schedule": iv.schedule_fields(schedule, zone),
        "has_schedule": schedule is not None, "audit": iv.audit_rows(audit, zone, lang),
        "lti_policy": store.lti_policy(current), "lti_posts": iv.lti_rows(open_posts(store, current), lang),
        "lti_links": len(store.lti_links(assignment=current)), "here_path": f"/instructor?{urlencode({'assignment': current})}"},
        status_code=status_code)


def _student_page(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue, lang: str,
                  student: User, current: str, error: Text | None = None, status_code: int = 200) -> HTMLResponse:
    zone = settings.timezone
    subs = [s for s in store.for_assignment(current) if s.user_id == student.id]
    st = standing(store.course, student.student_id, current, subs, max_score(catalogue, current))
    counts = {a["name"]: sum(s.user_id == student.id for s in store.for_assignment(a["name"]))
              for a in _assignments(catalogue)}
    return templates.TemplateResponse(request, "instructor_student.html", {
        "user": user, "student": student, "assignments": _assignments(catalogue), "counts": counts, "current": current,
        "zone": zone, "error": error, "rows": iv.submission_rows(st, zone, lang), "final": iv.number(st.final_score),
        "best": iv.number(st.best), "max_score": max_score(catalogue, current),
        "schedule_text": iv.describe_schedule(st.schedule, zone, lang),
        "override": st.override, "extension": iv.describe_extension(st.extension.due, st.extension.close, zone, lang)
        if st.extension else "", "students": [student],
        "here_path": f"/instructor/students/{student.student_id}?{urlencode({'assignment': current})}"},
        status_code=status_code)


@router.get("/instructor", response_class=HTMLResponse)
def instructor_page(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                    catalogue: CatalogueDep, lang: PageLang, assignment: str | None = None):
    """The class: one row per student (what counts, and why), the schedule, extensions,
    overrides, the audit log and the LMS box, for one assignment."""
    return _class_page(request, user, store, settings, catalogue, lang, _current(catalogue, settings, assignment))


@router.get("/instructor/students/{student_id}", response_class=HTMLResponse)
def student_page(student_id: str, request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                 catalogue: CatalogueDep, lang: PageLang, assignment: str | None = None):
    """One student's every submission of an assignment, the counting one marked, with links to
    each result and a regrade button for each."""
    student = store.user(student_id)
    if student is None:
        raise HTTPException(404, "no such student")
    return _student_page(request, user, store, settings, catalogue, lang, student,
                         _current(catalogue, settings, assignment))


def _back(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue, lang: str,
          assignment: str, next_path: str, error: Text | None = None):
    """Where a form goes once done: the page it came from (a path of this site), or that page
    again with the reason a refused form was refused (422)."""
    target = _local_path(next_path) if next_path else f"/instructor?{urlencode({'assignment': assignment})}"
    if error is None:
        return RedirectResponse(target, status_code=303)
    if target.startswith("/instructor/students/"):
        student = store.user(target.split("?")[0].rsplit("/", 1)[-1])
        if student is not None:
            return _student_page(request, user, store, settings, catalogue, lang, student, assignment, error, 422)
    return _class_page(request, user, store, settings, catalogue, lang, assignment, error, 422)


def _change(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue, lang: str,
            assignment: str, next_path: str, change: Callable[[changes.Term, str], object]):
    """Make one change through the door (:mod:`grader.course.changes`) as ``web:<instructor>``,
    then back to the page; a refused one shows the page again with the door's sentence (422)."""
    try:
        change(term_of(request, store, settings, catalogue), who(user))
    except changes.ChangeRefused as exc:
        return _back(request, user, store, settings, catalogue, lang, assignment, next_path, exc.text)
    return _back(request, user, store, settings, catalogue, lang, assignment, next_path)


@router.post("/instructor/schedule")
async def set_schedule(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                       catalogue: CatalogueDep, lang: PageLang, _: None = Guard):
    """Change the assignment's schedule from the form, only what the form changed (a field sent
    back as shown keeps its stored time exactly); ``action=remove``: remove it. At once."""
    form = {k: v for k, v in (await request.form()).items() if isinstance(v, str)}
    name = known_assignment(catalogue, form.get("assignment", ""))
    reason = form.get("reason", "")
    if form.get("action") == "remove":
        return _change(request, user, store, settings, catalogue, lang, name, "",
                       lambda term, by: changes.clear_schedule(term, name, by, reason))
    values = iv.schedule_changes(form, store.schedule(name), settings.timezone)
    return _change(request, user, store, settings, catalogue, lang, name, "",
                   lambda term, by: changes.set_schedule(term, name, by, reason, **values))


@router.post("/instructor/extensions")
def grant_extension(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                    catalogue: CatalogueDep, lang: PageLang, assignment: str = Form(...), student_id: str = Form(""),
                    due: str = Form(""), close: str = Form(""), reason: str = Form(""), next: str = Form(""),
                    _: None = Guard):
    """Give one student their own due time (and close) for the assignment."""
    name = known_assignment(catalogue, assignment)
    return _change(request, user, store, settings, catalogue, lang, name, next,
                   lambda term, by: changes.grant_extension(term, student_id, name, due, close, by, reason))


@router.post("/instructor/extensions/revoke")
def revoke_extension(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                     catalogue: CatalogueDep, lang: PageLang, assignment: str = Form(...), student_id: str = Form(...),
                     reason: str = Form(""), next: str = Form(""), _: None = Guard):
    """Take a student's extension away: the class's schedule applies to them again."""
    name = known_assignment(catalogue, assignment)
    return _change(request, user, store, settings, catalogue, lang, name, next,
                   lambda term, by: changes.revoke_extension(term, student_id, name, by, reason))


@router.post("/instructor/overrides")
def set_override(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                 catalogue: CatalogueDep, lang: PageLang, assignment: str = Form(...), student_id: str = Form(""),
                 score: str = Form(""), reason: str = Form(""), next: str = Form(""), _: None = Guard):
    """Set a student's final score for the assignment, with a reason (required); it holds
    through later uploads and regrades until it is cleared."""
    name = known_assignment(catalogue, assignment)
    return _change(request, user, store, settings, catalogue, lang, name, next,
                   lambda term, by: changes.set_override(term, student_id, name, score, reason, by))


@router.post("/instructor/overrides/clear")
def clear_override(request: Request, user: InstructorUser, store: StoreDep, settings: SettingsDep,
                   catalogue: CatalogueDep, lang: PageLang, assignment: str = Form(...), student_id: str = Form(...),
                   reason: str = Form(""), next: str = Form(""), _: None = Guard):
    """Clear a student's override (a reason is required here too): the counting submission's
    final score is their grade again."""
    name = known_assignment(catalogue, assignment)
    return _change(request, user, store, settings, catalogue, lang, name, next,
                   lambda term, by: changes.clear_override(term, student_id, name, reason, by))


@router.post("/instructor/submissions/{sid}/regrade")
def regrade(sid: str, request: Request, user: InstructorUser, store: StoreDep, service: ServiceDep,
            settings: SettingsDep, catalogue: CatalogueDep, lang: PageLang, next: str = Form(""), _: None = Guard):
    """Grade one submission again, as the API's regrade does (refused, the stored result kept,
    while the assignment's spec does not load); then its page, which shows it being graded."""
    sub = owned(store, sid, user)
    try:
        loadable_spec(catalogue, sub.assignment)
    except HTTPException:
        return _back(request, user, store, settings, catalogue, lang, sub.assignment, next,
                     Text(N_("%(name)s does not load: nothing was regraded"), {"name": sub.assignment}))
    service.regrade(sid)
    return RedirectResponse(_local_path(next) if next else f"/s/{sid}", status_code=303)


@router.post("/instructor/regrade")
def regrade_assignment(request: Request, user: InstructorUser, store: StoreDep, service: ServiceDep,
                       settings: SettingsDep, catalogue: CatalogueDep, lang: PageLang, assignment: str = Form(...),
                       confirm: str = Form(""), _: None = Guard):
    """Grade every finished submission of the assignment again (the API's class regrade; the
    service notes it, and who asked, in the audit log), in two steps: the first asks, saying how
    many submissions it will grade again; only the second (``confirm=yes``) does it."""
    name = known_assignment(catalogue, assignment)
    if confirm != "yes":
        count = sum(s.state == "done" for s in store.for_assignment(name))
        return templates.TemplateResponse(request, "instructor_confirm.html", {"user": user, "current": name, "count": count})
    try:
        loadable_spec(catalogue, name)
    except HTTPException:
        return _back(request, user, store, settings, catalogue, lang, name, "",
                     Text(N_("%(name)s does not load: nothing was regraded"), {"name": name}))
    service.regrade_assignment(name, who(user))  # which also writes the audit entry
    return _back(request, user, store, settings, catalogue, lang, name, "")
