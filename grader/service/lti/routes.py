"""The LTI 1.3 endpoints (docs/LTI.md).

``GET|POST /lti/login``   OIDC login initiation: the LMS names itself and the user; the tool sets its
                          state and launch-session cookies and sends the browser to the LMS's
                          authentication URL with a fresh nonce
``POST /lti/launch``      the LMS's ``id_token`` form post: validated (launch.py), then a resource
                          link opens the assignment's page signed in, a deep-linking request
                          shows the instructor the assignments to pick from
``GET /lti/enter``        the launch page's next hop: turns a one-time entry code into a page session
``POST /lti/deep-link``   the instructor's pick, signed back to the LMS as a deep-linking response
``GET /lti/jwks.json``    the tool's public key (the LMS checks the tool's token requests with it)

Sessions. The launch arrives as a cross-site POST, which carries only the LTI cookies
(``SameSite=None; Secure``). The page session stays what it is for a token log-in: an HttpOnly,
``SameSite=Strict`` cookie. A response to a cross-site request may set it, but the browser would not
send it on a redirect that follows; so the launch answers with a page of this site that moves
on (a meta refresh: a same-site navigation) to ``/lti/enter?code=…``, which sets the cookie
and redirects to the assignment. The code is random, single-use, valid 5 minutes and only its
hash is stored; it is not the student's token (a launched student never sees one). It is bound to
the launch's browser: the launch page sets a random cookie (``SameSite=None``, path ``/lti/``)
whose hash is stored with the code, and ``/lti/enter`` refuses a code that comes without it (a
code from the attacker's own launch, sent in a link, would otherwise sign the victim in as them).

Frames. Moodle's tools should launch in a new window (docs/LTI.md). Inside an LMS's iframe the
tool is a third party: browsers that block third-party cookies keep none of its cookies, and no
SameSite=Strict cookie is sent there at all. A login that arrives in a frame probes with a cookie
(a redirect to itself); without it, the frame offers the same login in a new window. A launch
that does arrive in a frame offers the one-time code's page in a new window.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import secrets
from typing import Annotated
from urllib.parse import parse_qs, urlencode, urlsplit

import anyio
from fastapi import APIRouter, Depends, Form, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pylti1p3.deep_link import DeepLink
from pylti1p3.deep_link_resource import DeepLinkResource
from pylti1p3.exception import OIDCException
from pylti1p3.lineitem import LineItem
from pylti1p3.roles import TeacherRole, TeachingAssistantRole

from grader.i18n import N_
from grader.service.catalogue import Catalogue
from grader.service.deps import (
    COOKIE,
    CatalogueDep,
    InstructorUser,
    SettingsDep,
    StoreDep,
)
from grader.service.lti.adapters import GraderOIDCLogin, LtiCookies, lti_parts
from grader.service.lti.launch import (
    GraderMessageLaunch,
    LaunchRefused,
    claim,
    http_session,
)
from grader.service.lti.scores import ags_url_refusal, line_item_tag
from grader.service.lti.tool import LtiTool
from grader.service.pages import _secure, same_origin, templates
from grader.service.store import DiskFull, is_disk_full

log = logging.getLogger("grader.service.lti")
router = APIRouter(include_in_schema=False)

ENTRY_TTL_S = 300  # the launch page's one-time code
ENTRY_COOKIE = "lti1p3-entry-"  # and its binding to the launch's browser (only its hash is stored)
DEEP_LINK_TTL_S = 1800  # an instructor has half an hour to pick an assignment
# same-origin: a one-time code in a URL never travels to another site in a Referer (and "no-referrer"
# would make our own forms post with Origin: null, which the CSRF guard refuses)
NO_STORE = {"Cache-Control": "no-store", "Referrer-Policy": "same-origin"}


def get_lti(request: Request) -> LtiTool:
    tool = getattr(request.app.state, "lti", None)
    if tool is None:  # an app whose lifespan did not run (in-process tests)
        tool = request.app.state.lti = LtiTool(request.app.state.settings, request.app.state.store)
    return tool


LtiDep = Annotated[LtiTool, Depends(get_lti)]


def _hash(code: str) -> str:
    return hashlib.sha256(code.encode()).hexdigest()


# What each refusal means for the student who sees it, in the page's language (the detail after it
# is the check's own words, often a library's, for whoever they report it to: it stays as it is).
MEANING = {
    "login": N_("The course's login request was incomplete."),
    "state": N_("This launch was not started in this browser, or its start has expired. Open the activity from your course again."),
    "format": N_("The course sent a launch the grader cannot read."),
    "nonce": N_("This launch was used already. Open the activity from your course again."),
    "issuer": N_("Your course's site is not registered with this grader."),
    "audience": N_("The launch was meant for another tool."),
    "claims": N_("The course sent a launch whose information is not in the form LTI prescribes."),
    "deployment": N_("This course's installation of the tool is not registered with this grader."),
    "message": N_("The course sent a kind of launch the grader does not accept."),
    "signature": N_("The launch's signature does not verify: it may not come from your course's site."),
    "exp": N_("The launch expired before it arrived. Open the activity from your course again."),
    "iat": N_("The launch's time is not valid: the clocks of the course's site and the grader may differ."),
    "role": N_("Your role in the course does not allow this."),
    "assignment": N_("The activity names an assignment this grader does not have."),
    "browser": N_("This launch link belongs to the browser that opened the activity: open the activity there, or from your course again here."),
    "deep-link": N_("This choice has expired or was used already. Start again from the course."),
    "entry": N_("This launch link was used already or has expired. Open the activity from your course again."),
    "disk": DiskFull().message,  # the uploads' own message (store.DISK_FULL), as they answer a full disk: 507
}


def refused(request: Request, check: str, detail: str, status_code: int) -> HTMLResponse:
    return templates.TemplateResponse(request, "lti_refused.html",
                                      {"user": None, "check": check, "detail": detail, "meaning": MEANING.get(check)},
                                      status_code=status_code, headers=NO_STORE)


def disk_full(request: Request, exc: BaseException) -> HTMLResponse:
    """The LTI page for a write the full data directory refused: 507 with the uploads' message
    (:class:`grader.service.store.DiskFull`; the refused transaction left nothing half done)."""
    log.error("LTI %s refused: the data directory is full (%s)", request.url.path, exc)
    return refused(request, "disk", f"the data directory could not be written: {exc}", 507)


def _is_instructor(body: dict) -> bool:
    """Course staff in the launch's context (deep linking needs it). Not an instructor of this
    grader: see :func:`_grader_instructor`."""
    return TeacherRole(body).check() or TeachingAssistantRole(body).check()


def _grader_instructor(store, body: dict) -> bool:
    """An LTI launch makes its user an instructor of this grader (every course's submissions) only
    when they launch as an Instructor (not a TeachingAssistant) and the operator allowed exactly
    this LMS user (``grader lti allow-instructor``): an LMS lets anyone teach a course of their own."""
    return TeacherRole(body).check() and store.lti_instructor_allowed(body["iss"], str(body["sub"]))


# --- login initiation ------------------------------------------------------------------------------

PROBE = "lti1p3-probe"  # a cookie that tells whether this browser keeps the tool's cookies inside a frame


def _in_frame(request: Request) -> bool:
    return request.headers.get("sec-fetch-dest") in ("iframe", "frame")


@router.api_route("/lti/login", methods=["GET", "POST"])
async def lti_login(request: Request, tool: LtiDep):
    params = dict(request.query_params)
    if request.method == "POST":
        params.update({k: v for k, v in (await request.form()).items() if isinstance(v, str)})
    if _in_frame(request) and not params.get("lti1p3_new_window"):
        # Inside the LMS's frame the tool is a third party, and many browsers keep no cookie of
        # a third party at all: then no launch can pass its state check. A redirect to itself
        # with a probe cookie tells (no JavaScript); without cookies, the frame offers the same
        # login in a new window, where the tool is first party.
        login = {k: v for k, v in params.items() if k != "lti1p3_probe"}
        if not params.get("lti1p3_probe"):
            probe = RedirectResponse(f"/lti/login?{urlencode({**login, 'lti1p3_probe': '1'})}", status_code=302)
            probe.set_cookie(PROBE, "1", max_age=60, path="/lti/", secure=True, httponly=True, samesite="none")
            return probe
        if PROBE not in request.cookies:
            return templates.TemplateResponse(request, "lti_new_window.html", {
                "user": None, "href": f"/lti/login?{urlencode({**login, 'lti1p3_new_window': '1'})}"}, headers=NO_STORE)
        params = login

    def start() -> Response:
        req, cookies, session, storage = lti_parts(request, params, tool.store)
        login = GraderOIDCLogin(req, tool.conf(), session, cookies, launch_data_storage=storage)
        return login.redirect(tool.url(request, "/lti/launch"))

    try:
        return await anyio.to_thread.run_sync(start)
    except OIDCException as exc:
        text = str(exc)
        if "registration" in text:
            detail = (f"no registered platform has issuer {params.get('iss')!r} and client id "
                      f"{params.get('client_id')!r} (grader lti add-platform)")
            log.warning("LTI login refused: %s", detail)
            return refused(request, "issuer", detail, 403)
        return refused(request, "login", f"the login request is incomplete: {text}", 400)
    except Exception as exc:  # the nonce and state could not be stored
        if not is_disk_full(exc):
            raise
        return disk_full(request, exc)


# --- launch ----------------------------------------------------------------------------------------

@router.post("/lti/launch")
async def lti_launch(request: Request, tool: LtiDep, settings: SettingsDep, catalogue: CatalogueDep):
    params = {k: v for k, v in (await request.form()).items() if isinstance(v, str)}

    def run() -> Response:
        req, cookies, session, storage = lti_parts(request, params, tool.store)
        launch = GraderMessageLaunch(req, tool.conf(), session, cookies, storage, tool.store, tool.jwks, http_session())
        launch.validate()
        body = dict(launch.get_launch_data())
        if launch.is_deep_link_launch():
            return _deep_link_start(request, tool, catalogue, launch, body)
        return _resource_launch(request, tool, catalogue, settings.default_assignment, cookies, launch.state(), body)

    try:
        return await anyio.to_thread.run_sync(run)
    except LaunchRefused as exc:
        log.warning("LTI launch refused (%s): %s", exc.check, exc.detail)
        return refused(request, exc.check, exc.detail, exc.status_code)
    except Exception as exc:  # the used nonce, the account, the link or the entry code could not be stored
        if not is_disk_full(exc):
            raise
        return disk_full(request, exc)


def _assignment_of(body: dict, default: str) -> str:
    """The activity's assignment: its custom parameter ``assignment`` (set by deep linking, or by
    hand in the LMS), else ``?assignment=`` on the target link, else the default one."""
    custom = claim(body, "custom") or {}
    if isinstance(custom, dict) and custom.get("assignment"):
        return str(custom["assignment"])
    target = claim(body, "target_link_uri") or ""
    named = parse_qs(urlsplit(target).query).get("assignment")
    return named[0] if named else default


def _resource_launch(request: Request, tool: LtiTool, catalogue: Catalogue, default: str, cookies: LtiCookies,
                     state: str, body: dict) -> Response:
    store = tool.store
    assignment = _assignment_of(body, default)
    if assignment not in catalogue:
        return refused(request, "assignment", f"the activity names the assignment {assignment!r}, which this grader "
                                              f"does not have (its custom parameter assignment=…)", 404)
    iss, sub = body["iss"], str(body["sub"])
    instructor = _grader_instructor(store, body)
    staff = _is_instructor(body)  # course staff: no score of theirs goes to the gradebook
    lis = claim(body, "lis") or {}
    ext = claim(body, "ext") or {}
    hint = str((lis.get("person_sourcedid") if isinstance(lis, dict) else "")
               or (ext.get("user_username") if isinstance(ext, dict) else "") or body.get("preferred_username") or "")
    name = str(body.get("name") or " ".join(x for x in (body.get("given_name"), body.get("family_name")) if x))
    user = store.lti_upsert_user(iss, sub, hint=hint, name=name, email=str(body.get("email") or ""),
                                 role="instructor" if instructor else "student")
    ags = claim(body, "endpoint") or {}
    scopes = ags.get("scope", []) if isinstance(ags, dict) else []
    client_id = body["aud"][0] if isinstance(body["aud"], list) else body["aud"]
    lineitem, lineitems = (str(ags.get("lineitem") or ""), str(ags.get("lineitems") or "")) if isinstance(ags, dict) \
        else ("", "")
    refusal = None
    if not staff and "https://purl.imsglobal.org/spec/lti-ags/scope/score" in scopes:
        reg = tool.conf().find_registration_by_params(iss, client_id)
        for url in (lineitem, lineitems):  # the platform's access token goes only to the platform's host
            refusal = refusal or (url and ags_url_refusal(url, (reg.get_auth_token_url() or "") if reg else "", iss))
        if refusal:
            log.warning("LTI launch of %s for %s: its scores are not sent to the LMS: %s", user.student_id,
                        assignment, refusal)
    if not staff and not refusal and "https://purl.imsglobal.org/spec/lti-ags/scope/score" in scopes:
        context = claim(body, "context") or {}
        link = store.lti_upsert_link(
            user, assignment, iss=iss, client_id=client_id,
            deployment_id=claim(body, "deployment_id"), sub=sub, resource_link_id=str(claim(body, "resource_link")["id"]),
            context_title=str(context.get("title") or context.get("label") or "") if isinstance(context, dict) else "",
            lineitem=lineitem, lineitems=lineitems, scopes=" ".join(scopes))
        try:
            if tool.poster.queue_link(link):  # a score from before this launch (a token upload, another course)
                tool.poster.wake()
        except Exception:
            log.exception("could not queue the current score of %s for %s", user.student_id, assignment)
    code, binding = secrets.token_urlsafe(32), secrets.token_urlsafe(32)
    target = (f"/instructor?assignment={assignment}" if instructor else f"/?{urlencode({'assignment': assignment})}")
    # the account by its id: its student id may change before the code is used (a roster import moves
    # a launched account off a roster student's id), and the code must sign in this account, no other
    store.kv_put("entry:" + _hash(code), json.dumps({"user_id": user.id, "student_id": user.student_id,
                                                     "target": target, "binding": _hash(binding)}), ENTRY_TTL_S)
    cookies.delete_cookie(state)  # the state cookie has done its job
    presentation = claim(body, "launch_presentation") or {}
    in_frame = request.headers.get("sec-fetch-dest") in ("iframe", "frame") or \
        (isinstance(presentation, dict) and presentation.get("document_target") in ("iframe", "frame"))
    page = templates.TemplateResponse(request, "lti_enter.html", {
        "user": None, "enter": f"/lti/enter?code={code}", "in_frame": in_frame, "name": user.name or user.student_id,
        "assignment": assignment}, headers=NO_STORE)
    # the code works only in the browser that made this launch (no login CSRF: a code of the
    # attacker's own launch, sent in a link, signs no one else in)
    page.set_cookie(_entry_cookie(code), binding, max_age=ENTRY_TTL_S, path="/lti/", secure=True, httponly=True,
                    samesite="none")
    return cookies.apply(page)


def _entry_cookie(code: str) -> str:
    return ENTRY_COOKIE + _hash(code)[:16]  # one per code: two launches in one browser keep both


@router.get("/lti/enter")
def lti_enter(request: Request, store: StoreDep, settings: SettingsDep, code: str = ""):
    """The launch page's one-time code: a page session, then the assignment's page."""
    try:
        return _enter(request, store, settings, code)
    except Exception as exc:  # the code could not be taken, or the session stored
        if not is_disk_full(exc):
            raise
        return disk_full(request, exc)


def _enter(request: Request, store, settings, code: str) -> Response:
    raw = store.kv_pop("entry:" + _hash(code)) if code else None  # consumed, whatever follows
    entry = json.loads(raw) if raw else {}
    user = store.user_by_id(entry["user_id"]) if isinstance(entry.get("user_id"), int) else None
    if user is None:
        return refused(request, "entry", "this launch link was used already or is older than 5 minutes: open the "
                                         "activity in your course again", 401)
    binding = request.cookies.get(_entry_cookie(code), "")
    if not binding or not hmac.compare_digest(_hash(binding), str(entry.get("binding", ""))):
        log.warning("LTI entry refused: the code of %s came without its launch's browser cookie", user.student_id)
        resp = refused(request, "browser", "this launch link belongs to the browser that opened the activity: open "
                                           "the activity from your course in this browser", 403)
        resp.delete_cookie(_entry_cookie(code), path="/lti/", secure=True, httponly=True, samesite="none")
        return resp
    old = request.cookies.get(COOKIE)
    if old:
        store.delete_session(old)
    ttl = settings.session_days * 24 * 3600
    resp = RedirectResponse(entry["target"], status_code=303, headers=NO_STORE)
    resp.delete_cookie(_entry_cookie(code), path="/lti/", secure=True, httponly=True, samesite="none")
    resp.set_cookie(COOKIE, store.create_session(user, ttl), httponly=True, samesite="strict", secure=_secure(request),
                    max_age=int(ttl), path="/")
    return resp


# --- deep linking ----------------------------------------------------------------------------------

def _assignments(catalogue: Catalogue) -> list[dict]:
    return [{"name": a.loaded_as, "title": a.spec.assignment.title, "max_score": a.spec.assignment.max_score}
            for a in catalogue.loaded()]


def _deep_link_start(request: Request, tool: LtiTool, catalogue: Catalogue, launch: GraderMessageLaunch,
                     body: dict) -> Response:
    if not _is_instructor(body):
        raise LaunchRefused("role", "choosing an assignment for an activity needs an Instructor or TeachingAssistant "
                                    "role in the course")
    settings = claim(body, "deep_linking_settings") or {}
    pick = secrets.token_urlsafe(24)
    aud = body["aud"][0] if isinstance(body["aud"], list) else body["aud"]
    tool.store.kv_put("deeplink:" + _hash(pick), json.dumps({"iss": body["iss"], "client_id": aud,
                                                              "deployment_id": claim(body, "deployment_id"),
                                                              "settings": settings}), DEEP_LINK_TTL_S)
    return templates.TemplateResponse(request, "lti_deep_link.html", {
        "user": None, "pick": pick, "assignments": _assignments(catalogue), "title": settings.get("title") or ""},
        headers=NO_STORE)


@router.post("/lti/deep-link")
def lti_deep_link(request: Request, tool: LtiDep, catalogue: CatalogueDep, pick: str = Form(...),
                  assignment: str = Form(...), _: None = Depends(same_origin)):
    raw = tool.store.kv_pop("deeplink:" + _hash(pick))  # single use: consumed, whatever follows
    if raw is None:
        return refused(request, "deep-link", "this choice was used already or is older than 30 minutes: start again "
                                             "from the course", 401)
    data = json.loads(raw)
    chosen = next((a for a in _assignments(catalogue) if a["name"] == assignment), None)
    if chosen is None:
        return refused(request, "assignment", f"no assignment {assignment!r}", 404)
    reg = tool.conf().find_registration_by_params(data["iss"], data["client_id"])
    return_url = str(data["settings"].get("deep_link_return_url") or "")
    if reg is None or not return_url.startswith(("https://", "http://")):
        return refused(request, "deep-link", "the platform is no longer registered, or sent no return URL", 403)
    item = (LineItem().set_score_maximum(chosen["max_score"]).set_label(chosen["title"])
            .set_resource_id(chosen["name"]).set_tag(line_item_tag(chosen["name"])))
    resource = (DeepLinkResource().set_url(tool.url(request, "/lti/launch")).set_title(chosen["title"])
                .set_custom_params({"assignment": chosen["name"]}).set_lineitem(item).set_target("window"))
    jwt_val = DeepLink(reg, data["deployment_id"], data["settings"]).get_response_jwt([resource])
    return templates.TemplateResponse(request, "lti_deep_link_return.html", {
        "user": None, "return_url": return_url, "jwt": jwt_val, "chosen": chosen}, headers=NO_STORE)


@router.get("/lti/jwks.json")
def lti_jwks(tool: LtiDep):
    return JSONResponse(tool.conf().get_jwks(), headers={"Cache-Control": "max-age=300"})


# --- the instructor page's LTI forms ---------------------------------------------------------------

def _back(assignment: str) -> RedirectResponse:
    return RedirectResponse(f"/instructor?{urlencode({'assignment': assignment})}", status_code=303)


@router.post("/instructor/lti-policy")
def lti_policy(user: InstructorUser, tool: LtiDep, catalogue: CatalogueDep, assignment: str = Form(...),
               policy: str = Form(...), _: None = Depends(same_origin)):
    """Which score goes to the LMS for an assignment: the latest or the best; the links whose
    counting score changes get it now."""
    if assignment in catalogue and policy in ("latest", "best"):
        tool.store.set_lti_policy(assignment, policy, f"web:{user.student_id}")  # the course's counting rule, audited
        tool.poster.queue_assignment(assignment)
    return _back(assignment)


@router.post("/instructor/lti-retry")
def lti_retry(user: InstructorUser, tool: LtiDep, assignment: str = Form(...), _: None = Depends(same_origin)):
    """Send the assignment's failed score posts again (after the LMS's setup was fixed)."""
    tool.store.lti_retry_failed(assignment)
    tool.poster.wake()
    return _back(assignment)

