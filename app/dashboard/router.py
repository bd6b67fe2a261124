"""The admin dashboard's routes: pages (HTML), live streams (SSE), preview arrays, JSON actions.

Every route needs a dashboard session opened with an admin key (see
:mod:`app.services.dashboard`); every state-changing request must carry the session's CSRF
token in ``X-CSRF-Token`` (or, for the plain forms, a ``csrf_token`` field) and come from this
origin (:func:`_same_origin`). Endpoints stay thin: they parse, call one service function and
render.
"""

from __future__ import annotations

import asyncio
import json
import secrets
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, FastAPI, Form, Query, Request, Response, status
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.deps import QueueDep, RuntimeDep, SessionDep, SettingsDep, StoreDep
from app.dashboard import charts, meshdata
from app.errors import AppError, Forbidden, NotFound, Unauthorized, error_body
from app.repositories.scope import SYSTEM
from app.runtime import Runtime
from app.schemas import (
    AliasChangeRead,
    AliasPromote,
    DiagnosticJobCreate,
    JobRead,
    KeyCreate,
    KeyCreated,
    KeyRead,
    StudioCreate,
    StudioRead,
)
from app.services import auth, jobs
from app.services import dashboard as svc
from app.services.dashboard import DashboardUser, LoginRequired

HERE = Path(__file__).resolve().parent
STATIC = HERE / "static"
SESSION_COOKIE = "cl_session"
LOGIN_CSRF_COOKIE = "cl_login_csrf"
JOB_STATES = ("queued", "running", "succeeded", "failed", "cancelled")
#: A live stream ends after this long; EventSource reconnects by itself.
STREAM_SECONDS = 300.0
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")

templates = Jinja2Templates(directory=str(HERE / "templates"))
templates.env.filters["duration"] = charts.duration
templates.env.globals["charts"] = charts
#: How every page names a key: its public prefix (the secret part is never shown again).
templates.env.filters["key_label"] = lambda key: f"cl_{key.prefix}_…"
router = APIRouter(prefix="/dashboard", tags=["dashboard"])
pages = APIRouter(prefix="/dashboard", include_in_schema=False)


# --- who is calling ------

def _secure(request: Request) -> bool:
    """Secure cookies except on a loopback address (plain-HTTP development and tests)."""
    host = request.url.hostname or ""
    return request.url.scheme == "https" or host not in ("localhost", "127.0.0.1", "::1")


def dashboard_user(request: Request, session: SessionDep, settings: SettingsDep
                   ) -> DashboardUser:
    user = svc.current_user(session, request.cookies.get(SESSION_COOKIE),
                            pepper=settings.secret_key)
    request.state.studio_id = user.principal.studio_id
    return user


UserDep = Annotated[DashboardUser, Depends(dashboard_user)]


def _same_origin(request: Request) -> None:
    """Refuse a state-changing request that a browser says came from another site.

    Browsers that send Fetch Metadata (Chromium, Firefox, Safari 16.4+) say where a request
    came from in ``Sec-Fetch-Site``, which no page can forge: only ``same-origin`` passes. A
    plain form POST there carries ``Origin: null`` under a ``no-referrer`` policy, so the
    ``Origin`` header is only the fallback for browsers without Fetch Metadata (our pages'
    ``Referrer-Policy: same-origin`` makes them send the real origin; ``null`` says nothing and
    is refused). A client that sends neither is not a browser acting for a victim; the session's
    CSRF token and the ``SameSite=Strict`` cookie are checked in every case.
    """
    site = request.headers.get("sec-fetch-site")
    if site is not None:
        if site != "same-origin":
            raise Forbidden(f"cross-site request refused (Sec-Fetch-Site: {site})")
        return
    origin = request.headers.get("origin")
    if origin is not None and origin != f"{request.url.scheme}://{request.url.netloc}":
        raise Forbidden(f"cross-origin request refused (Origin: {origin})")


