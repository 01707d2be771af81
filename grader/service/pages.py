"""Server-rendered pages for students (no JavaScript, nothing from a CDN); the instructor's are in
:mod:`grader.service.instructor_pages`, on the same templates."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from urllib.parse import urlsplit

import anyio
from fastapi import APIRouter, Depends, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.templating import Jinja2Templates
from jinja2 import pass_context
from starlette.exceptions import HTTPException as StarletteHTTPException

from grader import i18n
from grader.course.clock import from_epoch, show
from grader.engine import intake
from grader.engine.result import FLAGS, STATUS_WORDS, Result, flag_text, status_words
from grader.instructor import templating
from grader.instructor.source_view import source_lines
from grader.service import student_page
from grader.service.catalogue import Catalogue
from grader.service.deps import (
    COOKIE,
    LANG_COOKIE,
    CatalogueDep,
    OptionalUser,
    PageLang,
    ServiceDep,
    SettingsDep,
    StoreDep,
    page_language,
)
from grader.service.refusal import message_of
from grader.service.store import DiskFull, RateLimited, Store, StoreBusy, User
from grader.service.uploads import upload_bytes
from grader.service.views import check_open, check_rate, gradable_assignment, owned, rate_info, view
from grader.settings import Settings

router = APIRouter(include_in_schema=False)


def _language(request: Request) -> dict:
    """Every page's ``lang`` (what ``_()`` and ``{% trans %}`` translate into, see
    :func:`grader.i18n.jinja_translations`) and the path the language switch returns to."""
    here = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    return {"lang": page_language(request), "here": here}


# the instructor's templates second: the pieces the feedback files' pages share with the result page
# (the source view, the pictures' CSS: grader/instructor/templates/_source.html, _pictures.css)
templates = Jinja2Templates(directory=[str(Path(__file__).parent / "templates"), str(templating.TEMPLATES)],
                            context_processors=[_language])
templates.env.add_extension("jinja2.ext.i18n")
templates.env.policies["ext.i18n.trimmed"] = True  # {% trans %} blocks' white space collapsed, as Babel extracts them
templates.env.install_gettext_translations(i18n.jinja_translations(), newstyle=True)


@pass_context
def _message(context, text):
    """``{{ text|msg }}``: a message (a :class:`~grader.i18n.Text`, or a constant such as a stored
    detail) in the page's language; the driver's words in it stay as they are."""
    return i18n.say(text, context.get("lang")) if isinstance(text, (str, i18n.Text)) else text


templates.env.filters["msg"] = _message

# Words the pages show for values of the data (statuses, states, severities, texture sets): people's
# words in every language, never the internal names ("compile_error").
# a verdict's words are the one table of the engine's (engine.result.STATUS_WORDS: the gradebook,
# the LTI comment and the report say them too); the page adds a submission's states, severities
# and texture sets
LABELS = {
    **STATUS_WORDS,
    "queued": i18n.N_("waiting to be graded"), "running": i18n.N_("being graded"), "done": i18n.N_("done"),
    "error": i18n.N_("error"), "warning": i18n.N_("warning"), "builtin": i18n.N_("built-in"), "course": i18n.N_("course")}


@pass_context
def _label(context, value):
    """``{{ value|label }}``: a status, state, severity or texture set in the page's language."""
    value = getattr(value, "value", value)
    return i18n.translator(context.get("lang"))(LABELS[value]) if value in LABELS else value


templates.env.filters["label"] = _label


def _assignments(catalogue: Catalogue, lang: str | None = None, only: tuple[str, ...] = ()) -> list[dict]:
    """The installed assignments (``only``: those the course uses, in its order), titled in ``lang``."""
    names = [a.loaded_as for a in catalogue.loaded()]
    if only:
        names = [n for n in only if n in names]
    return [{"name": n, "title": student_page.title_of(catalogue, n, lang)} for n in names]


def _student_assignments(settings: Settings, catalogue: Catalogue, user: User, lang: str | None) -> list[dict]:
    """What the upload form offers: the course's own assignments to a student (every one to an instructor)."""
    return _assignments(catalogue, lang, () if user.is_instructor else settings.course_assignments)


