from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.models import Upload
from app.repositories.scope import Scope


def add_upload(session: Session, upload: Upload) -> Upload:
    session.add(upload)
    session.flush()
    return upload


def get_upload(session: Session, scope: Scope, upload_id: str) -> Upload | None:
    stmt = scope.apply(select(Upload).where(Upload.id == upload_id), Upload.studio_id)
    return session.scalars(stmt).first()


def advance_offset(
    session: Session, upload_id: str, *, old: int, new: int, now: datetime, expires_at: datetime,
    storage: dict[str, Any] | None = None,
) -> bool:
    """Move the offset from ``old`` to ``new`` (with the storage's state for it); False if
    somebody else moved it first."""
    result = session.execute(
        update(Upload)
        .where(Upload.id == upload_id, Upload.offset == old, Upload.state == "uploading")
        .values(offset=new, updated_at=now, expires_at=expires_at, storage=storage)
        # every PATCH runs it: without the ORM's search of the session for rows to update in
        # memory (the request's commit expires them anyway), a third of close_chunk's time
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def lower_offset(session: Session, upload_id: str, *, old: int, new: int) -> None:
    """Move the offset back to what the stored bytes hold (a folder that lost unsynced pages)."""
    session.execute(
        update(Upload)
        .where(Upload.id == upload_id, Upload.offset == old, Upload.state == "uploading")
        .values(offset=new)
    )


def mark_complete(session: Session, upload_id: str, now: datetime) -> None:
    session.execute(
        update(Upload).where(Upload.id == upload_id).values(state="complete", completed_at=now)
    )


def delete_upload(session: Session, upload: Upload) -> None:
    session.delete(upload)
    session.flush()


def expired_uploads(session: Session, now: datetime, limit: int = 500) -> list[Upload]:
    stmt = (
        select(Upload)
        .where(Upload.state == "uploading", Upload.expires_at < now)
        .limit(limit)
    )
    return list(session.scalars(stmt))
