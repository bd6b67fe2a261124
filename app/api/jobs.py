from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator

from fastapi import APIRouter, Query, status
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from app.api.deps import CurrentPrincipal, QueueDep, RuntimeDep, SessionDep
from app.repositories.scope import SYSTEM as _SYSTEM
from app.runtime import Runtime
from app.schemas import (
    DiagnosticJobCreate,
    JobDetail,
    JobList,
    JobLogLineRead,
    JobRead,
    JobState,
)
from app.services import jobs

router = APIRouter(tags=["jobs"])

#: Largest paging offset: far beyond any studio's job count, well inside a 64-bit integer.
MAX_OFFSET = 10**9


@router.post("/v1/jobs", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def create_diagnostic_job(body: DiagnosticJobCreate, session: SessionDep, queue: QueueDep,
                          principal: CurrentPrincipal) -> JobRead:
    """Diagnostic jobs for operators: ``noop`` (is a worker there?) and ``sleep``."""
    job = jobs.create_diagnostic_job(session, queue, principal.own_scope, body.kind, body.params)
    return JobRead.model_validate(job)


@router.get("/v1/jobs", response_model=JobList)
def list_jobs(session: SessionDep, principal: CurrentPrincipal,
              state: JobState | None = None, kind: str | None = Query(None, max_length=64),
              limit: int = Query(100, ge=1, le=1000,
                                 description="jobs per page (1-1000)"),
              offset: int = Query(0, ge=0, le=MAX_OFFSET,
                                  description=f"jobs skipped (0-{MAX_OFFSET})")) -> JobList:
    items = jobs.list_jobs(session, principal.scope, state=state, kind=kind, limit=limit,
                           offset=offset)
    return JobList(items=[JobRead.model_validate(j) for j in items])


@router.get("/v1/jobs/{job_id}", response_model=JobDetail)
def get_job(job_id: str, session: SessionDep, principal: CurrentPrincipal) -> JobDetail:
    job = jobs.get_job(session, principal.scope, job_id)
    log = [JobLogLineRead.model_validate(line) for line in jobs.job_log(session, job.id)]
    return JobDetail(**JobRead.model_validate(job).model_dump(), log=log)


@router.post("/v1/jobs/{job_id}/cancel", response_model=JobRead)
def cancel_job(job_id: str, session: SessionDep, principal: CurrentPrincipal) -> JobRead:
    return JobRead.model_validate(jobs.cancel_job(session, principal.scope, job_id))


def _snapshot(runtime: Runtime, job_id: str, after: int) -> tuple[JobRead, list[JobLogLineRead]]:
    with runtime.read_session_factory() as session:
        job = jobs.get_job(session, _SYSTEM, job_id)
        lines = jobs.job_log(session, job_id, after)
        return (JobRead.model_validate(job), [JobLogLineRead.model_validate(x) for x in lines])


@router.get("/v1/jobs/{job_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "server-sent events: 'job', 'log', 'end'"}})
def job_events(job_id: str, session: SessionDep, runtime: RuntimeDep,
               principal: CurrentPrincipal,
               poll: float = Query(0.5, ge=0.05, le=10)) -> StreamingResponse:
    """Progress as server-sent events until the job finishes (``event: end``)."""
    jobs.get_job(session, principal.scope, job_id)  # 404 before the stream starts

    async def stream() -> AsyncIterator[str]:
        after, last = 0, None
        while True:
            job, lines = await run_in_threadpool(_snapshot, runtime, job_id, after)
            for line in lines:
                after = line.id
                yield f"event: log\nid: log-{line.id}\ndata: {line.model_dump_json()}\n\n"
            body = job.model_dump_json()
            if body != last:
                last = body
                yield f"event: job\ndata: {body}\n\n"
            if job.state in ("succeeded", "failed", "cancelled"):
                yield f"event: end\ndata: {json.dumps({'state': job.state})}\n\n"
                return
            await asyncio.sleep(poll)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})