def acting_user(request: Request, user: UserDep) -> DashboardUser:
    """The user, for a state-changing request: same origin and the session's CSRF token."""
    _same_origin(request)
    svc.check_csrf(user, request.headers.get("x-csrf-token"))
    return user


ActingUser = Annotated[DashboardUser, Depends(acting_user)]


def _page(request: Request, name: str, user: DashboardUser | None, status_code: int = 200,
          **context: Any) -> HTMLResponse:
    return templates.TemplateResponse(request, name, {
        "user": user, "csrf_token": user.csrf_token if user else "", "active": name,
        **context,
    }, status_code=status_code)


# --- login ------

@pages.get("/login", response_class=HTMLResponse)
def login_page(request: Request) -> HTMLResponse:
    token = secrets.token_urlsafe(24)
    response = _page(request, "login.html", None, login_csrf=token, message=None)
    response.set_cookie(LOGIN_CSRF_COOKIE, token, httponly=True, samesite="strict",
                        secure=_secure(request), path="/dashboard")
    return response


@pages.post("/login", response_class=HTMLResponse)
def login(request: Request, session: SessionDep, settings: SettingsDep,
          key: Annotated[str, Form()], csrf_token: Annotated[str, Form()]) -> Response:
    """The key travels once, in the form body; the browser keeps only the session cookie."""
    cookie = request.cookies.get(LOGIN_CSRF_COOKIE) or ""
    if not cookie or not secrets.compare_digest(cookie, csrf_token):
        return _login_refused(request, 403, "The login form expired: please try again.")
    try:
        token, _user = svc.login(session, key, pepper=settings.secret_key)
    except Forbidden:
        return _login_refused(request, 403, "Admin keys only: a member key cannot open the "
                                            "dashboard.")
    except Unauthorized as exc:
        return _login_refused(request, 401, f"Login refused: {exc.detail}.")
    response = RedirectResponse("/dashboard/jobs", status_code=status.HTTP_303_SEE_OTHER)
    response.set_cookie(SESSION_COOKIE, token, httponly=True, samesite="strict",
                        secure=_secure(request), path="/dashboard",
                        max_age=int(svc.SESSION_LIFETIME.total_seconds()))
    response.delete_cookie(LOGIN_CSRF_COOKIE, path="/dashboard")
    return response


def _login_refused(request: Request, code: int, message: str) -> HTMLResponse:
    token = secrets.token_urlsafe(24)
    response = _page(request, "login.html", None, code, login_csrf=token, message=message)
    response.set_cookie(LOGIN_CSRF_COOKIE, token, httponly=True, samesite="strict",
                        secure=_secure(request), path="/dashboard")
    response.delete_cookie(SESSION_COOKIE, path="/dashboard")
    return response


@pages.post("/logout", response_class=HTMLResponse)
def logout(request: Request, session: SessionDep, settings: SettingsDep,
           csrf_token: Annotated[str, Form()] = "") -> Response:
    """Delete the session row (the old cookie opens nothing after this) and go to the login page.

    A plain form: a refusal is a page, not JSON. Without a live session there is nothing to
    end, so the answer is the login page as well, and it leaves the cookies alone (another
    site's form, which comes without the SameSite cookie, must not clear it either).
    """
    response = RedirectResponse("/dashboard/login", status_code=status.HTTP_303_SEE_OTHER)
    try:
        user = dashboard_user(request, session, settings)
    except LoginRequired:
        return response
    try:
        _same_origin(request)
        svc.check_csrf(user, csrf_token)
    except Forbidden as exc:
        return _page(request, "refused.html", user, status.HTTP_403_FORBIDDEN,
                     message=f"Log out refused: {exc.detail}.")
    svc.logout(session, user)
    response.delete_cookie(SESSION_COOKIE, path="/dashboard", secure=_secure(request),
                           httponly=True, samesite="strict")
    return response


# --- pages ------

@pages.get("")
def home() -> RedirectResponse:
    return RedirectResponse("/dashboard/jobs", status_code=status.HTTP_303_SEE_OTHER)


