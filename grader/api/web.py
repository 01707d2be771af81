"""Server-rendered pages for students and instructors (no JavaScript, nothing from a CDN)."""

from __future__ import annotations

import time
from pathlib import Path

import anyio
from fastapi import APIRouter, Depends, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.templating import Jinja2Templates

from .. import assignment as assignment_mod
from ..result import FLAG_TEXT, Result
from ..store import Store, Submission, User
from .deps import COOKIE, get_service, get_settings, get_store, optional_user
from .routes import check_rate, known_assignment, owned, rate_info, upload_bytes, view
from .service import GradingService
from .settings import Settings

router = APIRouter(include_in_schema=False)
templates = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))


def _when(ts: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(ts))


def _row(s: Submission) -> dict:
    return {"id": s.id, "assignment": s.assignment, "filename": s.filename, "status": s.status, "state": s.state,
            "created": _when(s.created_at), "student_id": s.student_id, "name": s.name,
            "score_text": "" if s.score is None else f"{s.score:g}"}


def _assignments() -> list[dict]:
    return [{"name": n, "title": assignment_mod.load(n).spec.assignment.title} for n in assignment_mod.available()]


def _home(request: Request, user: User, store: Store, settings: Settings, assignment: str | None = None,
          error: str | None = None, status_code: int = 200) -> HTMLResponse:
    current = assignment or settings.default_assignment
    rate, _ = rate_info(store, settings, user, current)
    return templates.TemplateResponse(request, "home.html", {
        "user": user, "assignments": _assignments(), "current": current, "rate": rate, "error": error,
        "submissions": [_row(s) for s in store.for_user(user)]}, status_code=status_code)


@router.get("/", response_class=HTMLResponse)
def home(request: Request, user: User | None = Depends(optional_user), store: Store = Depends(get_store),
         settings: Settings = Depends(get_settings)):
    if user is None:
        return templates.TemplateResponse(request, "login.html", {"user": None})
    return _home(request, user, store, settings)


@router.post("/login")
def login(request: Request, token: str = Form(...), store: Store = Depends(get_store)):
    user = store.user_for_token(token.strip())
    if user is None:
        return templates.TemplateResponse(request, "login.html", {"user": None, "error": "unknown token"}, status_code=401)
    resp = RedirectResponse("/", status_code=303)
    resp.set_cookie(COOKIE, token.strip(), httponly=True, samesite="strict", max_age=180 * 24 * 3600, path="/")
    return resp


@router.post("/logout")
def logout():
    resp = RedirectResponse("/", status_code=303)
    resp.delete_cookie(COOKIE, path="/")
    return resp


@router.post("/submit")
async def submit_page(request: Request, user: User | None = Depends(optional_user), store: Store = Depends(get_store),
                      service: GradingService = Depends(get_service), settings: Settings = Depends(get_settings)):
    if user is None:
        return RedirectResponse("/", status_code=303)
    try:
        data, filename = await upload_bytes(request, settings)
        form = await request.form()
    except HTTPException as exc:
        return _home(request, user, store, settings, error=exc.detail, status_code=exc.status_code)
    assignment = str(form.get("assignment") or settings.default_assignment)
    try:
        check_rate(store, settings, user, known_assignment(assignment))
    except HTTPException as exc:
        known = assignment if exc.status_code != 404 else None
        return _home(request, user, store, settings, known, error=exc.detail, status_code=exc.status_code)
    sub = await anyio.to_thread.run_sync(service.submit, user, assignment, data, filename)
    await anyio.to_thread.run_sync(service.wait, sub.id, settings.wait_s)
    return RedirectResponse(f"/s/{sub.id}", status_code=303)


@router.get("/s/{sid}", response_class=HTMLResponse)
def submission_page(sid: str, request: Request, user: User | None = Depends(optional_user), store: Store = Depends(get_store)):
    if user is None:
        return RedirectResponse("/", status_code=303)
    sub = owned(store, sid, user)
    out = view(sub, user)
    result: Result | None = out.result
    done = sub.state == "done" and result is not None
    max_score = result.max_score if result else 100
    return templates.TemplateResponse(request, "submission.html", {
        "user": user, "sub": sub, "r": result, "done": done, "images": out.images, "created": _when(sub.created_at),
        "score_text": f"{sub.score:g} / {max_score:g}" if done else "", "flag_text": FLAG_TEXT})


@router.get("/instructor", response_class=HTMLResponse)
def instructor_page(request: Request, assignment: str | None = None, user: User | None = Depends(optional_user),
                    store: Store = Depends(get_store), settings: Settings = Depends(get_settings)):
    if user is None or not user.is_instructor:
        raise HTTPException(404, "not found")
    current = assignment if assignment in assignment_mod.available() else settings.default_assignment
    return templates.TemplateResponse(request, "instructor.html", {
        "user": user, "assignments": _assignments(), "current": current,
        "latest": [_row(s) for s in store.latest_per_student(current)], "total": len(store.for_assignment(current))})
