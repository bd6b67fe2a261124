"""The FastAPI application: routers, the one error handler, request ids, logs and metrics."""

from __future__ import annotations

import logging
import re
import time
import uuid
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.datastructures import MutableHeaders
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app import dashboard, metrics
from app.api import body_model, datasets, jobs, models, ops, studios, uploads
from app.errors import AppError, error_body
from app.jsonbody import check_json_body, is_json, storable_text
from app.logs import configure_logging, request_id_var
from app.runtime import Runtime, get_runtime

logger = logging.getLogger("clothlayer.http")

DESCRIPTION = """Learn the clothing layer of dressed-human mesh sequences and synthesize new ones.

Authenticate with `Authorization: Bearer <key>`. Every error is JSON
`{"error": "<code>", "detail": ...}`; data errors (code `invalid_data`) carry the file, frame,
field and value concerned. See docs/api.md for a walk-through.
"""


def create_app(runtime: Runtime | None = None) -> FastAPI:
    runtime = runtime or get_runtime()
    configure_logging(runtime.settings.log_level, runtime.settings.log_json)
    app = FastAPI(title="clothlayer", version="0.1.0", description=DESCRIPTION)
    app.state.runtime = runtime
    for module in (ops, studios, uploads, datasets, jobs, models, body_model):
        app.include_router(module.router)
    dashboard.install(app)
    _install_error_handlers(app)

    app.add_middleware(RequestContext)
    return app


class RequestContext:
    """Every request's id (``X-Request-Id``, in the logs' context), its log line and metrics,
    and the refusals made before routing (OPTIONS on API paths, text that is not storable, bad
    JSON bodies).

    A plain ASGI middleware, not Starlette's ``BaseHTTPMiddleware`` (``@app.middleware``):
    that one runs the endpoint in another task and passes every body message through a task
    group of its own, which cost a tus PATCH more than writing its bytes (issue 21: ~1,000
    messages per 256 MiB). The endpoint now runs in the request's own task and receives the
    server's messages directly.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope, receive)
        rid = request.headers.get("x-request-id") or uuid.uuid4().hex
        token = request_id_var.set(rid)
        start = time.perf_counter()
        status, elapsed = 500, None
        tus = request.url.path.startswith("/v1/uploads")

        async def send_with_headers(message: Message) -> None:
            nonlocal status, elapsed
            if message["type"] == "http.response.start":
                status, elapsed = message["status"], time.perf_counter() - start
                headers = MutableHeaders(scope=message)
                headers["X-Request-Id"] = rid
                if tus:
                    headers.setdefault("Tus-Resumable", "1.0.0")
            await send(message)

        try:
            response: Response | None = None
            if request.method == "OPTIONS" and not tus \
                    and (methods := allowed_methods(request)):
                # every API path answers OPTIONS with what it allows (tus has its own OPTIONS)
                response = Response(status_code=204, headers={"Allow": ", ".join(methods)})
            else:
                response = _refused_text(request)
                if response is None and not tus:
                    response, receive = await _refused_json(request, receive)
            if response is not None:
                await response(scope, receive, send_with_headers)
            else:
                await self.app(scope, receive, send_with_headers)
        finally:
            elapsed = time.perf_counter() - start if elapsed is None else elapsed
            route = scope.get("route")
            path = getattr(route, "path", "<unmatched>")
            metrics.REQUESTS.labels(request.method, path, str(status)).inc()
            metrics.REQUEST_DURATION.labels(request.method, path).observe(elapsed)
            logger.info("request", extra={
                "method": request.method, "path": request.url.path, "route": path,
                "status": status, "duration_ms": round(elapsed * 1000, 2),
                "studio_id": scope.get("state", {}).get("studio_id"),
            })
            request_id_var.reset(token)


def _refused_text(request: Request) -> Response | None:
    """A path or query parameter that is not storable text (NUL, lone surrogates): 404 for a
    path (no resource has such a name), 422 naming the query parameter; None if all is well."""
    if not storable_text(request.url.path):
        return JSONResponse(error_body("not_found", "no such resource: the path holds a NUL "
                                       "or a character that is not Unicode"), status_code=404)
    for name, value in request.query_params.multi_items():
        if not (storable_text(name) and storable_text(value)):
            return validation_response(RequestValidationError([{
                "loc": ("query", name), "type": "string_unicode",
                "msg": "not valid Unicode text (NUL or a lone surrogate)"}]))
    return None


async def _refused_json(request: Request, receive: Receive) -> tuple[Response | None, Receive]:
    """The 422 for a JSON body that breaks :func:`app.jsonbody.check_json_body`, or None; and
    the ``receive`` the endpoint is to read the body from (the body read here, replayed)."""
    if request.method not in ("POST", "PUT", "PATCH", "DELETE") or not is_json(request):
        return None, receive
    body = await request.body()
    replayed = False

    async def replay() -> Message:
        nonlocal replayed
        if not replayed:
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()  # then the server's own messages (a disconnect)

    if not body:
        return None, replay
    try:
        check_json_body(body)
    except RequestValidationError as exc:
        return validation_response(exc), replay
    return None, replay


def validation_response(exc: RequestValidationError) -> JSONResponse:
    detail = [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
        for e in exc.errors()
    ]
    return JSONResponse(error_body("validation_error", detail), status_code=422)


def allowed_methods(request: Request) -> list[str]:
    """The methods the request's path answers (``Allow``), from the API's OpenAPI paths; empty
    for a path the API does not have."""
    table: list[tuple[re.Pattern[str], set[str]]] | None = getattr(
        request.app.state, "allowed_methods", None)
    if table is None:
        table = []
        for template, item in request.app.openapi()["paths"].items():
            regex = re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template))
            methods = {m.upper() for m in item if m in _HTTP_METHODS}
            table.append((re.compile(f"^{regex}$"), methods | {"OPTIONS"}))
        request.app.state.allowed_methods = table
    allowed: set[str] = set()
    for compiled, methods in table:
        if compiled.match(request.url.path):
            allowed |= methods
    return sorted(allowed)


_HTTP_METHODS = ("get", "put", "post", "delete", "options", "head", "patch")


def _install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(AppError)
    async def app_error(_request: Request, exc: AppError) -> JSONResponse:
        return JSONResponse(error_body(exc.code, exc.detail), status_code=exc.status_code,
                            headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        return validation_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
        codes = {404: "not_found", 405: "method_not_allowed", 401: "unauthorized"}
        code = codes.get(exc.status_code, "http_error")
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(allowed_methods(_request))
        return JSONResponse(error_body(code, exc.detail), status_code=exc.status_code,
                            headers=headers)

    @app.exception_handler(ValueError)
    async def core_error(_request: Request, exc: ValueError) -> JSONResponse:
        to_dict: Any = getattr(exc, "to_dict", None)
        if callable(to_dict):  # clothlayer.errors.ClothlayerError
            return JSONResponse(error_body("invalid_data", to_dict()), status_code=422)
        logger.exception("unhandled ValueError")
        return JSONResponse(error_body("internal_error", "internal error"), status_code=500)

    @app.exception_handler(Exception)
    async def unhandled(_request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error")
        return JSONResponse(error_body("internal_error", "internal error"), status_code=500)
