"""The JSON API under /api/v1."""

from __future__ import annotations

import io
from functools import partial
from typing import Annotated
from zoneinfo import ZoneInfo

import anyio
from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from fastapi.responses import FileResponse, JSONResponse

from grader.course import settings as course_settings
from grader.course.clock import DEFAULT_ZONE, from_epoch
from grader.course.term import Rules, standings
from grader.engine.result import Result
from grader.i18n import N_, Text
from grader.instructor import csvsafe
from grader.service.deps import (
    ApiLang,
    BearerInstructor,
    BearerUser,
    CatalogueDep,
    CurrentUser,
    InstructorUser,
    ServiceDep,
    SettingsDep,
    StoreDep,
)
from grader.service.models import (
    Health,
    Problem,
    RateInfo,
    Ready,
    Regraded,
    SubmissionList,
    SubmissionOut,
)
from grader.service.refusal import Refusal
from grader.service.store import RateLimited, Store
from grader.service.uploads import upload_bytes
from grader.service.views import (
    IMAGE_KINDS,
    check_open,
    check_rate,
    gradable_assignment,
    known_assignment,
    loadable_spec,
    owned,
    rate_info,
    too_many,
    view,
)

router = APIRouter(prefix="/api/v1")
probes = APIRouter()


@router.post("/assignments/{assignment}/submissions", status_code=202, response_model=SubmissionOut,
             responses={200: {"model": SubmissionOut}, 401: {"model": Problem}, 404: {"model": Problem},
                        413: {"model": Problem}, 422: {"model": Problem}, 429: {"model": Problem},
                        503: {"model": Problem, "description": "the assignment's spec does not load; nothing was accepted"},
                        507: {"model": Problem, "description": "the grader's disk is full; nothing was accepted"}})
async def submit(assignment: str, request: Request, user: BearerUser, store: StoreDep, service: ServiceDep,
                 settings: SettingsDep, lang: ApiLang, catalogue: CatalogueDep,
                 wait: Annotated[bool, Query(description="answer with the finished result")] = False):
    """Submit a fragment shader (multipart field `file`, or the raw text as the body)."""
    at = store.clock.now()  # the submission's time: open or closed, late or not, is decided by it alone
    gradable_assignment(catalogue, assignment)
    # the student's term read once for the request: whether it is open now, and the answer's standing
    term = Rules.read(store.course, assignment, user.student_id)
    check_open(store, settings, user, assignment, at, term)  # before the rate check: a closed assignment counts nothing
    info = check_rate(store, settings, user, assignment, lang)
    data, filename = await upload_bytes(request, settings)
    try:
        sub = await anyio.to_thread.run_sync(partial(service.submit, user, assignment, data, filename, at=at))
    except RateLimited as exc:  # the count and the INSERT are one transaction: this is the cap that holds
        raise too_many(exc, lang) from None
    done = False
    if wait:
        done = await service.wait_verdict(sub.id, settings.wait_s)  # holds no thread while it waits
    body = view(store.get(sub.id), user, lang, store, {assignment: term})  # type: ignore[arg-type]
    headers = {"Location": f"/api/v1/submissions/{sub.id}",
               "X-RateLimit-Remaining": str(max(info.remaining - 1, 0) if not user.is_instructor else info.limit)}
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if done else 202, headers=headers)


@router.get("/submissions/{sid}", response_model=SubmissionOut, responses={404: {"model": Problem}})
def get_submission(sid: str, user: CurrentUser, store: StoreDep, lang: ApiLang):
    """A submission's state and, once graded, its result."""
    return view(owned(store, sid, user), user, lang, store)


@router.get("/submissions/{sid}/images/{case}/{kind}", response_class=FileResponse, responses={404: {"model": Problem}})
def get_image(sid: str, case: str, kind: str, user: CurrentUser, store: StoreDep):
    """A visible case's picture: the student's render or the reference as JPEG (quality 92, no
    chroma subsampling), or their difference as a palette PNG."""
    sub = owned(store, sid, user)
    if kind not in IMAGE_KINDS or not sub.result_json:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such image")
    result = Result.model_validate_json(sub.result_json)
    if not any(c.name == case and c.visible for c in result.cases):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such image")  # hidden cases have no pictures
    path = store.image_path(sid, case, kind)
    if not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such image")
    media = "image/png" if path.suffix == ".png" else "image/jpeg"
    return FileResponse(path, media_type=media, headers={"Cache-Control": "private, max-age=3600"})