#: The jobs table's page number (bounded, so that its offset always fits the database).
PageQuery = Annotated[int, Query(ge=1, le=1_000_000)]


@pages.get("/jobs", response_class=HTMLResponse)
def jobs_page(request: Request, session: SessionDep, user: UserDep, state: str = "",
              kind: str = "", studio: str = "", page: PageQuery = 1) -> HTMLResponse:
    table = svc.job_table(session, user.principal.scope, state=state, kind=kind,
                          studio_id=studio, page=page)
    filters = {"state": state, "kind": kind, "studio": studio}

    def page_url(number: int) -> str:
        query = {k: v for k, v in filters.items() if v}
        return f"/dashboard/jobs?{urlencode({**query, 'page': number})}"

    return _page(request, "jobs.html", user, table=table, rows=table["items"],
                 page_url=page_url, states=JOB_STATES, kinds=tuple(jobs.KIND_QUEUES),
                 studios=auth.list_studios(session, user.principal), filters=filters)


@pages.get("/jobs/{job_id}", response_class=HTMLResponse)
def job_page(request: Request, job_id: str, session: SessionDep, user: UserDep
             ) -> HTMLResponse:
    return _page(request, "job.html", user, **svc.job_page(session, user.principal.scope,
                                                           job_id))


@pages.get("/workers", response_class=HTMLResponse)
def workers_page(request: Request, session: SessionDep, queue: QueueDep, user: UserDep
                 ) -> HTMLResponse:
    return _page(request, "workers.html", user, **svc.workers_overview(session, queue))


@pages.get("/datasets", response_class=HTMLResponse)
def datasets_page(request: Request, session: SessionDep, user: UserDep) -> HTMLResponse:
    return _page(request, "datasets.html", user,
                 datasets=svc.datasets_overview(session, user.principal.scope))


@pages.get("/sequences/{sequence_id}/thumbnail.svg")
def sequence_thumbnail(sequence_id: str, session: SessionDep, settings: SettingsDep,
                       user: UserDep) -> Response:
    svg = svc.sequence_thumbnail(session, settings, user.principal.scope, sequence_id)
    return Response(svg, media_type="image/svg+xml",
                    headers={"Cache-Control": "private, max-age=3600"})


@pages.get("/models", response_class=HTMLResponse)
def models_page(request: Request, session: SessionDep, store: StoreDep, user: UserDep
                ) -> HTMLResponse:
    return _page(request, "models.html", user,
                 models=svc.models_overview(session, store, user.principal.scope))


@pages.get("/models/{model_id}", response_class=HTMLResponse)
def model_page(request: Request, model_id: str, session: SessionDep, store: StoreDep,
               user: UserDep) -> HTMLResponse:
    record = svc.get_model(session, user.principal.scope, model_id)
    return _page(request, "model.html", user, m=svc.model_overview(session, store, record))


@pages.get("/preview/{source}/{item_id}", response_class=HTMLResponse)
def preview_page(request: Request, source: str, item_id: str, session: SessionDep,
                 user: UserDep) -> HTMLResponse:
    if source not in ("results", "sequences"):
        raise NotFound(f"nothing to preview at {source!r}")
    quality = (svc.result_quality(session, user.principal.scope, item_id)
               if source == "results" else None)
    vendored = (STATIC / "vendor" / "three.module.js").is_file()
    return _page(request, "preview.html", user, source=source, item_id=item_id,
                 vendored=vendored, data_url=f"/dashboard/mesh/{source}/{item_id}",
                 quality=quality)


@pages.get("/mesh/{source}/{item_id}")
def preview_data(source: str, item_id: str, session: SessionDep, settings: SettingsDep,
                 user: UserDep) -> Response:
    scope = user.principal.scope
    if source == "results":
        data = svc.result_preview(session, settings, scope, item_id)
    elif source == "sequences":
        data = svc.sequence_preview(session, settings, scope, item_id)
    else:
        raise NotFound(f"nothing to preview at {source!r}")
    return Response(meshdata.encode(data), media_type="application/octet-stream",
                    headers={"Cache-Control": "no-store"})


