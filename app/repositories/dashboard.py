"""Queries behind the admin dashboard: sessions, job filters across studios, worker activity."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from typing import Any

from sqlalchemy import Select, delete, func, select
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


def _job_filter(stmt: Select[Any], scope: Scope, state: str | None, kind: str | None,
                studio_id: str | None) -> Select[Any]:
    stmt = scope.apply(stmt, Job.studio_id)
    if state:
        stmt = stmt.where(Job.state == state)
    if kind:
        stmt = stmt.where(Job.kind == kind)
    if studio_id:
        stmt = stmt.where(Job.studio_id == studio_id)
    return stmt


def filter_jobs(
    session: Session, scope: Scope, *, state: str | None, kind: str | None,
    studio_id: str | None, limit: int, offset: int = 0,
) -> list[Job]:
    stmt = _job_filter(select(Job), scope, state, kind, studio_id)
    stmt = stmt.order_by(Job.created_at.desc(), Job.id).limit(limit).offset(offset)
    return list(session.scalars(stmt))


def count_jobs(session: Session, scope: Scope, *, state: str | None, kind: str | None,
               studio_id: str | None) -> int:
    stmt = _job_filter(select(func.count()).select_from(Job), scope, state, kind, studio_id)
    return int(session.scalar(stmt) or 0)


def keys_by_id(session: Session, key_ids: Iterable[str]) -> dict[str, ApiKey]:
    ids = {k for k in key_ids if k}
    if not ids:
        return {}
    return {k.id: k for k in session.scalars(select(ApiKey).where(ApiKey.id.in_(ids)))}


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
