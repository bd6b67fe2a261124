"""Readiness checks (database, broker, store) and the job gauges for /metrics."""

from __future__ import annotations

from typing import Any

from sqlalchemy import text

from app import metrics
from app.repositories import jobs as jobs_repo


def readiness(runtime: Any) -> dict[str, str]:
    checks: dict[str, str] = {}
    try:
        with runtime.session_factory() as session:
            session.execute(text("SELECT 1"))
        checks["database"] = "ok"
    except Exception as exc:
        checks["database"] = f"error: {type(exc).__name__}: {exc}"[:300]
    try:
        runtime.queue.ping()
        checks["broker"] = "ok"
    except Exception as exc:
        checks["broker"] = f"error: {type(exc).__name__}: {exc}"[:300]
    try:
        runtime.store.check_writable()
        checks["store"] = "ok"
    except Exception as exc:
        checks["store"] = f"error: {type(exc).__name__}: {exc}"[:300]
    return checks


def refresh_gauges(runtime: Any) -> None:
    try:
        with runtime.session_factory() as session:
            counts = jobs_repo.count_by_state(session)
    except Exception:
        return
    metrics.JOBS_BY_STATE.clear()
    from app.services.jobs import KIND_QUEUES

    depth: dict[str, int] = dict.fromkeys(KIND_QUEUES.values(), 0)
    for (kind, state), n in counts.items():
        metrics.JOBS_BY_STATE.labels(kind=kind, state=state).set(n)
        if state == "queued":
            q = KIND_QUEUES.get(kind, "default")
            depth[q] = depth.get(q, 0) + n
    for q, n in depth.items():
        metrics.QUEUE_DEPTH.labels(queue=q).set(n)