@pages.get("/studios", response_class=HTMLResponse)
def studios_page(request: Request, session: SessionDep, user: UserDep) -> HTMLResponse:
    studios = auth.list_studios(session, user.principal)
    keys = auth.list_keys(session, user.principal)
    return _page(request, "studios.html", user, studios=studios,
                 keys_by_studio={s.id: [k for k in keys if k.studio_id == s.id] for s in studios})


# --- live streams ------

def _sse(event: str, data: Any) -> str:
    return f"event: {event}\ndata: {json.dumps(data, default=str)}\n\n"


def _stream(gen: AsyncIterator[str]) -> StreamingResponse:
    return StreamingResponse(gen, media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


def _table(runtime: Runtime, filters: dict[str, str], page: int) -> dict[str, Any]:
    with runtime.read_session_factory() as session:
        return svc.job_table(session, SYSTEM, state=filters["state"], kind=filters["kind"],
                             studio_id=filters["studio_id"], page=page)


@pages.get("/events/jobs")
def jobs_events(runtime: RuntimeDep, user: UserDep, state: str = "", kind: str = "",
                studio: str = "", page: PageQuery = 1,
                poll: float = Query(0.5, ge=0.1, le=10)) -> StreamingResponse:
    """One page of the job table (rows, count, pages) as ``event: jobs`` whenever it changes."""
    filters = {"state": state, "kind": kind, "studio_id": studio}

    async def stream() -> AsyncIterator[str]:
        yield "retry: 2000\n\n"
        last, deadline = None, time.monotonic() + STREAM_SECONDS
        while time.monotonic() < deadline:
            table = await run_in_threadpool(_table, runtime, filters, page)
            body = _sse("jobs", table)
            if body != last:
                last = body
                yield body
            await asyncio.sleep(poll)

    return _stream(stream())


def _job_snapshot(runtime: Runtime, job_id: str, after: int) -> tuple[dict[str, Any], list[Any]]:
    with runtime.read_session_factory() as session:
        row, lines = svc.job_snapshot(session, job_id, after)
        return row, [{"id": x.id, "at": x.at.isoformat(), "level": x.level,
                      "message": x.message} for x in lines]


@pages.get("/events/jobs/{job_id}")
def job_events(job_id: str, session: SessionDep, runtime: RuntimeDep, user: UserDep,
               poll: float = Query(0.5, ge=0.1, le=10)) -> StreamingResponse:
    """One job as ``event: job``, its new log lines as ``event: log``, then ``event: end``."""
    jobs.get_job(session, user.principal.scope, job_id)  # 404 before the stream starts

    async def stream() -> AsyncIterator[str]:
        yield "retry: 2000\n\n"
        after, last, deadline = 0, None, time.monotonic() + STREAM_SECONDS
        while time.monotonic() < deadline:
            row, lines = await run_in_threadpool(_job_snapshot, runtime, job_id, after)
            for line in lines:
                after = line["id"]
                yield _sse("log", line)
            row.pop("age_seconds")
            body = _sse("job", row)
            if body != last:
                last = body
                yield body
            if row["state"] in ("succeeded", "failed", "cancelled"):
                yield _sse("end", {"state": row["state"]})
                return
            await asyncio.sleep(poll)

    return _stream(stream())


# --- JSON actions (cookie session + CSRF header) ------

@router.post("/api/jobs", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def run_diagnostic(body: DiagnosticJobCreate, session: SessionDep, queue: QueueDep,
                   user: ActingUser) -> JobRead:
    """Queue a diagnostic job (``noop``: is a worker there? ``sleep``: progress and cancel)."""
    job = jobs.create_diagnostic_job(session, queue, user.principal.own_scope, body.kind,
                                     body.params)
    return JobRead.model_validate(job)


@router.post("/api/jobs/{job_id}/cancel", response_model=JobRead)
def cancel_job(job_id: str, session: SessionDep, user: ActingUser) -> JobRead:
    return JobRead.model_validate(jobs.cancel_job(session, user.principal.scope, job_id))


@router.post("/api/jobs/{job_id}/retry", response_model=JobRead,
             status_code=status.HTTP_202_ACCEPTED)
def retry_job(job_id: str, session: SessionDep, queue: QueueDep, user: ActingUser) -> JobRead:
    """A new job with the inputs of a failed or cancelled one (409 otherwise)."""
    return JobRead.model_validate(svc.retry_job(session, queue, user.principal.scope, job_id))


@router.post("/api/models/{model_id}/promote", response_model=AliasChangeRead)
def promote(model_id: str, body: AliasPromote, session: SessionDep, store: StoreDep,
            user: ActingUser) -> AliasChangeRead:
    """Move an alias (``production`` by default) to a version, recorded in the audit trail."""
    change = svc.promote(session, store, user, model_id, body.alias, body.version,
                         body.expected_current)
    return AliasChangeRead.model_validate(change)


@router.post("/api/studios", response_model=StudioRead, status_code=status.HTTP_201_CREATED)
def create_studio(body: StudioCreate, session: SessionDep, user: ActingUser) -> StudioRead:
    return StudioRead.model_validate(auth.create_studio(session, user.principal, body.name))


@router.post("/api/studios/{studio_id}/keys", response_model=KeyCreated,
             status_code=status.HTTP_201_CREATED)
def create_key(studio_id: str, body: KeyCreate, session: SessionDep, settings: SettingsDep,
               user: ActingUser) -> KeyCreated:
    """The new key is in this answer only; the dashboard shows it once."""
    issued = auth.create_key(session, user.principal, studio_id=studio_id, role=body.role,
                             name=body.name, pepper=settings.secret_key)
    return KeyCreated(**KeyRead.model_validate(issued.key).model_dump(), key=issued.secret)


@router.delete("/api/keys/{key_id}", response_model=KeyRead)
def revoke_key(key_id: str, session: SessionDep, user: ActingUser) -> KeyRead:
    return KeyRead.model_validate(auth.revoke_key(session, user.principal, key_id))


# --- wiring ------

def _is_page(path: str) -> bool:
    return not path.startswith(("/dashboard/api/", "/dashboard/events/", "/dashboard/mesh/"))


def install(app: FastAPI) -> None:
    """Mount the dashboard on the service's app (same process, same database)."""
    app.include_router(pages)
    app.include_router(router)
    app.mount("/dashboard/static", StaticFiles(directory=str(STATIC)), name="dashboard-static")

    @app.exception_handler(LoginRequired)
    async def login_required(request: Request, exc: AppError) -> Response:
        if _is_page(request.url.path) and request.method == "GET":
            return RedirectResponse("/dashboard/login", status_code=status.HTTP_303_SEE_OTHER)
        return JSONResponse(error_body(exc.code, exc.detail), status_code=exc.status_code)

    app.add_middleware(DashboardHeaders)


class DashboardHeaders:
    """The dashboard's security headers on its responses; other paths pass straight through.

    A plain ASGI middleware (not ``@app.middleware``, Starlette's ``BaseHTTPMiddleware``, which
    ran every request of the API, tus PATCHes too, in a task of its own with a task group per
    body message: issue 21).
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or not path.startswith("/dashboard"):
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                headers.setdefault("Content-Security-Policy", CSP)
                headers.setdefault("X-Frame-Options", "DENY")
                headers.setdefault("X-Content-Type-Options", "nosniff")
                # same-origin, not no-referrer: under no-referrer a browser sends "Origin: null"
                # on our own form posts, which leaves browsers without Fetch Metadata nothing to
                # check
                headers.setdefault("Referrer-Policy", "same-origin")
                if not path.startswith("/dashboard/static"):
                    headers.setdefault("Cache-Control", "no-store")
            await send(message)

        await self.app(scope, receive, send_with_headers)
