"""Job rows. State changes made by workers are conditional updates fenced by the worker token,
so that a worker presumed dead (lease expired) cannot overwrite the attempt that replaced it."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import func, or_, select, update
from sqlalchemy.orm import Session

from app.models import Job, JobLogLine
from app.repositories.scope import Scope

ACTIVE = ("queued", "running")
FINISHED = ("succeeded", "failed", "cancelled")


def add_job(session: Session, job: Job) -> Job:
    session.add(job)
    session.flush()
    return job


def get_job(session: Session, scope: Scope, job_id: str) -> Job | None:
    stmt = scope.apply(select(Job).where(Job.id == job_id), Job.studio_id)
    return session.scalars(stmt).first()


def refresh_job(session: Session, job_id: str) -> Job | None:
    """Re-read a job from the database (bypassing the session's identity map)."""
    stmt = select(Job).where(Job.id == job_id).execution_options(populate_existing=True)
    return session.scalars(stmt).first()


def list_jobs(
    session: Session, scope: Scope, *, state: str | None = None, kind: str | None = None,
    limit: int = 100, offset: int = 0,
) -> list[Job]:
    stmt = scope.apply(select(Job), Job.studio_id)
    if state:
        stmt = stmt.where(Job.state == state)
    if kind:
        stmt = stmt.where(Job.kind == kind)
    stmt = stmt.order_by(Job.created_at.desc(), Job.id).limit(limit).offset(offset)
    return list(session.scalars(stmt))


def mark_enqueued(session: Session, job_ids: list[str], now: datetime) -> None:
    session.execute(
        update(Job).where(Job.id.in_(job_ids), Job.state == "queued").values(enqueued_at=now)
    )


def claim(
    session: Session, job_id: str, *, worker: str, now: datetime, lease_until: datetime,
    max_attempts: int,
) -> bool:
    """Take a queued job, or a running one whose lease has expired; False if not ours to run."""
    result = session.execute(
        update(Job)
        .where(
            Job.id == job_id,
            Job.attempts < max_attempts,
            Job.cancel_requested.is_(False),
            or_(
                Job.state == "queued",
                (Job.state == "running") & (Job.lease_expires_at < now),
            ),
        )
        .values(
            state="running", worker=worker, lease_expires_at=lease_until,
            attempts=Job.attempts + 1, started_at=func.coalesce(Job.started_at, now),
            updated_at=now, stage="starting",
        )
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def update_running(
    session: Session, job_id: str, *, worker: str, now: datetime, **values: Any
) -> bool:
    """Progress, stage or lease of the attempt held by ``worker``; False if it lost the job."""
    result = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.worker == worker, Job.state == "running")
        .values(updated_at=now, **values)
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def finish(
    session: Session, job_id: str, *, worker: str | None, state: str, now: datetime,
    result: dict[str, Any] | None = None, error: dict[str, Any] | None = None,
) -> bool:
    """Move a job to a final state (only from the worker that holds it, if ``worker`` given)."""
    stmt = update(Job).where(Job.id == job_id, Job.state.in_(ACTIVE))
    if worker is not None:
        stmt = stmt.where(Job.worker == worker)
    values: dict[str, Any] = {
        "state": state, "finished_at": now, "updated_at": now, "lease_expires_at": None,
    }
    if state == "succeeded":
        values["progress"] = 1.0
        values["stage"] = "done"
    else:
        values["stage"] = state
    if result is not None:
        values["result"] = result
    if error is not None:
        values["error"] = error
    res = session.execute(stmt.values(**values))
    return bool(res.rowcount)  # type: ignore[attr-defined]


def request_cancel(session: Session, job_id: str, now: datetime) -> None:
    session.execute(
        update(Job).where(Job.id == job_id, Job.state.in_(ACTIVE))
        .values(cancel_requested=True, updated_at=now)
    )


def is_cancel_requested(session: Session, job_id: str) -> bool:
    return bool(session.scalar(select(Job.cancel_requested).where(Job.id == job_id)))


def add_log(session: Session, job_id: str, message: str, level: str, now: datetime) -> None:
    session.add(JobLogLine(job_id=job_id, message=message, level=level, at=now))


def log_lines(
    session: Session, job_id: str, after_id: int = 0, limit: int = 1000
) -> list[JobLogLine]:
    stmt = (
        select(JobLogLine).where(JobLogLine.job_id == job_id, JobLogLine.id > after_id)
        .order_by(JobLogLine.id).limit(limit)
    )
    return list(session.scalars(stmt))


def lost_queued(session: Session, older_than: datetime, limit: int = 500) -> list[Job]:
    """Queued jobs whose message should have been picked up by now (or was never sent)."""
    stmt = (
        select(Job)
        .where(
            Job.state == "queued",
            Job.cancel_requested.is_(False),
            or_(Job.enqueued_at.is_(None), Job.enqueued_at < older_than),
        )
        .order_by(Job.created_at).limit(limit)
    )
    return list(session.scalars(stmt))


def dead_running(session: Session, now: datetime, limit: int = 500) -> list[Job]:
    """Running jobs whose worker stopped renewing its lease."""
    stmt = (
        select(Job)
        .where(Job.state == "running", Job.lease_expires_at < now)
        .order_by(Job.created_at).limit(limit)
    )
    return list(session.scalars(stmt))


def cancelled_queued(session: Session, limit: int = 500) -> list[Job]:
    stmt = select(Job).where(Job.state == "queued", Job.cancel_requested.is_(True)).limit(limit)
    return list(session.scalars(stmt))


def count_by_state(session: Session) -> dict[tuple[str, str], int]:
    rows = session.execute(select(Job.kind, Job.state, func.count()).group_by(Job.kind, Job.state))
    return {(kind, state): int(n) for kind, state, n in rows}
