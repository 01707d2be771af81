"""``/docs``: the API's Swagger UI served from this site, so that it works offline.

FastAPI's own ``/docs`` page loads Swagger UI's script and styles from a CDN (jsDelivr): on a
campus network without that host, or on a laptop on a train, the page is blank. The same files
ship in the ``fastapi-offline`` package (Swagger UI 5, which reads the OpenAPI 3.1 that FastAPI
writes; swagger-ui-bundle's 4.x does not); they are served under ``/docs/static/`` and the page
(templates/api_docs.html) points at them; the online validator badge, which calls
validator.swagger.io, is off. ReDoc, which FastAPI also loads from a CDN, is not offered."""

from __future__ import annotations

from pathlib import Path

import fastapi_offline
from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

STATIC = "/docs/static"
FILES = Path(fastapi_offline.__file__).parent / "static"  # Swagger UI 5 (OpenAPI 3.1, as FastAPI writes), its CSS
templates = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))


def add_docs(app: FastAPI) -> None:
    """Serve Swagger UI for ``app`` at ``/docs`` from the package's files (``app`` is made with
    ``docs_url=None, redoc_url=None``)."""
    app.mount(STATIC, StaticFiles(directory=FILES), name="swagger-ui")

    @app.get("/docs", include_in_schema=False, response_class=HTMLResponse)
    def docs(request: Request):
        return templates.TemplateResponse(request, "api_docs.html", {
            "title": app.title, "static": STATIC, "openapi_url": app.openapi_url or "/openapi.json"})
