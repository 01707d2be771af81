"""FastAPI dependencies: settings, store, service, and who is asking.

In the FastAPI full-stack template's style, each dependency has an ``Annotated`` alias that the
routes and pages declare their parameters with (``user: CurrentUser``, ``store: StoreDep``); a
test can swap any of them through ``app.dependency_overrides[get_store]`` and so on.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request, status

from grader.service.dispatcher import GradingService
from grader.service.store import Store, User
from grader.settings import Settings

COOKIE = "grader_session"  # a page session id (hashed in the sessions table), never the token itself


def get_settings(request: Request) -> Settings:
    """The :class:`~grader.settings.Settings` the app was created with."""
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_service(request: Request) -> GradingService:
    return request.app.state.service


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
ServiceDep = Annotated[GradingService, Depends(get_service)]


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


def current_user(user: OptionalUser) -> User:
    if user is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a valid token is required (Authorization: Bearer TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})
    return user


CurrentUser = Annotated[User, Depends(current_user)]


def instructor(user: CurrentUser) -> User:
    if not user.is_instructor:
        # students are not told which instructor endpoints exist
        raise HTTPException(status.HTTP_404_NOT_FOUND, "not found")
    return user


InstructorUser = Annotated[User, Depends(instructor)]
