"""Liveness and readiness (no authentication: for load balancers) and metrics (behind a bearer
token: see docs/operations.md)."""

from __future__ import annotations

import hmac

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from app.api.deps import RuntimeDep, request_token
from app.errors import Forbidden
from app.schemas import HealthRead
from app.services import auth, health

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=HealthRead)
def healthz() -> HealthRead:
    return HealthRead(status="ok")


@router.get("/readyz", response_model=HealthRead, responses={503: {"model": HealthRead}})
def readyz(runtime: RuntimeDep) -> Response:
    checks = health.readiness(runtime)
    ok = all(v == "ok" for v in checks.values())
    body = HealthRead(status="ok" if ok else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ok else 503)


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {}}},
                       401: {"description": "no metrics token or admin key"},
                       403: {"description": "a member key (metrics span every studio)"}})
def metrics(request: Request, runtime: RuntimeDep) -> Response:
    """Prometheus metrics, behind a bearer token: ``CLOTHLAYER_METRICS_TOKEN`` or an admin key
    (they count every studio's jobs, so a member key is refused)."""
    token = request_token(request)
    expected = runtime.settings.metrics_token
    if not (expected and token and hmac.compare_digest(token.encode(), expected.encode())):
        with runtime.read_session_factory() as session:
            principal = auth.authenticate(session, token, pepper=runtime.settings.secret_key)
        if not principal.is_admin:
            raise Forbidden("/metrics is for the metrics token or an admin key")
    health.refresh_gauges(runtime)
    return Response(generate_latest(), media_type=CONTENT_TYPE_LATEST)
