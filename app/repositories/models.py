"""Model names, versions and synthesis results."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import AliasChange, ClothingModelRecord, ModelVersion, SynthesisResultRecord
from app.repositories.scope import Scope


def get_model(session: Session, scope: Scope, name: str) -> ClothingModelRecord | None:
    stmt = scope.apply(
        select(ClothingModelRecord).where(ClothingModelRecord.name == name),
        ClothingModelRecord.studio_id,
    )
    return session.scalars(stmt.order_by(ClothingModelRecord.created_at)).first()


def get_model_by_id(session: Session, model_id: str) -> ClothingModelRecord | None:
    return session.get(ClothingModelRecord, model_id)


def add_model(session: Session, studio_id: str, name: str) -> ClothingModelRecord:
    record = ClothingModelRecord(studio_id=studio_id, name=name)
    session.add(record)
    session.flush()
    return record


def list_models(session: Session, scope: Scope) -> list[ClothingModelRecord]:
    stmt = scope.apply(
        select(ClothingModelRecord).order_by(ClothingModelRecord.name),
        ClothingModelRecord.studio_id,
    )
    return list(session.scalars(stmt))


def versions(session: Session, model_id: str) -> list[ModelVersion]:
    stmt = select(ModelVersion).where(ModelVersion.model_id == model_id).order_by(
        ModelVersion.number
    )
    return list(session.scalars(stmt))


def get_version(session: Session, model_id: str, number: int) -> ModelVersion | None:
    stmt = select(ModelVersion).where(
        ModelVersion.model_id == model_id, ModelVersion.number == number
    )
    return session.scalars(stmt).first()


def get_version_by_id(session: Session, version_id: str) -> ModelVersion | None:
    return session.get(ModelVersion, version_id)


def version_for_job(session: Session, job_id: str) -> ModelVersion | None:
    return session.scalars(select(ModelVersion).where(ModelVersion.job_id == job_id)).first()


def add_version(session: Session, version: ModelVersion) -> ModelVersion:
    session.add(version)
    session.flush()
    return version


def add_result(session: Session, result: SynthesisResultRecord) -> SynthesisResultRecord:
    session.add(result)
    session.flush()
    return result


def get_result(session: Session, scope: Scope, result_id: str) -> SynthesisResultRecord | None:
    stmt = scope.apply(
        select(SynthesisResultRecord).where(SynthesisResultRecord.id == result_id),
        SynthesisResultRecord.studio_id,
    )
    return session.scalars(stmt).first()


def result_for_job(session: Session, job_id: str) -> SynthesisResultRecord | None:
    stmt = select(SynthesisResultRecord).where(SynthesisResultRecord.job_id == job_id)
    return session.scalars(stmt).first()


def add_alias_change(session: Session, change: AliasChange) -> AliasChange:
    session.add(change)
    session.flush()
    return change


def alias_changes(session: Session, model_id: str, limit: int = 100) -> list[AliasChange]:
    stmt = (
        select(AliasChange).where(AliasChange.model_id == model_id)
        .order_by(AliasChange.at.desc(), AliasChange.id.desc()).limit(limit)
    )
    return list(session.scalars(stmt))


def results_for_model(session: Session, model_id: str, limit: int = 20
                      ) -> list[SynthesisResultRecord]:
    stmt = (
        select(SynthesisResultRecord)
        .join(ModelVersion, ModelVersion.id == SynthesisResultRecord.model_version_id)
        .where(ModelVersion.model_id == model_id)
        .order_by(SynthesisResultRecord.created_at.desc()).limit(limit)
    )
    return list(session.scalars(stmt))
