"""The FastAPI application: ``create_app(settings)``."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI, Request, Response
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import JSONResponse, PlainTextResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from grader import i18n
from grader.course.changes import ChangeRefused
from grader.course.clock import clock_for
from grader.sandbox import GradingPool
from grader.service import course_routes, instructor_pages, routes
from grader.service import pages as web
from grader.service.apidocs import add_docs
from grader.service.catalogue import CatalogueCache
from grader.service.dispatcher import GradingService
from grader.service.headers import SecurityHeaders, origins
from grader.service.lti import routes as lti_routes
from grader.service.lti.config import load_platforms
from grader.service.lti.tool import LtiTool
from grader.service.refusal import message_of
from grader.service.store import DiskFull, Store, StoreBusy
from grader.settings import Settings


def create_app(settings: Settings | None = None, pool: GradingPool | None = None) -> FastAPI:
    """The app on ``settings``; ``pool``: a warm pool its dispatcher grades on (the caller closes
    it; in-process tests share one), None: the settings' own, opened at start."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = Store(settings.data_dir, busy_s=settings.db_busy_s)
        store.clock = clock_for(settings.clock_file)  # the course's one clock
        service = GradingService(settings, store, pool, app.state.catalogue)
        lti = LtiTool(settings, store)  # LTI 1.3: launches from an LMS, scores back to its gradebook
        service.finished_hooks.append(lti.poster.submission_finished)
        app.state.settings, app.state.store, app.state.service, app.state.lti = settings, store, service, lti
        service.start()
        lti.start()
        try:
            yield
        finally:
            service.stop()
            lti.stop()
            store.close()

    app = FastAPI(title="Shader grader", version="1", lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Grades GLSL fragment shaders against reference renders. Authenticate with "
                              "`Authorization: Bearer TOKEN`.")
    app.state.catalogue = CatalogueCache()  # here, not in the lifespan: in-process tests run none
    add_docs(app)  # Swagger UI from this site, not a CDN

    def _language(request: Request) -> str:
        return i18n.request_language(request.headers.get("accept-language"))

    @app.exception_handler(DiskFull)
    async def disk_full(request: Request, exc: DiskFull) -> JSONResponse:
        """An upload the full data directory could not take: 507 Insufficient Storage, not a bare 500."""
        return JSONResponse({"detail": i18n.say(exc.message, _language(request))}, status_code=507)

    @app.exception_handler(StoreBusy)
    async def store_busy(request: Request, exc: StoreBusy) -> Response:
        """Another process held the database's write lock past GRADER_DB_BUSY: 503 with
        Retry-After, nothing half-stored, instead of a request that hangs and then 500s."""
        lang = _language(request) if request.url.path.startswith("/api/") else i18n.request_language(
            request.headers.get("accept-language"), request.cookies.get("lang"))
        text = i18n.say(exc.message, lang)
        headers = {"Retry-After": str(exc.retry_after)}
        if request.url.path.startswith("/api/"):
            return JSONResponse({"detail": text}, status_code=503, headers=headers)
        return PlainTextResponse(text, status_code=503, headers=headers)

    @app.exception_handler(ChangeRefused)
    async def change_refused(request: Request, exc: ChangeRefused) -> JSONResponse:
        """A term change the one door refused (grader.course.changes): 422 with the sentence in
        the caller's language, 404 when what was to be removed is not there; nothing written."""
        return JSONResponse({"detail": exc.text.render(_language(request))}, status_code=404 if exc.missing else 422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException):
        """The API's 4xx answers in the caller's language (``Accept-Language``; none: English, as
        before); status codes and headers as FastAPI gives them."""
        if isinstance(exc.detail, str) and request.url.path.startswith("/api/"):
            exc = StarletteHTTPException(exc.status_code, i18n.say(message_of(exc), _language(request)),  # type: ignore[arg-type]
                                         headers=exc.headers)
        return await http_exception_handler(request, exc)

    def lms_origins() -> list[str]:  # read when an /lti/ page is answered: a newly added platform counts at once
        return origins([u for p in load_platforms(settings.data_dir) for u in (p.issuer, p.auth_url, p.token_url)])

    app.add_middleware(SecurityHeaders, lms_origins=lms_origins)
    app.include_router(routes.probes)
    app.include_router(routes.router)
    app.include_router(course_routes.router)
    app.include_router(web.router)
    app.include_router(instructor_pages.router)
    app.include_router(lti_routes.router)
    return app
