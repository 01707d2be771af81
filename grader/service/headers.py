"""The response headers every answer of the service gets: framing and caching.

- Outside ``/lti/`` no page may be framed (``X-Frame-Options: DENY`` and CSP
  ``frame-ancestors 'none'``): a signed-in page in another site's frame could be clicked through
  (clickjacking: an upload, a regrade, a log-out).
- ``/lti/`` is framed by the LMS by design (Moodle's *Embed* launch container): there CSP
  ``frame-ancestors`` names this site and the origins of the registered platforms (their issuer,
  login and token URLs), so only an LMS the operator registered may frame it (docs/LTI.md).
- Every answer that is about someone (pages, the API, pictures, CSVs) gets
  ``Cache-Control: no-store``, so a shared computer's browser or a proxy keeps no student's
  grade or render; only what is the same for everyone (the tool's public key, the API's
  description, the probes) may be cached as its route says.

A pure ASGI middleware: it adds headers to the response start and never buffers a body, so
answers that wait for a verdict hold nothing more than before.
"""

from __future__ import annotations

from collections.abc import Callable
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

PUBLIC = ("/lti/jwks.json", "/docs", "/openapi.json", "/healthz", "/readyz")


def origins(urls: list[str]) -> list[str]:
    """``scheme://host[:port]`` of each http(s) URL, once each, in order."""
    out: list[str] = []
    for url in urls:
        parts = urlsplit(url)
        origin = f"{parts.scheme}://{parts.netloc}"
        if parts.scheme in ("http", "https") and parts.netloc and origin not in out:
            out.append(origin)
    return out


def headers_for(path: str, lms_origins: Callable[[], list[str]]) -> list[tuple[bytes, bytes]]:
    """The headers to add to the answer for ``path`` (``lms_origins`` is asked on /lti/ only)."""
    out: list[tuple[bytes, bytes]] = []
    if path.startswith("/lti/"):
        ancestors = " ".join(["'self'", *lms_origins()])
        out.append((b"content-security-policy", f"frame-ancestors {ancestors}".encode()))
    else:
        out += [(b"x-frame-options", b"DENY"), (b"content-security-policy", b"frame-ancestors 'none'")]
    if not path.startswith(PUBLIC):
        out.append((b"cache-control", b"no-store"))
    out.append((b"x-content-type-options", b"nosniff"))
    return out


class SecurityHeaders:
    """Adds :func:`headers_for` to every HTTP answer, replacing a route's own header of the same
    name (a picture's ``private, max-age`` becomes ``no-store``)."""

    def __init__(self, app: ASGIApp, lms_origins: Callable[[], list[str]]):
        self.app, self.lms_origins = app, lms_origins

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = headers_for(scope["path"], self.lms_origins)
        names = {name for name, _ in extra}

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                kept = [(k, v) for k, v in message.get("headers", []) if k.lower() not in names]
                message = {**message, "headers": kept + extra}
            await send(message)

        await self.app(scope, receive, send_with_headers)
