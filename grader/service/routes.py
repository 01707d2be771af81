"""The JSON API under /api/v1."""

from __future__ import annotations

import io
import time

import anyio
from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response, status
from fastapi.responses import FileResponse, JSONResponse

from grader.engine import assignment as assignment_mod
from grader.engine import intake
from grader.engine.result import Result
from grader.instructor import csvsafe
from grader.service.deps import (
    current_user,
    get_service,
    get_settings,
    get_store,
    instructor,
)
from grader.service.dispatcher import GradingService
from grader.service.models import (
    Health,
    Problem,
    RateInfo,
    Ready,
    SubmissionList,
    SubmissionOut,
)
from grader.service.settings import Settings
from grader.service.store import RateLimited, Store, Submission, User, retry_after

router = APIRouter(prefix="/api/v1")
probes = APIRouter()
IMAGE_KINDS = ("student", "reference", "diff")


async def read_capped(request: Request, cap: int) -> bytes:
    """The request body, refusing (413) anything over ``cap`` bytes without reading it all."""
    length = request.headers.get("content-length")
    if length and length.isdigit() and int(length) > cap:
        raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE, f"upload is over the {cap:,}-byte limit")
    chunks, n = [], 0
    async for chunk in request.stream():
        n += len(chunk)
        if n > cap:
            raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE, f"upload is over the {cap:,}-byte limit")
        chunks.append(chunk)
    return b"".join(chunks)


async def upload_bytes(request: Request, settings: Settings, field: str = "file", page: bool = False) -> tuple[bytes, str]:
    """The shader from a multipart field ``file`` (or ``source`` text) or a raw body.

    The page (``page``) takes forms only: multipart, or urlencoded with the pasted ``source``
    field (what a browser sends for a form without an enctype); any other body is 415. The API
    reads an urlencoded body as the raw text, as before: `curl --data-binary @x.frag` labels its
    body that way."""
    cap = settings.max_bytes
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    urlencoded = ctype == "application/x-www-form-urlencoded"
    if ctype == "multipart/form-data" or (page and urlencoded):
        # room for the multipart envelope; urlencoding writes a non-ASCII byte as three
        request._body = await read_capped(request, (3 * cap if urlencoded else cap) + 16 * 1024)
        form = await request.form()
        upload = form.get(field)
        pasted = form.get("source")
        data = await upload.read() if upload is not None and hasattr(upload, "read") else b""
        name = (getattr(upload, "filename", "") or "") if data else ""
        if not data and isinstance(pasted, str) and pasted.strip():  # the page's paste box
            data, name = pasted.encode("utf-8"), "pasted.frag"
        if not data and urlencoded and pasted is None:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_ENTITY,
                                "the form has no 'source' field: paste the shader, or upload the file as multipart/form-data")
        if not data and upload is None and not urlencoded:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_ENTITY, f"multipart upload needs a '{field}' file field")
    elif page:
        raise HTTPException(status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                            f"the page takes a form (multipart/form-data or application/x-www-form-urlencoded), "
                            f"not {ctype or 'a body without a Content-Type'}; send raw shader text to the API instead")
    else:
        data, name = await read_capped(request, cap), ""
    if len(data) > cap:
        raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE, f"file is {len(data):,} bytes; the limit is {cap:,}")
    try:
        intake.check_text(data)
    except intake.Rejected as why:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_ENTITY, str(why)) from None
    return data, name


def rate_info(store: Store, settings: Settings, user: User, assignment: str) -> tuple[RateInfo, float]:
    """Remaining submissions in the window (the lower of the per-assignment and the total cap),
    and seconds until the next one is allowed. Informative only: the cap that counts is checked
    with the INSERT (store.create_submission)."""
    now = time.time()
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


def too_many(exc: RateLimited) -> HTTPException:
    return HTTPException(status.HTTP_429_TOO_MANY_REQUESTS, exc.message, headers={"Retry-After": str(exc.retry_after)})


def check_rate(store: Store, settings: Settings, user: User, assignment: str) -> RateInfo:
    """The caller's rate information, or 429 with Retry-After when a student's limit is reached:
    a quick answer before the body is read (the check that holds is the INSERT's)."""
    if not user.is_instructor:
        try:
            store.check_limits(user, assignment, limit=settings.rate_limit, total_limit=settings.rate_limit_total,
                               window_s=settings.rate_window_s)
        except RateLimited as exc:
            raise too_many(exc) from None
    return rate_info(store, settings, user, assignment)[0]


def known_assignment(name: str) -> str:
    if name not in assignment_mod.available():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no assignment {name!r}")
    return name


def view(sub: Submission, user: User) -> SubmissionOut:
    result = None
    images: dict[str, dict[str, str]] = {}
    if sub.result_json:
        full = Result.model_validate_json(sub.result_json)
        result = full if user.is_instructor else full.for_student()
        if full.status.value == "graded":
            images = {c.name: {k: f"/api/v1/submissions/{sub.id}/images/{c.name}/{k}" for k in IMAGE_KINDS}
                      for c in full.cases if c.visible}
    return SubmissionOut(id=sub.id, assignment=sub.assignment, state=sub.state, student_id=sub.student_id,
                         filename=sub.filename, size=sub.size, created_at=sub.created_at, finished_at=sub.finished_at,
                         grade_s=sub.grade_s, status=sub.status, score=sub.score, result=result, images=images,
                         detail=sub.detail if sub.state != "done" else None)


def owned(store: Store, sid: str, user: User) -> Submission:
    sub = store.get(sid)
    if sub is None or (sub.user_id != user.id and not user.is_instructor):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such submission")  # the same answer for "not yours"
    return sub


