"""pylti1p3's framework interfaces over Starlette and the store, written once for every LTI endpoint
(the library ships them for Django and Flask only).

``LtiRequest``      a request's parameters (query for GET, form for POST), cookies, scheme
``LtiCookies``      the library's state and session-id cookies: ``SameSite=None; Secure; HttpOnly``
                    on ``/lti/``. The launch is a form POST from the LMS's site, and a browser sends
                    a cross-site POST only cookies marked ``SameSite=None``, which it keeps only
                    when ``Secure``: the tool is served over HTTPS (browsers count http://localhost
                    and http://127.0.0.1 as secure, which the tests use)
``StoreLaunchData`` the library's launch data (issued nonces, state, the launch's claims) in the
                    store's ``lti_kv`` table, keyed by the session-id cookie's value, so a nonce
                    issued to one browser is not valid in another, and a restart loses nothing
``LtiRedirect``     a 302 that carries the cookies set while it was made
``GraderOIDCLogin`` pylti1p3's OIDC login step with those
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from pylti1p3.cookie import CookieService
from pylti1p3.launch_data_storage.base import LaunchDataStorage
from pylti1p3.oidc_login import OIDCLogin
from pylti1p3.redirect import Redirect
from pylti1p3.request import Request as LtiRequestBase
from pylti1p3.session import SessionService
from starlette.requests import Request
from starlette.responses import HTMLResponse, RedirectResponse, Response

from grader.service.store import Store

COOKIE_PATH = "/lti/"
LAUNCH_DATA_TTL_S = 600  # a login's nonce and state are good for 10 minutes; a launch's claims as long


class LtiRequest(LtiRequestBase):
    """A Starlette request as pylti1p3 reads it. ``params`` are the query (GET) or the form (POST),
    read beforehand: the library is synchronous and runs in a worker thread."""

    def __init__(self, request: Request, params: Mapping[str, Any]):
        super().__init__()
        self._request = request
        self._params = {k: v for k, v in params.items() if isinstance(v, str)}

    @property
    def session(self) -> dict:  # the library's session is the store (StoreLaunchData), never this
        return {}

    def is_secure(self) -> bool:
        return self._request.url.scheme == "https"

    def get_param(self, key: str) -> str | None:  # type: ignore[override]
        return self._params.get(key)

    def get_cookie(self, key: str) -> str | None:
        return self._request.cookies.get(key)

    def header(self, name: str) -> str:
        return self._request.headers.get(name, "")


class LtiCookies(CookieService):
    """The library's cookies (``lti1p3-state-…``, ``lti1p3-session-id``), read from the request and
    written onto the response by :meth:`apply`."""

    def __init__(self, request: Request):
        self._request = request
        self._set: dict[str, tuple[str, int | None]] = {}
        self._delete: set[str] = set()

    def _key(self, name: str) -> str:
        return f"{self._cookie_prefix}-{name}"

    def get_cookie(self, name: str) -> str | None:
        return self._request.cookies.get(self._key(name))

    def set_cookie(self, name: str, value: str | int, exp: int | None = 3600) -> None:
        self._set[self._key(name)] = (str(value), exp)

    def delete_cookie(self, name: str) -> None:
        """Drop a cookie the browser holds (a used state cookie)."""
        self._delete.add(self._key(name))

    def apply(self, response: Response) -> Response:
        for key, (value, exp) in self._set.items():
            response.set_cookie(key, value, max_age=exp, path=COOKIE_PATH, secure=True, httponly=True, samesite="none")
        for key in self._delete - self._set.keys():
            response.delete_cookie(key, path=COOKIE_PATH, secure=True, httponly=True, samesite="none")
        return response


class StoreLaunchData(LaunchDataStorage):
    """pylti1p3's launch data in the store, under the browser's ``lti1p3-session-id``."""

    _session_cookie_name = "session-id"

    def __init__(self, store: Store):
        super().__init__()
        self._store = store

    def can_set_keys_expiration(self) -> bool:
        return True

    def get_value(self, key: str) -> Any:
        raw = self._store.kv_get(self._prepare_key(key))
        return None if raw is None else json.loads(raw)

    def set_value(self, key: str, value: Any, exp: int | None = None) -> None:
        self._store.kv_put(self._prepare_key(key), json.dumps(value), exp or LAUNCH_DATA_TTL_S)

    def check_value(self, key: str) -> bool:
        return self._store.kv_get(self._prepare_key(key)) is not None


class LtiSession(SessionService):
    """The library's session service over :class:`StoreLaunchData`."""

    def __init__(self, request: LtiRequest, storage: StoreLaunchData):
        super().__init__(request)
        storage.set_request(request)
        self.set_data_storage(storage)
        self.set_launch_data_lifetime(LAUNCH_DATA_TTL_S)


class LtiRedirect(Redirect):
    def __init__(self, location: str, cookies: LtiCookies):
        super().__init__()
        self._location = location
        self._cookies = cookies

    def do_redirect(self) -> Response:
        return self._cookies.apply(RedirectResponse(self._location, status_code=302))

    def do_js_redirect(self) -> Response:  # our pages use no JavaScript: a plain redirect does it
        return self.do_redirect()

    def set_redirect_url(self, location: str) -> None:
        self._location = location

    def get_redirect_url(self) -> str:
        return self._location


class GraderOIDCLogin(OIDCLogin):
    def get_redirect(self, url: str) -> LtiRedirect:
        return LtiRedirect(url, self._cookie_service)

    def get_response(self, html: str) -> Response:
        return self._cookie_service.apply(HTMLResponse(html))


def lti_parts(request: Request, params: Mapping[str, Any], store: Store) -> tuple[LtiRequest, LtiCookies, LtiSession,
                                                                                   StoreLaunchData]:
    """The adapters for one request: what pylti1p3's OIDCLogin and MessageLaunch are made with."""
    req = LtiRequest(request, params)
    storage = StoreLaunchData(store)
    return req, LtiCookies(request), LtiSession(req, storage), storage