@router.get("/submissions", response_model=SubmissionList)
def my_submissions(user: CurrentUser, store: StoreDep, lang: ApiLang, assignment: str | None = None):
    """The caller's own submissions, newest first."""
    terms: dict = {}  # each assignment's rules read once for the whole list
    return SubmissionList(submissions=[view(s, user, lang, store, terms) for s in store.for_user(user, assignment)])


@router.get("/assignments")
def assignments(catalogue: CatalogueDep):
    """Installed assignments (those whose spec loads)."""
    return {"assignments": [{"name": a.loaded_as, "title": a.spec.assignment.title, "student_file": a.spec.assignment.student_file,
                             "max_score": a.spec.assignment.max_score} for a in catalogue.loaded()]}


@router.get("/assignments/{assignment}/rate", response_model=RateInfo)
def my_rate(assignment: str, user: CurrentUser, store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep):
    """How many submissions the caller has left this hour."""
    return rate_info(store, settings, user, known_assignment(catalogue, assignment))[0]


@router.get("/assignments/{assignment}/submissions", response_model=SubmissionList)
def class_submissions(assignment: str, user: InstructorUser, store: StoreDep, lang: ApiLang, catalogue: CatalogueDep):
    """Instructor: every submission of an assignment."""
    subs = store.for_assignment(known_assignment(catalogue, assignment))
    terms: dict = {}  # the assignment's rules read once for the whole list
    return SubmissionList(submissions=[view(s, user, lang, store, terms) for s in subs])


GRADES_COLUMNS = ["student_id", "name", "assignment", "score", "max_score", "status", "submitted_at", "submission_id",
                  "final_score", "late_seconds", "penalty_points", "override", "submissions", "best"]


def grades_csv_text(store: Store, assignment: str, max_score: float, zone: str = DEFAULT_ZONE,
                    lang: str | None = None) -> str:
    """One row per student, every roster student included (one with no submission has an empty
    score and its status in words, in ``lang``): the submission that counts under the assignment's rule (the latest
    before close by default; docs/COURSE.md), its raw score, lateness, penalty and final score
    (the instructor's override, where there is one), how many they submitted and their best
    final score. With a BOM so that Excel reads UTF-8 (Japanese names), and every cell
    formula-safe (a roster name like ``=HYPERLINK(...)`` stays text)."""
    buf = io.StringIO()
    buf.write(csvsafe.BOM)
    w = csvsafe.writer(buf)
    w.writerow(GRADES_COLUMNS)
    listed = set()
    for st in standings(store.course, assignment, store.for_assignment(assignment), max_score):
        listed.add(st.student_id)
        s = st.counting or st.latest
        if s is None:  # an override without a submission (an oral exam): the grade, and nothing else
            user = store.user(st.student_id)
            w.writerow([st.student_id, user.name if user else "", assignment, "", f"{max_score:g}", "", "", "",
                        _num(st.final_score), "", "", _num(st.final_score), 0, ""])
            continue
        f = st.finals[s.id]
        counted = st.counting is not None
        w.writerow([s.student_id, s.name, s.assignment, "" if s.score is None else f"{s.score:g}", f"{max_score:g}",
                    s.status or s.state, from_epoch(s.created_at).astimezone(ZoneInfo(zone)).isoformat(timespec="seconds"),
                    s.id,
                    _num(st.final_score), f.late_seconds if counted else "", _num(f.penalty_points if counted else None),
                    _num(st.override.score if st.override else None), len(st.submissions), _num(st.best)])
    for user in store.users("student"):  # the roster's students who submitted nothing
        if user.student_id not in listed:
            w.writerow([user.student_id, user.name, assignment, "", f"{max_score:g}",
                        Text(N_("no submission")).render(lang), "", "", "", "", "", "", 0, ""])
    return buf.getvalue()


def course_language(settings) -> str | None:
    """The language of instructor outputs: GRADER_LANGUAGE, else the course's (None: English)."""
    return settings.language or course_settings.load(settings.data_dir).language


