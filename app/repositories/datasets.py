from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Dataset, DatasetSequence
from app.repositories.scope import Scope


def add_dataset(session: Session, dataset: Dataset) -> Dataset:
    session.add(dataset)
    session.flush()
    return dataset


def get_dataset(session: Session, scope: Scope, dataset_id: str) -> Dataset | None:
    stmt = scope.apply(select(Dataset).where(Dataset.id == dataset_id), Dataset.studio_id)
    return session.scalars(stmt).first()


def dataset_by_name(session: Session, studio_id: str, name: str) -> Dataset | None:
    stmt = select(Dataset).where(Dataset.studio_id == studio_id, Dataset.name == name)
    return session.scalars(stmt).first()


def list_datasets(session: Session, scope: Scope) -> list[Dataset]:
    stmt = scope.apply(select(Dataset).order_by(Dataset.created_at), Dataset.studio_id)
    return list(session.scalars(stmt))


def add_sequence(session: Session, sequence: DatasetSequence) -> DatasetSequence:
    session.add(sequence)
    session.flush()
    return sequence


def sequences(session: Session, dataset_id: str) -> list[DatasetSequence]:
    stmt = (
        select(DatasetSequence).where(DatasetSequence.dataset_id == dataset_id)
        .order_by(DatasetSequence.name)
    )
    return list(session.scalars(stmt))


def sequence_names(session: Session, dataset_id: str) -> set[str]:
    stmt = select(DatasetSequence.name).where(DatasetSequence.dataset_id == dataset_id)
    return set(session.scalars(stmt))


def get_sequence(session: Session, scope: Scope, sequence_id: str) -> DatasetSequence | None:
    stmt = scope.apply(
        select(DatasetSequence).where(DatasetSequence.id == sequence_id),
        DatasetSequence.studio_id,
    )
    return session.scalars(stmt).first()


def count_sequences(session: Session, dataset_id: str) -> int:
    stmt = select(func.count()).where(DatasetSequence.dataset_id == dataset_id)
    return int(session.scalar(stmt) or 0)
