"""The launch (the LMS's ``id_token`` form post), validated by pylti1p3 as named checks.

Each check that fails raises :class:`LaunchRefused` with its name; the page says which, and
nothing is created (the user and the link are made only after every check passed):

``state``      the ``state`` parameter matches the browser's state cookie from the login step
               (and that browser sent its launch session cookie at all)
``format``     the id_token is a JWT with the claims a launch needs (exp, iat, iss, aud, sub, nonce)
``nonce``      the nonce was issued by the login step to this browser, and is used once: a
               replayed id_token is refused
``issuer``     ``iss`` is a registered platform
``audience``   ``aud`` (and ``azp``) is the client id registered for that issuer
``signature``  RS256 signature by a key of the platform's JWKS: fetched from its URL, cached for
               an hour, fetched again when the token names a key id (``kid``) the cache lacks
               (at most once a minute per URL: an unknown kid within that fails without a fetch)
``exp``/``iat`` not expired, not issued in the future (60 s of clock skew allowed)
``claims``     every claim the grader reads has its JSON type (a resource_link, context, custom or
               AGS endpoint object, roles a list of strings, a name or email a string, ...): a
               genuine launch with one of another type is refused (400), never half read
``deployment`` the deployment id is one registered for the platform
``message``    a resource-link or deep-linking request with LTI 1.3.0 claims
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable
from typing import Any

import jwt
import requests
from pylti1p3.exception import LtiException
from pylti1p3.message_launch import MessageLaunch

from grader.service.lti.adapters import (
    LtiCookies,
    LtiRequest,
    LtiSession,
    StoreLaunchData,
)
from grader.service.lti.config import ToolConf
from grader.service.store import Store

LEEWAY_S = 60  # clock skew allowed for exp and iat
JWKS_TTL_S = 3600  # a platform's keys are fetched again after this, or at once for an unknown kid
JWKS_REFETCH_S = 60  # ... but an unknown kid fetches them again at most once in this long (per URL)
NONCE_USED_TTL_S = 86400  # a used nonce is remembered this long (longer than any id_token lives)
HTTP_TIMEOUT_S = 10
REQUIRED_CLAIMS = ["exp", "iat", "iss", "aud", "sub", "nonce"]

# the status each check answers with: 401 for a token that does not prove who sent it, 403 for
# one that is genuine but not for this tool (an unregistered issuer, client or deployment), 400 for
# a genuine one that is malformed
STATUS = {"issuer": 403, "audience": 403, "deployment": 403, "role": 403, "claims": 400}

LTI = "https://purl.imsglobal.org/spec/lti/claim/"
TEXT, TEXTS, ID, OBJECT = "a string", "a list of strings", "a string or a number", "an object"
# every claim the grader (or pylti1p3 on its behalf) reads: its JSON type, and the types of the
# members it reads. A null claim or member counts as absent (some platforms send null for "none").
CLAIM_TYPES: dict[str, tuple[str, dict[str, str]]] = {
    "sub": (TEXT, {}), "name": (TEXT, {}), "given_name": (TEXT, {}), "family_name": (TEXT, {}),
    "email": (TEXT, {}), "preferred_username": (TEXT, {}),
    LTI + "message_type": (TEXT, {}), LTI + "version": (TEXT, {}), LTI + "deployment_id": (TEXT, {}),
    LTI + "target_link_uri": (TEXT, {}), LTI + "roles": (TEXTS, {}),
    LTI + "resource_link": (OBJECT, {"id": ID, "title": TEXT, "description": TEXT}),
    LTI + "context": (OBJECT, {"id": ID, "title": TEXT, "label": TEXT, "type": TEXTS}),
    LTI + "custom": (OBJECT, {"assignment": TEXT}),
    LTI + "launch_presentation": (OBJECT, {"document_target": TEXT, "return_url": TEXT, "locale": TEXT}),
    LTI + "lis": (OBJECT, {"person_sourcedid": TEXT}),
    LTI + "ext": (OBJECT, {"user_username": TEXT}),
    "https://purl.imsglobal.org/spec/lti-ags/claim/endpoint": (OBJECT, {"scope": TEXTS, "lineitem": TEXT,
                                                                       "lineitems": TEXT}),
    "https://purl.imsglobal.org/spec/lti-dl/claim/deep_linking_settings": (
        OBJECT, {"deep_link_return_url": TEXT, "title": TEXT, "text": TEXT, "accept_types": TEXTS}),
}


class LaunchRefused(Exception):
    def __init__(self, check: str, detail: str):
        super().__init__(f"{check}: {detail}")
        self.check, self.detail = check, detail
        self.status_code = STATUS.get(check, 401)


class TimeoutSession(requests.Session):
    """requests with a default timeout: a platform that does not answer holds no thread for ever."""

    def request(self, *args, **kwargs):  # type: ignore[override]
        kwargs.setdefault("timeout", HTTP_TIMEOUT_S)
        return super().request(*args, **kwargs)


def http_session(kind: type[TimeoutSession] = TimeoutSession) -> requests.Session:
    s = kind()
    s.headers["User-Agent"] = "glsl-grader-lti"
    return s


class JwksCache:
    """Platforms' public key sets by URL, shared by every launch in the process. A forced fetch
    (an unknown ``kid``) happens at most once per ``refetch_s`` per URL, one at a time: launches
    that wait for it get its keys, and one within the interval gets the cached keys without a fetch."""

    def __init__(self, ttl_s: float = JWKS_TTL_S, refetch_s: float = JWKS_REFETCH_S):
        self.ttl_s = ttl_s
        self.refetch_s = refetch_s
        self._keys: dict[str, tuple[float, Any]] = {}
        self._refetched: dict[str, float] = {}  # when each URL was last fetched for an unknown kid
        self._fetching: dict[str, threading.Lock] = {}  # single flight per URL
        self._lock = threading.Lock()

    def get(self, url: str, fetch: Callable[[str], Any], *, fresh: bool = False) -> tuple[Any, bool]:
        """The key set at ``url`` and whether it was fetched now (``fresh``: fetch again, unless it
        was fetched again less than ``refetch_s`` ago or while this call waited for another's fetch)."""
        asked = time.monotonic()
        with self._lock:
            hit = self._keys.get(url)
            if hit is not None and not fresh and asked - hit[0] < self.ttl_s:
                return hit[1], False
            flight = self._fetching.setdefault(url, threading.Lock())
        with flight:
            with self._lock:
                hit, last = self._keys.get(url), self._refetched.get(url)
            now = time.monotonic()
            if hit is not None and hit[0] >= asked:  # another launch fetched them while this one waited
                return hit[1], False
            if hit is not None and not fresh and now - hit[0] < self.ttl_s:
                return hit[1], False
            if hit is not None and fresh and last is not None and now - last < self.refetch_s:
                return hit[1], False  # fetched again lately: an unknown kid now is not the platform's
            keys = fetch(url)
            if not isinstance(keys, dict) or not isinstance(keys.get("keys"), list):
                raise LtiException(f"the platform's JWKS at {url} is not a key set")
            with self._lock:
                done = time.monotonic()
                self._keys[url] = (done, keys)
                if fresh:
                    self._refetched[url] = done
            return keys, True


def _json_type(value: Any) -> str:
    return {bool: "a boolean", str: "a string", int: "a number", float: "a number", list: "a list",
            dict: "an object"}.get(type(value), type(value).__name__)


def _has_type(value: Any, kind: str) -> bool:
    if kind == TEXT:
        return isinstance(value, str)
    if kind == TEXTS:
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind == ID:
        return isinstance(value, (str, int)) and not isinstance(value, bool)
    return isinstance(value, dict)


def check_claims(body: dict) -> dict:
    """``body`` with its null claims and members dropped, once every claim the grader reads has
    the JSON type of :data:`CLAIM_TYPES` (LtiException naming the first that does not)."""
    body = {k: v for k, v in body.items() if v is not None}
    for name, (kind, members) in CLAIM_TYPES.items():
        if name not in body:
            continue
        value = body[name]
        if not _has_type(value, kind):
            raise LtiException(f"the claim {name!r} is {_json_type(value)}, not {kind}")
        if kind != OBJECT:
            continue
        body[name] = value = {k: v for k, v in value.items() if v is not None}
        for member, member_kind in members.items():
            if member in value and not _has_type(value[member], member_kind):
                raise LtiException(f"the claim {name!r} has {member!r} as {_json_type(value[member])}, "
                                   f"not {member_kind}")
    return body


def _nonce_key(nonce: str) -> str:
    return "nonce-used:" + hashlib.sha256(nonce.encode()).hexdigest()


class GraderMessageLaunch(MessageLaunch):
    """pylti1p3's message launch over our adapters, its checks named, with a stricter JWT decode
    (audience, issuer and the required claims through PyJWT), a JWKS cache that is refreshed on
    an unknown ``kid``, and single-use nonces."""

    def __init__(self, request: LtiRequest, tool_config: ToolConf, session: LtiSession, cookies: LtiCookies,
                 storage: StoreLaunchData, store: Store, jwks: JwksCache, http: requests.Session):
        super().__init__(request, tool_config, session_service=session, cookie_service=cookies,
                         requests_session=http)
        self._storage = storage
        self._store = store
        self._jwks = jwks

    def _get_request_param(self, key: str) -> str:
        return self._request.get_param(key)  # type: ignore[return-value]

    @staticmethod
    def _check(name: str, step: Callable[[], Any]) -> None:
        try:
            step()
        except LaunchRefused:
            raise
        except (LtiException, jwt.InvalidTokenError, requests.RequestException, ValueError, KeyError, TypeError,
                AttributeError) as exc:  # AttributeError: the library reading a claim of another JSON type
            raise LaunchRefused(name, str(exc) or type(exc).__name__) from exc

    def validate(self) -> GraderMessageLaunch:
        if self._restored:
            raise LtiException("Can't validate restored launch")
        self._validated = True  # the library's flag: claims may be read from here on
        try:
            self._check("state", self._validate_browser)
            self._check("state", self.validate_state)
            self._check("format", self.validate_jwt_format)
            self._check("nonce", self.validate_nonce)
            self._check("issuer", self._validate_issuer)
            self._check("audience", self._validate_audience)
            self.validate_jwt_signature()  # raises LaunchRefused with signature, exp, iat, audience, ...
            self._check("claims", self._validate_claims)
            self._check("deployment", self._validate_deployment)
            self._check("message", self.validate_message)
            self._check("nonce", self._use_nonce)
            self.save_launch_data()
        except BaseException:
            self._validated = False
            raise
        return self

    def _validate_browser(self) -> None:
        """The launch session cookie the login step set must come back with the launch."""
        try:
            self.set_launch_data_storage(self._storage)
        except LtiException:
            raise LtiException("the browser did not send the tool's launch cookie (lti1p3-session-id): the login step "
                               "was not made in this browser, it expired, or the browser refused a SameSite=None; "
                               "Secure cookie (the tool must be served over HTTPS)") from None

    def validate_state(self) -> GraderMessageLaunch:
        try:
            super().validate_state()
        except LtiException as exc:
            if "State not found" not in str(exc):
                raise
            raise LtiException("the state parameter does not match this browser's state cookie (a launch this "
                               "browser did not start, or one older than 5 minutes)") from None
        return self

    def validate_nonce(self) -> GraderMessageLaunch:
        nonce = self._get_jwt_body().get("nonce")
        if not nonce or not isinstance(nonce, str):
            raise LtiException('the id_token has no "nonce"' if not nonce else
                               f'the id_token\'s "nonce" is {_json_type(nonce)}, not a string')
        if self._store.kv_get(_nonce_key(nonce)) is not None:
            raise LtiException("this id_token's nonce was used already: a replayed launch")
        if not self._session_service.check_nonce(nonce):
            raise LtiException("the nonce was not issued to this browser by the login step (or it expired)")
        return self

    def _validate_claims(self) -> None:
        self._jwt["body"] = check_claims(self._get_jwt_body())

    def _use_nonce(self) -> None:
        if not self._store.kv_add(_nonce_key(self._get_jwt_body()["nonce"]), "1", NONCE_USED_TTL_S):
            raise LtiException("this id_token's nonce was used already: a replayed launch")

    def _validate_issuer(self) -> None:
        iss = self._get_jwt_body().get("iss")
        if not iss:
            raise LtiException('the id_token has no "iss"')
        if not self._tool_config.knows_issuer(iss):
            raise LtiException(f"{iss!r} is not a registered platform (grader lti add-platform)")

    def _validate_audience(self) -> None:
        body = self._get_jwt_body()
        aud = body.get("aud")
        auds = aud if isinstance(aud, list) else [aud]
        try:
            self.validate_registration()
        except LtiException:
            raise LtiException(f"the id_token is for {aud!r}, not a client id registered for {body.get('iss')!r}") from None
        client_id = self._registration.get_client_id()
        if len(auds) > 1 and body.get("azp") != client_id:
            raise LtiException(f"the id_token has several audiences and its azp {body.get('azp')!r} is not {client_id!r}")
        if "azp" in body and body["azp"] != client_id:
            raise LtiException(f"the id_token's azp {body['azp']!r} is not this tool's client id {client_id!r}")

    def _validate_deployment(self) -> None:
        try:
            self.validate_deployment()
        except LtiException:
            deployment = claim(self._get_jwt_body(), "deployment_id")
            raise LtiException(f"the deployment id {deployment!r} is not registered for {self.get_iss()!r} "
                               "(grader lti add-platform --deployment-id)") from None

    def get_public_key(self) -> tuple[str, str]:
        """The platform key that signed the token: from the cached JWKS, fetched again once when
        the token's ``kid`` is not in it (the platform rotated its keys), at most once a minute."""
        assert self._registration is not None
        url = self._registration.get_key_set_url()
        if not url or not url.startswith(("http://", "https://")):
            raise LtiException(f"the platform's JWKS URL {url!r} is not an http(s) URL")
        keys, fetched = self._jwks.get(url, self.fetch_public_key)
        self._registration.set_key_set(keys)
        try:
            return super().get_public_key()
        except LtiException:
            if fetched:
                raise
        keys, fetched = self._jwks.get(url, self.fetch_public_key, fresh=True)
        self._registration.set_key_set(keys)
        try:
            return super().get_public_key()
        except LtiException as exc:
            if fetched:
                raise
            raise LtiException(f"{exc} (the platform's keys were fetched again less than {JWKS_REFETCH_S} s ago)") \
                from None

    def validate_jwt_signature(self) -> GraderMessageLaunch:
        assert self._registration is not None
        id_token = self._get_id_token()
        try:
            public_key, alg = self.get_public_key()
        except (LtiException, requests.RequestException) as exc:
            raise LaunchRefused("signature", f"no key of the platform's JWKS verifies it: {exc}") from exc
        try:
            jwt.decode(id_token, public_key, algorithms=[alg], audience=self._registration.get_client_id(),
                       issuer=self._registration.get_issuer(), leeway=LEEWAY_S, options={"require": REQUIRED_CLAIMS})
        except jwt.ExpiredSignatureError as exc:
            raise LaunchRefused("exp", f"the id_token expired ({exc})") from exc
        except (jwt.ImmatureSignatureError, jwt.InvalidIssuedAtError) as exc:
            raise LaunchRefused("iat", f"the id_token's issue time is not valid ({exc})") from exc
        except jwt.InvalidAudienceError as exc:
            raise LaunchRefused("audience", str(exc)) from exc
        except jwt.InvalidIssuerError as exc:
            raise LaunchRefused("issuer", str(exc)) from exc
        except jwt.exceptions.InvalidSubjectError as exc:  # a genuine token whose sub is not a string
            raise LaunchRefused("claims", f"the claim 'sub' is not valid ({exc})") from exc
        except jwt.MissingRequiredClaimError as exc:
            raise LaunchRefused(exc.claim if exc.claim in ("exp", "iat") else "format", str(exc)) from exc
        except jwt.InvalidTokenError as exc:  # InvalidSignatureError, DecodeError
            raise LaunchRefused("signature", f"the signature does not verify with the platform's key ({exc})") from exc
        return self

    def state(self) -> str:
        return self._get_request_param("state") or ""


def claim(body: dict, name: str, default: Any = None) -> Any:
    """An LTI claim by its short name (``roles``, ``custom``, ``resource_link``, ...)."""
    for base in ("https://purl.imsglobal.org/spec/lti/claim/", "https://purl.imsglobal.org/spec/lti-ags/claim/",
                 "https://purl.imsglobal.org/spec/lti-dl/claim/"):
        if base + name in body:
            return body[base + name]
    return default
