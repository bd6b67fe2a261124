from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session

from app.db import READ_ONLY, on_commit
from app.models import ApiKey, Studio
from app.repositories.scope import Scope


def add_studio(session: Session, name: str) -> Studio:
    studio = Studio(name=name)
    session.add(studio)
    session.flush()
    return studio


def get_studio(session: Session, scope: Scope, studio_id: str) -> Studio | None:
    stmt = scope.apply(select(Studio).where(Studio.id == studio_id), Studio.id)
    return session.scalars(stmt).first()


def get_studio_by_name(session: Session, name: str) -> Studio | None:
    return session.scalars(select(Studio).where(Studio.name == name)).first()


def list_studios(session: Session, scope: Scope) -> list[Studio]:
    stmt = scope.apply(select(Studio).order_by(Studio.created_at), Studio.id)
    return list(session.scalars(stmt))


def add_key(
    session: Session, *, studio_id: str, name: str, role: str, prefix: str, secret_hash: str
) -> ApiKey:
    key = ApiKey(studio_id=studio_id, name=name, role=role, prefix=prefix, secret_hash=secret_hash)
    session.add(key)
    session.flush()
    return key


def key_by_prefix(session: Session, prefix: str) -> ApiKey | None:
    return session.scalars(select(ApiKey).where(ApiKey.prefix == prefix)).first()


def get_key(session: Session, scope: Scope, key_id: str) -> ApiKey | None:
    stmt = scope.apply(select(ApiKey).where(ApiKey.id == key_id), ApiKey.studio_id)
    return session.scalars(stmt).first()


def list_keys(session: Session, scope: Scope) -> list[ApiKey]:
    stmt = scope.apply(select(ApiKey).order_by(ApiKey.created_at), ApiKey.studio_id)
    return list(session.scalars(stmt))


def record_key_use(session: Session, key: ApiKey, now: datetime, every: timedelta) -> None:
    """Set ``key.last_used_at`` to ``now`` unless it was set less than ``every`` ago.

    The write waits until the caller's transaction has committed and then runs in a short
    transaction of its own: the request's transaction (perhaps a read-only one) never writes or
    locks the key's row, so requests with the same key never queue behind each other. The
    ``WHERE`` repeats the interval, so concurrent requests (other processes too) write at most
    once per interval. Dropped if the caller rolls back.
    """
    cutoff = now - every
    if key.last_used_at is not None and key.last_used_at > cutoff:
        return
    engine = session.get_bind().engine.execution_options(**{READ_ONLY: False})
    stmt = (update(ApiKey).where(ApiKey.id == key.id)
            .where(or_(ApiKey.last_used_at.is_(None), ApiKey.last_used_at <= cutoff))
            .values(last_used_at=now))

    def write() -> None:
        with engine.begin() as conn:
            conn.execute(stmt)

    on_commit(session, write)