def _home(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue,
          assignment: str | None = None, error: str | None = None, status_code: int = 200) -> HTMLResponse:
    lang = page_language(request)
    offered = _student_assignments(settings, catalogue, user, lang)
    names = [a["name"] for a in offered]
    current = assignment if assignment in names else settings.default_assignment
    current = current if current in names or not names else names[0]
    rate, _ = rate_info(store, settings, user, current)
    spec = student_page.spec_of(catalogue, current)
    max_score = spec.spec.assignment.max_score if spec else 100.0
    return templates.TemplateResponse(request, "home.html", {
        "user": user, "assignments": offered, "current": current, "rate": rate, "error": error,
        "limit": intake.limit_text(settings.max_bytes), "deadline": student_page.deadline(store, settings, user, current),
        "outlook": student_page.outlook(store, settings, user, current, max_score),
        "submissions": student_page.history(store, settings, catalogue, user, lang)}, status_code=status_code)


@router.get("/", response_class=HTMLResponse)
def home(request: Request, user: OptionalUser, store: StoreDep, settings: SettingsDep, catalogue: CatalogueDep,
         assignment: str | None = None):
    if user is None:
        return templates.TemplateResponse(request, "login.html", {"user": None})
    # ?assignment= preselects one (an LMS launch lands here with its activity's assignment)
    return _home(request, user, store, settings, catalogue, assignment if assignment in catalogue else None)


def _origin(url: str) -> tuple[str, str, int] | None:
    """(scheme, host, port) of a URL, default ports filled in; None for "null" or junk."""
    try:
        parts = urlsplit(url.strip())
        port = parts.port or {"http": 80, "https": 443}.get(parts.scheme.lower())
    except ValueError:
        return None
    if not parts.scheme or not parts.hostname or port is None:
        return None
    return parts.scheme.lower(), parts.hostname.lower(), port


def same_origin(request: Request) -> None:
    """CSRF guard for the page's forms. A browser names the page a POST came from in ``Origin``
    (else ``Referer``); it must be this site as the server sees it (scheme, Host, port; behind
    a proxy, the scheme uvicorn takes from X-Forwarded-Proto). Without either header the request
    is not a browser's form (curl, a script) and passes: it carries no victim's cookie. Without
    this, a foreign page could log a student in as the attacker, or submit in their name."""
    for header in ("origin", "referer"):
        claimed = request.headers.get(header)
        if claimed is None:
            continue
        own = str(request.base_url).rstrip("/")
        if _origin(claimed) != _origin(own):
            raise HTTPException(403, f"cross-site form refused: the {header.capitalize()} {claimed!r} is not this "
                                     f"site ({own}); open {own}/ and submit the form there")
        return


def _secure(request: Request) -> bool:
    """Secure cookies over HTTPS (also behind a proxy that uvicorn trusts for X-Forwarded-Proto)."""
    return request.url.scheme == "https"


@router.post("/login")
def login(request: Request, store: StoreDep, settings: SettingsDep, token: str = Form(...),
          _: None = Depends(same_origin)):
    """A valid token opens a page session: the cookie holds a random session id (stored hashed),
    never the token, so logging out can revoke it on the server."""
    user = store.user_for_token(token.strip())
    if user is None:
        return templates.TemplateResponse(request, "login.html", {"user": None, "error": i18n.N_("unknown token")}, status_code=401)
    old = request.cookies.get(COOKIE)
    if old:  # one browser, one session: the one it held before ends
        store.delete_session(old)
    ttl = settings.session_days * 24 * 3600
    resp = RedirectResponse("/", status_code=303)
    resp.set_cookie(COOKIE, store.create_session(user, ttl), httponly=True, samesite="strict", secure=_secure(request),
                    max_age=int(ttl), path="/")
    return resp


@router.post("/logout")
def logout(request: Request, store: StoreDep, _: None = Depends(same_origin)):
    """End the session on the server (a copied cookie stops working) and drop the cookie."""
    session = request.cookies.get(COOKIE)
    if session:
        store.delete_session(session)
    resp = RedirectResponse("/", status_code=303)
    resp.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict", secure=_secure(request))
    return resp


def _refused(request: Request, user: User, store: Store, settings: Settings, catalogue: Catalogue,
             assignment: str | None, detail: str | i18n.Text, status_code: int, retry_after: str | None = None) -> HTMLResponse:
    resp = _home(request, user, store, settings, catalogue, assignment, error=detail, status_code=status_code)
    if retry_after:
        resp.headers["Retry-After"] = retry_after
    return resp


