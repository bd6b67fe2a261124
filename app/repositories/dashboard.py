"""Queries behind the admin dashboard: sessions, job filters across studios, worker activity."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.models import ApiKey, DashboardSession, Job, Studio
from app.repositories.scope import Scope


def add_session(session: Session, row: DashboardSession) -> DashboardSession:
    session.add(row)
    session.flush()
    return row


def session_by_token_hash(
    session: Session, token_hash: str
) -> tuple[DashboardSession, ApiKey] | None:
    stmt = (
        select(DashboardSession, ApiKey).join(ApiKey, ApiKey.id == DashboardSession.key_id)
        .where(DashboardSession.token_hash == token_hash)
    )
    row = session.execute(stmt).first()
    return (row[0], row[1]) if row else None


def delete_session(session: Session, session_id: str) -> None:
    session.execute(delete(DashboardSession).where(DashboardSession.id == session_id))


def delete_expired_sessions(session: Session, now: datetime) -> None:
    session.execute(delete(DashboardSession).where(DashboardSession.expires_at < now))


def filter_jobs(
    session: Session, scope: Scope, *, state: str | None, kind: str | None,
    studio_id: str | None, limit: int,
) -> list[Job]:
    stmt = scope.apply(select(Job), Job.studio_id)
    if state:
        stmt = stmt.where(Job.state == state)
    if kind:
        stmt = stmt.where(Job.kind == kind)
    if studio_id:
        stmt = stmt.where(Job.studio_id == studio_id)
    return list(session.scalars(stmt.order_by(Job.created_at.desc(), Job.id).limit(limit)))


def jobs_with_worker_since(session: Session, since: datetime, limit: int = 500) -> list[Job]:
    """Jobs a worker touched recently (running or finished), newest first."""
    stmt = (
        select(Job).where(Job.worker.is_not(None), Job.updated_at >= since)
        .order_by(Job.updated_at.desc()).limit(limit)
    )
    return list(session.scalars(stmt))


def queued_by_queue(session: Session) -> dict[str, int]:
    rows = session.execute(
        select(Job.queue, func.count()).where(Job.state == "queued").group_by(Job.queue)
    )
    return {queue: int(n) for queue, n in rows}


def failed_jobs(session: Session, *, kind: str | None = None, limit: int = 20) -> list[Job]:
    stmt = select(Job).where(Job.state == "failed")
    if kind:
        stmt = stmt.where(Job.kind == kind)
    return list(session.scalars(stmt.order_by(Job.finished_at.desc()).limit(limit)))


def studio_names(session: Session) -> dict[str, str]:
    return {sid: name for sid, name in session.execute(select(Studio.id, Studio.name))}
