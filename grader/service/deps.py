"""FastAPI dependencies: settings, store, service, the assignment catalogue, and who is asking.

In the FastAPI full-stack template's style, each dependency has an ``Annotated`` alias that the
routes and pages declare their parameters with (``user: CurrentUser``, ``store: StoreDep``); a
test can swap any of them through ``app.dependency_overrides[get_store]`` and so on.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request, status

from grader import i18n
from grader.service.catalogue import Catalogue
from grader.service.dispatcher import GradingService
from grader.service.store import Store, User
from grader.settings import Settings

COOKIE = "grader_session"  # a page session id (hashed in the sessions table), never the token itself
LANG_COOKIE = "lang"  # the page's language switch ("ja" or "en"); no cookie: Accept-Language decides


def get_settings(request: Request) -> Settings:
    """The :class:`~grader.settings.Settings` the app was created with."""
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_service(request: Request) -> GradingService:
    return request.app.state.service


def get_catalogue(request: Request) -> Catalogue:
    """The installed assignments for this request: one view for the whole request, from the app's
    cache, which loads the specs again only after one of their files changed
    (:class:`grader.service.catalogue.CatalogueCache`)."""
    return request.app.state.catalogue.current()


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
ServiceDep = Annotated[GradingService, Depends(get_service)]
CatalogueDep = Annotated[Catalogue, Depends(get_catalogue)]


def page_language(request: Request) -> str:
    """The pages' language: the switch's ``lang`` cookie, else ``Accept-Language`` (see
    :func:`grader.i18n.request_language`)."""
    return i18n.request_language(request.headers.get("accept-language"), request.cookies.get(LANG_COOKIE))


def api_language(request: Request) -> str:
    """The API's language: ``Accept-Language`` alone (none: English, the CLI's contract)."""
    return i18n.request_language(request.headers.get("accept-language"))


PageLang = Annotated[str, Depends(page_language)]
ApiLang = Annotated[str, Depends(api_language)]


def _token(request: Request) -> str | None:
    """The API's bearer token (Authorization: Bearer TOKEN)."""
    auth = request.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip() or None
    return None


def optional_user(request: Request, store: StoreDep) -> User | None:
    """Who is asking: a bearer token (API clients), else the page's session cookie, which
    logging out revokes on the server."""
    token = _token(request)
    if token:
        return store.user_for_token(token)
    session = request.cookies.get(COOKIE)
    return store.user_for_session(session) if session else None


OptionalUser = Annotated[User | None, Depends(optional_user)]


def _signed_in(user: User | None) -> User:
    """``user``, or 401 asking for a bearer token."""
    if user is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a valid token is required (Authorization: Bearer TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})
    return user


def current_user(user: OptionalUser) -> User:
    return _signed_in(user)


CurrentUser = Annotated[User, Depends(current_user)]


def instructor(user: CurrentUser) -> User:
    if not user.is_instructor:
        # students are not told which instructor endpoints exist
        raise HTTPException(status.HTTP_404_NOT_FOUND, "not found")
    return user


InstructorUser = Annotated[User, Depends(instructor)]


def bearer_user(request: Request, store: StoreDep) -> User:
    """Who is asking, for the API's state-changing routes: a bearer token only. A browser sends the
    page's session cookie with any cross-site form post, and the API has no CSRF check: the pages'
    own forms (``/submit``, the instructor page) have theirs."""
    token = _token(request)
    return _signed_in(store.user_for_token(token) if token else None)


BearerUser = Annotated[User, Depends(bearer_user)]


def bearer_instructor(user: BearerUser) -> User:
    return instructor(user)


BearerInstructor = Annotated[User, Depends(bearer_instructor)]