def _num(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


def texture_sets(store: Store, assignment: str) -> dict[tuple[str, str], int]:
    """How many graded submissions of ``assignment`` each texture set graded (kind, set id)."""
    sets: dict[tuple[str, str], int] = {}
    for sub in store.for_assignment(assignment):
        if sub.status != "graded" or not sub.result_json:
            continue
        try:
            r = Result.model_validate_json(sub.result_json)
        except ValueError:  # not a result (nothing to say about its textures)
            continue
        sets[(r.assets, r.textures)] = sets.get((r.assets, r.textures), 0) + 1
    return sets


@router.get("/assignments/{assignment}/grades.csv")
def grades_csv(assignment: str, user: InstructorUser, store: StoreDep, catalogue: CatalogueDep, settings: SettingsDep,
               allow_mixed: Annotated[bool, Query(description="export grades graded with different texture sets")] = False):
    """Instructor: one row per student, the submission that counts, as CSV; 409, saying how many
    of each it found, when the grades come from different texture sets (the course's textures
    were set or changed since some were graded: regrade the class), unless ``allow_mixed``."""
    name = known_assignment(catalogue, assignment)
    sets = texture_sets(store, name)
    if len(sets) > 1 and not allow_mixed:
        found = ", ".join(f"{n} {kind} {ts or '-'}" for (kind, ts), n in sorted(sets.items(), key=lambda kv: -kv[1]))
        raise Refusal(status.HTTP_409_CONFLICT, Text(N_(
            "the grades of %(assignment)s were graded with different texture sets (%(sets)s): grade the class again, "
            "or ask for ?allow_mixed=true"), {"assignment": name, "sets": found}))
    text = grades_csv_text(store, name, catalogue.load(name).spec.assignment.max_score, settings.timezone,
                           course_language(settings))
    return Response(text, media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{assignment}-grades.csv"'})


@router.post("/submissions/{sid}/regrade", status_code=202, response_model=SubmissionOut)
def regrade(sid: str, user: BearerInstructor, store: StoreDep, service: ServiceDep, lang: ApiLang,
            catalogue: CatalogueDep):
    """Instructor: grade a submission again (after a reference or spec change); 422, and the
    stored result kept, if the assignment's spec does not load."""
    loadable_spec(catalogue, owned(store, sid, user).assignment)
    service.regrade(sid)
    return view(store.get(sid), user, lang, store)  # type: ignore[arg-type]


@router.post("/assignments/{assignment}/regrade", status_code=202, response_model=Regraded)
def regrade_assignment(assignment: str, user: BearerInstructor, store: StoreDep, service: ServiceDep,
                       catalogue: CatalogueDep):
    """Instructor: grade every finished submission of an assignment again, e.g. after its spec,
    its references or the grading rule changed (a stored grade keeps the rules it was graded
    under until then; the workers read a spec once, so restart the service, and every Celery
    worker, after editing one). Each is queued as one regrade would be, oldest first, in one
    transaction, and behind every upload (a student submitting meanwhile waits for no class);
    those still queued or being graded are left to their one grading. A launched
    student's score is sent to the LMS once all of their submissions are graded again."""
    name = loadable_spec(catalogue, known_assignment(catalogue, assignment))  # a broken edit is refused, not retried for a class
    requeued = service.regrade_assignment(name, f"api:{user.student_id}")
    return Regraded(assignment=name, requeued=requeued,
                    unfinished=sum(s.state != "done" for s in store.for_assignment(name)) - requeued)


@probes.get("/healthz", response_model=Health)
async def healthz():
    """Liveness: the web process answers. On the event loop, so that it never queues behind the
    thread pool (whatever requests are waiting for verdicts)."""
    return Health(status="ok")


@probes.get("/readyz", response_model=Ready, responses={503: {"model": Ready}})
def readyz(service: ServiceDep):
    """Readiness: grading workers are up, and the data directory can take results (it can be
    written and has GRADER_MIN_FREE_MB free)."""
    started = service.ready.is_set()
    disk = service.disk_problem()
    ready = started and not disk
    body = Ready(ready=ready, workers=service.pool.size if service.pool and started else 0,
                 queued=service.queue_length(), detail=service.error or (disk if started else "workers starting"))
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)