@router.post("/assignments/{assignment}/submissions", status_code=202, response_model=SubmissionOut,
             responses={200: {"model": SubmissionOut}, 401: {"model": Problem}, 404: {"model": Problem},
                        413: {"model": Problem}, 422: {"model": Problem}, 429: {"model": Problem},
                        507: {"model": Problem, "description": "the grader's disk is full; nothing was accepted"}})
async def submit(assignment: str, request: Request, wait: bool = Query(False, description="answer with the finished result"),
                 user: User = Depends(current_user), store: Store = Depends(get_store),
                 service: GradingService = Depends(get_service), settings: Settings = Depends(get_settings)):
    """Submit a fragment shader (multipart field `file`, or the raw text as the body)."""
    known_assignment(assignment)
    info = check_rate(store, settings, user, assignment)
    data, filename = await upload_bytes(request, settings)
    try:
        sub = await anyio.to_thread.run_sync(service.submit, user, assignment, data, filename)
    except RateLimited as exc:  # the count and the INSERT are one transaction: this is the cap that holds
        raise too_many(exc) from None
    done = False
    if wait:
        done = await service.wait_verdict(sub.id, settings.wait_s)  # holds no thread while it waits
    body = view(store.get(sub.id), user)  # type: ignore[arg-type]
    headers = {"Location": f"/api/v1/submissions/{sub.id}",
               "X-RateLimit-Remaining": str(max(info.remaining - 1, 0) if not user.is_instructor else info.limit)}
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if done else 202, headers=headers)


@router.get("/submissions/{sid}", response_model=SubmissionOut, responses={404: {"model": Problem}})
def get_submission(sid: str, user: User = Depends(current_user), store: Store = Depends(get_store)):
    """A submission's state and, once graded, its result."""
    return view(owned(store, sid, user), user)


@router.get("/submissions/{sid}/images/{case}/{kind}", response_class=FileResponse, responses={404: {"model": Problem}})
def get_image(sid: str, case: str, kind: str, user: User = Depends(current_user), store: Store = Depends(get_store)):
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
def my_submissions(assignment: str | None = None, user: User = Depends(current_user), store: Store = Depends(get_store)):
    """The caller's own submissions, newest first."""
    return SubmissionList(submissions=[view(s, user) for s in store.for_user(user, assignment)])


@router.get("/assignments")
def assignments():
    """Installed assignments."""
    out = []
    for name in assignment_mod.available():
        a = assignment_mod.load(name)
        out.append({"name": name, "title": a.spec.assignment.title, "student_file": a.spec.assignment.student_file,
                    "max_score": a.spec.assignment.max_score})
    return {"assignments": out}


@router.get("/assignments/{assignment}/rate", response_model=RateInfo)
def my_rate(assignment: str, user: User = Depends(current_user), store: Store = Depends(get_store),
            settings: Settings = Depends(get_settings)):
    """How many submissions the caller has left this hour."""
    return rate_info(store, settings, user, known_assignment(assignment))[0]


@router.get("/assignments/{assignment}/submissions", response_model=SubmissionList)
def class_submissions(assignment: str, user: User = Depends(instructor), store: Store = Depends(get_store)):
    """Instructor: every submission of an assignment."""
    return SubmissionList(submissions=[view(s, user) for s in store.for_assignment(known_assignment(assignment))])


def grades_csv_text(store: Store, assignment: str) -> str:
    """Latest submission per student, with a BOM so that Excel reads UTF-8 (Japanese names), and
    every cell formula-safe (a roster name like ``=HYPERLINK(...)`` stays text)."""
    buf = io.StringIO()
    buf.write(csvsafe.BOM)
    w = csvsafe.writer(buf)
    w.writerow(["student_id", "name", "assignment", "score", "max_score", "status", "submitted_at", "submission_id"])
    max_score = assignment_mod.load(assignment).spec.assignment.max_score
    for s in store.latest_per_student(assignment):
        w.writerow([s.student_id, s.name, s.assignment, "" if s.score is None else f"{s.score:g}", f"{max_score:g}",
                    s.status or s.state, time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(s.created_at)), s.id])
    return buf.getvalue()


@router.get("/assignments/{assignment}/grades.csv")
def grades_csv(assignment: str, user: User = Depends(instructor), store: Store = Depends(get_store)):
    """Instructor: latest submission per student as CSV."""
    text = grades_csv_text(store, known_assignment(assignment))
    return Response(text, media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{assignment}-grades.csv"'})


@router.post("/submissions/{sid}/regrade", status_code=202, response_model=SubmissionOut)
def regrade(sid: str, user: User = Depends(instructor), store: Store = Depends(get_store),
            service: GradingService = Depends(get_service)):
    """Instructor: grade a submission again (after a reference or spec change)."""
    owned(store, sid, user)
    service.regrade(sid)
    return view(store.get(sid), user)  # type: ignore[arg-type]


@probes.get("/healthz", response_model=Health)
async def healthz():
    """Liveness: the web process answers. On the event loop, so that it never queues behind the
    thread pool (whatever requests are waiting for verdicts)."""
    return Health(status="ok")


@probes.get("/readyz", response_model=Ready, responses={503: {"model": Ready}})
def readyz(service: GradingService = Depends(get_service)):
    """Readiness: grading workers are up, and the data directory can take results (it can be
    written and has GRADER_MIN_FREE_MB free)."""
    started = service.ready.is_set()
    disk = service.disk_problem()
    ready = started and not disk
    body = Ready(ready=ready, workers=service.pool.size if service.pool and started else 0,
                 queued=service.queue_length(), detail=service.error or (disk if started else "workers starting"))
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)
