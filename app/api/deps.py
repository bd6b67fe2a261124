"""Typed dependencies: the request's unit of work, the caller, the runtime's parts."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from app.db import unit_of_work
from app.errors import Forbidden
from app.queue import JobQueue
from app.runtime import Runtime
from app.services import auth
from app.services.auth import Principal
from app.settings import Settings
from models_store import ModelStore


# The dependencies that only read an attribute are ``async``: FastAPI runs a ``def``
# dependency in its thread pool, a thread hop per dependency per request (issue 21: a tus
# PATCH's fixed cost). Those that touch the database stay ``def``.
async def get_runtime(request: Request) -> Runtime:
    runtime: Runtime = request.app.state.runtime
    return runtime


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]


def get_db(runtime: RuntimeDep) -> Iterator[Session]:
    """One unit of work per request: commit when the endpoint returns, roll back on error.

    ``scope="function"`` makes the commit happen before the response is sent, so a client that
    acts on the response sees the data, and jobs are enqueued (after commit) before it returns.
    """
    with unit_of_work(runtime.session_factory) as session:
        yield session


SessionDep = Annotated[Session, Depends(get_db, scope="function")]


async def get_settings(runtime: RuntimeDep) -> Settings:
    return runtime.settings


async def get_queue(runtime: RuntimeDep) -> JobQueue:
    return runtime.queue


async def get_store(runtime: RuntimeDep) -> ModelStore:
    return runtime.store


SettingsDep = Annotated[Settings, Depends(get_settings)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]
StoreDep = Annotated[ModelStore, Depends(get_store)]


def request_token(request: Request) -> str | None:
    header = request.headers.get("authorization")
    if header and header.lower().startswith("bearer "):
        return header[7:].strip()
    return request.headers.get("x-api-key")


def current_principal(request: Request, session: SessionDep, settings: SettingsDep) -> Principal:
    principal = auth.authenticate(session, request_token(request), pepper=settings.secret_key)
    request.state.studio_id = principal.studio_id
    return principal


CurrentPrincipal = Annotated[Principal, Depends(current_principal)]


def current_admin(principal: CurrentPrincipal) -> Principal:
    if not principal.is_admin:
        raise Forbidden("this endpoint is for admin keys")
    return principal


CurrentAdmin = Annotated[Principal, Depends(current_admin)]
