"""Reading an uploaded shader, for the JSON API and the pages alike: the body capped at the
size limit (413), a multipart field, the page's pasted text or a raw body, and the text checks
(422) before anything is stored."""

from __future__ import annotations

from fastapi import HTTPException, Request, status

from grader.engine import intake
from grader.i18n import N_, Text
from grader.service.refusal import Refusal
from grader.settings import Settings

# The two codes by number (RFC 9110 sections 15.5.14 "Content Too Large" and 15.5.21
# "Unprocessable Content"): newer Starlette renamed its constants after RFC 9110 and warns on the
# old names (CI's registry has it), while the Starlette installed here has only the old ones.
TOO_LARGE = 413
UNPROCESSABLE = 422

NOTHING_CHOSEN = N_("nothing to grade: choose your shader file or paste its source, then press Grade it")


async def read_capped(request: Request, cap: int, limit: int | None = None) -> bytes:
    """The request body, refusing (413) anything over ``cap`` bytes without reading it all. The
    refusal names the file's ``limit`` (``cap`` less a form's envelope), the one limit every
    message states; a body that is plainly a binary file (an image picked by mistake) is told
    it is not a shader (422) instead, which is what the student needs to hear."""
    limit = cap if limit is None else limit
    length = request.headers.get("content-length")
    over = Refusal(TOO_LARGE, Text(intake.OVER_LIMIT, {"limit": intake.limit_text(limit)}))
    chunks, n = [], 0
    async for chunk in request.stream():
        n += len(chunk)
        if n > cap or (length and length.isdigit() and int(length) > cap):
            what = intake.binary_kind(b"".join(chunks) + chunk)
            if what is not None:
                raise Refusal(UNPROCESSABLE, intake.not_a_shader(what))
            raise over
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
        request._body = await read_capped(request, (3 * cap if urlencoded else cap) + 16 * 1024, cap)
        form = await request.form()
        upload = form.get(field)
        pasted = form.get("source")
        data = await upload.read() if upload is not None and hasattr(upload, "read") else b""
        name = (getattr(upload, "filename", "") or "") if data else ""
        if not data and isinstance(pasted, str) and pasted.strip():  # the page's paste box
            data, name = pasted.encode("utf-8"), "pasted.frag"
        chosen = getattr(upload, "filename", "") or (isinstance(pasted, str) and pasted.strip())
        if page and not data and not chosen and (upload is not None or pasted is not None):
            raise Refusal(UNPROCESSABLE, Text(NOTHING_CHOSEN))  # not "the file is empty"
        if not data and urlencoded and pasted is None:
            raise HTTPException(UNPROCESSABLE,
                                N_("the form has no 'source' field: paste the shader, or upload the file as "
                                   "multipart/form-data"))
        if not data and upload is None and not urlencoded:
            raise Refusal(UNPROCESSABLE, Text(N_("multipart upload needs a '%(field)s' file field"),
                                              {"field": field}))
    elif page:
        raise Refusal(status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                      Text(N_("the page takes a form (multipart/form-data or application/x-www-form-urlencoded), "
                              "not %(type)s; send raw shader text to the API instead"),
                           {"type": ctype or Text(N_("a body without a Content-Type"))}))
    else:
        data, name = await read_capped(request, cap), ""
    what = intake.binary_kind(data)
    if what is not None:  # an image picked instead of the shader: say so, whatever its size
        raise Refusal(UNPROCESSABLE, intake.not_a_shader(what))
    if len(data) > cap:
        raise Refusal(TOO_LARGE, intake.too_big(len(data), cap))
    try:
        intake.check_text(data)
    except intake.Rejected as why:
        raise Refusal(UNPROCESSABLE, why.text) from None
    return data, name