@router.post("/submit")
async def submit_page(request: Request, user: OptionalUser, store: StoreDep, service: ServiceDep,
                      settings: SettingsDep, catalogue: CatalogueDep, _: None = Depends(same_origin)):
    if user is None:
        return RedirectResponse("/", status_code=303)
    at = store.clock.now()  # the submission's time, as the API's: taken when the request begins
    try:
        data, filename = await upload_bytes(request, settings, page=True)
        form = await request.form()
    except StarletteHTTPException as exc:  # also a malformed multipart body (Starlette's 400)
        return _refused(request, user, store, settings, catalogue, None, message_of(exc), exc.status_code)
    assignment = str(form.get("assignment") or settings.default_assignment)
    try:
        check_open(store, settings, user, gradable_assignment(catalogue, assignment), at)
        check_rate(store, settings, user, assignment)
    except HTTPException as exc:
        known = assignment if exc.status_code != 404 else None
        return _refused(request, user, store, settings, catalogue, known, message_of(exc), exc.status_code,
                        (exc.headers or {}).get("Retry-After"))
    try:
        sub = await anyio.to_thread.run_sync(partial(service.submit, user, assignment, data, filename, at=at))
    except RateLimited as exc:  # the cap counted with the INSERT: concurrent uploads cannot pass it
        return _refused(request, user, store, settings, catalogue, assignment, exc.text, 429, str(exc.retry_after))
    except DiskFull as exc:  # nothing was accepted: the student is told so, and to try later
        return _refused(request, user, store, settings, catalogue, assignment, exc.message, 507)
    except StoreBusy as exc:  # another process holds the database: nothing was stored
        return _refused(request, user, store, settings, catalogue, assignment, exc.message, 503, str(exc.retry_after))
    await service.wait_verdict(sub.id, settings.wait_s)  # holds no thread while it waits
    return RedirectResponse(f"/s/{sub.id}", status_code=303)


@router.get("/s/{sid}", response_class=HTMLResponse)
def submission_page(sid: str, request: Request, user: OptionalUser, store: StoreDep, settings: SettingsDep,
                    catalogue: CatalogueDep, lang: PageLang):
    """A submission's result: the score and what it is made of, the pictures, the student's own
    source with each diagnostic on its line, the term (deadline, lateness, what counts) and how
    the grade is worked out (grader/service/student_page.py; docs/PAGES.md)."""
    if user is None:
        return RedirectResponse("/", status_code=303)
    sub = owned(store, sid, user)
    out = view(sub, user, lang)
    result: Result | None = out.result
    done = sub.state == "done" and result is not None
    max_score = result.max_score if result else 100
    graded = result is not None and result.status.value == "graded"
    lines = source_lines(store.read_source(sub.sha256), result.diagnostics) if done and result else []
    # an instructor reading a student's submission is told whose it is (not "yours")
    owner = {"student_id": sub.student_id, "name": sub.name} if sub.user_id != user.id else None
    spec = student_page.spec_of(catalogue, sub.assignment)
    # the headline is the grade that counts here (after the penalty; the override where there is one)
    term = student_page.term_info(store, settings, user, sub, max_score) if done else None
    headline = term["headline"] if term else None
    return templates.TemplateResponse(request, "submission.html", {
        "user": user, "sub": sub, "owner": owner, "r": result, "done": done, "images": out.images,
        "created": show(from_epoch(sub.created_at), settings.timezone),
        "score_text": term["headline_text"] if term else "",
        "score_class": student_page.score_class(headline, max_score, graded or (term or {}).get("override") is not None),
        "flag_text": {name: flag_text(name, lang) for name in FLAGS}, "lines": lines,
        "source_open": bool(result and (result.status.value in ("compile_error", "link_error") or any(ln.diagnostics for ln in lines))),
        "term": term, "title": student_page.title_of(catalogue, sub.assignment, lang),
        "how": student_page.grading_info(spec, result), "case_titles": student_page.case_titles(spec, lang),
        "status_text": status_words(result.status.value, lang) if result else ""})


def _local_path(target: str | None) -> str:
    """``target`` when it is a path on this site (no scheme, no host, no ``//``), else ``/``."""
    if not target or not target.startswith("/") or target.startswith("//") or "\\" in target:
        return "/"
    parts = urlsplit(target)
    return target if not parts.scheme and not parts.netloc else "/"


@router.get("/lang/{code}")
def switch_language(code: str, request: Request, next: str | None = None):
    """The page's language switch (a plain link, no JavaScript): remembers ``code`` in the
    ``lang`` cookie for a year and goes back to the page it came from; ``auto`` forgets it
    (Accept-Language decides again)."""
    resp = RedirectResponse(_local_path(next), status_code=303)
    chosen = i18n.normalize(code)
    if chosen:
        resp.set_cookie(LANG_COOKIE, chosen, max_age=365 * 24 * 3600, path="/", samesite="lax",
                        secure=_secure(request))
    elif code == "auto":
        resp.delete_cookie(LANG_COOKIE, path="/")
    else:
        raise HTTPException(404, "no such language")
    return resp
