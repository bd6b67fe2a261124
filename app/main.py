"""The FastAPI application: routers, the one error handler, request ids, logs and metrics."""

from __future__ import annotations

import logging
import re
import time
import uuid
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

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

    @app.middleware("http")
    async def request_context(
        request: Request, call_next: Callable[[Request], Awaitable[Response]]
    ) -> Response:
        rid = request.headers.get("x-request-id") or uuid.uuid4().hex
        token = request_id_var.set(rid)
        start = time.perf_counter()
        status = 500
        try:
            tus = request.url.path.startswith("/v1/uploads")
            if request.method == "OPTIONS" and not tus \
                    and (methods := allowed_methods(request)):
                # every API path answers OPTIONS with what it allows (tus has its own OPTIONS)
                response = Response(status_code=204, headers={"Allow": ", ".join(methods)})
            elif (refused := _refused_text(request) or (
                    None if tus else await _refused_json(request))) is not None:
                response = refused
            else:
                response = await call_next(request)
            status = response.status_code
        finally:
            elapsed = time.perf_counter() - start
            route = request.scope.get("route")
            path = getattr(route, "path", "<unmatched>")
            metrics.REQUESTS.labels(request.method, path, str(status)).inc()
            metrics.REQUEST_DURATION.labels(request.method, path).observe(elapsed)
            logger.info("request", extra={
                "method": request.method, "path": request.url.path, "route": path,
                "status": status, "duration_ms": round(elapsed * 1000, 2),
                "studio_id": getattr(request.state, "studio_id", None),
            })
            request_id_var.reset(token)
        response.headers["X-Request-Id"] = rid
        if request.url.path.startswith("/v1/uploads"):
            response.headers.setdefault("Tus-Resumable", "1.0.0")
        return response

    return app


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


async def _refused_json(request: Request) -> Response | None:
    """The 422 for a JSON body that breaks :func:`app.jsonbody.check_json_body`, or None.

    The body read here is cached for the endpoint (Starlette replays it downstream).
    """
    if request.method not in ("POST", "PUT", "PATCH", "DELETE") or not is_json(request):
        return None
    body = await request.body()
    if not body:
        return None
    try:
        check_json_body(body)
    except RequestValidationError as exc:
        return validation_response(exc)
    return None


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
