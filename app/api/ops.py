"""Liveness, readiness and metrics (no authentication: for load balancers and Prometheus)."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from app.api.deps import RuntimeDep
from app.jsonbody import JSONRoute
from app.schemas import HealthRead
from app.services import health

router = APIRouter(tags=["operations"], route_class=JSONRoute)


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
            responses={200: {"content": {"text/plain": {}}}})
def metrics(runtime: RuntimeDep) -> Response:
    health.refresh_gauges(runtime)
    return Response(generate_latest(), media_type=CONTENT_TYPE_LATEST)
