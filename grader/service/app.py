"""The FastAPI application: ``create_app(settings)``."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from grader import i18n
from grader.service import pages as web
from grader.service import routes
from grader.service.dispatcher import GradingService
from grader.service.lti import routes as lti_routes
from grader.service.lti.tool import LtiTool
from grader.service.store import DiskFull, Store
from grader.settings import Settings


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = Store(settings.data_dir)
        service = GradingService(settings, store)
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

    app = FastAPI(title="Shader grader", version="1", lifespan=lifespan,
                  description="Grades GLSL fragment shaders against reference renders. Authenticate with "
                              "`Authorization: Bearer TOKEN`.")

    def _language(request: Request) -> str:
        return i18n.request_language(request.headers.get("accept-language"))

    @app.exception_handler(DiskFull)
    async def disk_full(request: Request, exc: DiskFull) -> JSONResponse:
        """An upload the full data directory could not take: 507 Insufficient Storage, not a bare 500."""
        return JSONResponse({"detail": i18n.translate_message(exc.message, _language(request))}, status_code=507)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException):
        """The API's 4xx answers in the caller's language (``Accept-Language``; none: English, as
        before); status codes and headers as FastAPI gives them."""
        if isinstance(exc.detail, str) and request.url.path.startswith("/api/"):
            exc = StarletteHTTPException(exc.status_code, i18n.translate_message(exc.detail, _language(request)),
                                         headers=exc.headers)
        return await http_exception_handler(request, exc)

    app.include_router(routes.probes)
    app.include_router(routes.router)
    app.include_router(web.router)
    app.include_router(lti_routes.router)
    return app
