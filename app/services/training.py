"""Model versions: training runs as a job and publishes an immutable, numbered version.

The job is idempotent end to end. The store publishes under the job id as key, so an attempt that
finds its version already in the store (the previous attempt died between publishing and
committing) only records it; an attempt killed while training leaves a staging folder, which the
next attempt removes before it starts. One job makes at most one version (``job_id`` is unique).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from app.db import utcnow
from app.errors import Conflict, InvalidRequest, NotFound
from app.models import AliasChange, ClothingModelRecord, Job, ModelVersion
from app.queue import JobQueue
from app.repositories import datasets as datasets_repo
from app.repositories import models as repo
from app.repositories.scope import Scope
from app.schemas import VersionCreate
from app.services import datasets, jobs
from app.services.jobs import JobCancelled, JobContext, Recorder, handler
from models_store import AliasNotFound, ModelStore, StoreError, VersionNotFound
from models_store.store import _NAME_RE

RESERVED_ALIASES = ("latest",)


def check_name(kind: str, value: str) -> str:
    if not _NAME_RE.match(value):
        raise InvalidRequest(
            f"invalid {kind} {value!r}: use letters, digits, '.', '_' or '-' (at most 128)"
        )
    return value


def get_model(session: Session, scope: Scope, name: str) -> ClothingModelRecord:
    record = repo.get_model(session, scope, name)
    if record is None:
        raise NotFound(f"no model {name!r}")
    return record


def list_models(session: Session, scope: Scope) -> list[ClothingModelRecord]:
    return repo.list_models(session, scope)


def list_versions(session: Session, record: ClothingModelRecord) -> list[ModelVersion]:
    return repo.versions(session, record.id)


def request_version(
    session: Session, queue: JobQueue, scope: Scope, name: str, data: VersionCreate,
    *, requested_by: str,
) -> Job:
    check_name("model name", name)
    # refuse unknown or out-of-range training options now (422 naming the option) instead of
    # failing the job later; clothlayer.training imports no torch at module level
    from clothlayer.training import TrainingConfig

    TrainingConfig.from_dict(data.config.options())
    dataset = datasets.get_dataset(session, scope, data.dataset_id)
    sequences = datasets_repo.sequences(session, dataset.id)
    if not any(s.state == "valid" for s in sequences):
        raise Conflict(f"dataset {dataset.name!r} has no ingested sequence yet")
    record = repo.get_model(session, Scope(dataset.studio_id), name) or repo.add_model(
        session, dataset.studio_id, name
    )
    return jobs.create_job(session, queue, studio_id=record.studio_id, kind="train", params={
        "model_id": record.id, "model": name, "dataset_id": dataset.id,
        "dataset_hash": datasets.content_hash(sequences),
        "sequence_ids": [s.id for s in sequences if s.state == "valid"],
        "config": data.config.options(), "requested_by": requested_by,
    })


def resolve_version(
    session: Session, store: ModelStore, record: ClothingModelRecord, ref: str
) -> ModelVersion:
    """A version by number or alias; 404 for anything else."""
    try:
        if ref == "latest":
            numbers = store.list_versions(record.studio_id, record.name)
            if not numbers:
                raise VersionNotFound(ref)
            number = numbers[-1]
        else:
            number = store.resolve(record.studio_id, record.name, ref)
    except (VersionNotFound, AliasNotFound, StoreError):
        raise NotFound(f"model {record.name!r} has no version or alias {ref!r}") from None
    version = repo.get_version(session, record.id, number)
    if version is None:  # published but its job has not committed yet: not visible
        raise NotFound(f"model {record.name!r} has no version {ref!r}")
    return version


def set_alias(
    session: Session, store: ModelStore, scope: Scope, name: str, alias: str, number: int,
    *, actor: str | None = None, via: str = "api",
) -> AliasChange:
    """Point ``alias`` at version ``number``; every change is kept in the audit trail."""
    record = get_model(session, scope, name)
    check_name("alias", alias)
    if alias.isdigit() or alias in RESERVED_ALIASES:
        raise InvalidRequest(f"{alias!r} cannot be an alias (numbers and 'latest' are reserved)")
    if repo.get_version(session, record.id, number) is None:
        raise NotFound(f"model {name!r} has no version {number}")
    before = aliases(store, record).get(alias)
    store.set_alias(record.studio_id, record.name, alias, number)
    return repo.add_alias_change(session, AliasChange(
        studio_id=record.studio_id, model_id=record.id, alias=alias, from_version=before,
        to_version=number, key_id=actor, via=via, at=utcnow(),
    ))


def delete_alias(
    session: Session, store: ModelStore, scope: Scope, name: str, alias: str,
    *, actor: str | None = None, via: str = "api",
) -> None:
    record = get_model(session, scope, name)
    before = aliases(store, record).get(alias)
    try:
        store.delete_alias(record.studio_id, record.name, check_name("alias", alias))
    except AliasNotFound:
        raise NotFound(f"model {name!r} has no alias {alias!r}") from None
    repo.add_alias_change(session, AliasChange(
        studio_id=record.studio_id, model_id=record.id, alias=alias, from_version=before,
        to_version=None, key_id=actor, via=via, at=utcnow(),
    ))


def aliases(store: ModelStore, record: ClothingModelRecord) -> dict[str, int]:
    return store.list_aliases(record.studio_id, record.name)


# --- the training job ------

def _load_dataset(session: Session, ctx: JobContext) -> Any:
    from clothlayer import formats
    from clothlayer.sequence import Dataset

    scope = Scope(ctx.studio_id)
    rows = [datasets.get_sequence(session, scope, sid) for sid in ctx.params["sequence_ids"]]
    seqs = []
    for i, row in enumerate(rows):
        ctx.check()
        ctx.progress("loading", i / max(len(rows), 1))
        seqs.append(formats.read_sequence_npz(datasets.canonical_path(ctx.settings, row)))
    dataset = datasets_repo.get_dataset(session, scope, ctx.params["dataset_id"])
    return Dataset(sequences=tuple(seqs), name=dataset.name if dataset else "dataset")


@handler("train")
def train(ctx: JobContext) -> Recorder:
    from clothlayer.training import TrainingCancelled, TrainingConfig, train_model

    store: ModelStore = ctx.runtime.store
    studio, name, key = ctx.studio_id, ctx.params["model"], ctx.job_id
    config = TrainingConfig.from_dict(ctx.params.get("config") or {})
    published = store.find_by_key(studio, name, key)
    if published is None:
        store.clean_staging(key=key)  # leftovers of an attempt killed mid-write
        with ctx.reading() as session:
            dataset = _load_dataset(session, ctx)
        ctx.log(f"training on {len(dataset.sequences)} sequence(s)")
        try:
            model = train_model(dataset, config, progress=ctx.progress,
                                should_stop=ctx.should_stop)
        except TrainingCancelled:
            raise JobCancelled(ctx.job_id) from None
        ctx.check()
        ctx.progress("publishing", 0.99, force=True)
        with store.staging(key) as staged:
            core_manifest = model.save(staged)
            published = store.publish(studio, name, staged, key=key, record={
                "dataset_id": ctx.params["dataset_id"],
                "dataset_hash": ctx.params["dataset_hash"],
                "config": config.to_dict(),
                "code_version": core_manifest.get("code_version"),
                "metrics": core_manifest.get("metrics", {}),
                "parameter_names": core_manifest.get("parameter_names", []),
                "parameter_ranges": core_manifest.get("input_ranges", {}),
                "created_by": ctx.params.get("requested_by"),
                "created_at": utcnow().isoformat(),
                "job_id": ctx.job_id,
            })
    else:
        ctx.log(f"version {published.number} was already published by an earlier attempt")
    version = published

    def record(session: Session) -> dict[str, Any]:
        if repo.version_for_job(session, ctx.job_id) is None:
            created = version.manifest.get("created_at")
            repo.add_version(session, ModelVersion(
                studio_id=studio, model_id=ctx.params["model_id"], number=version.number,
                job_id=ctx.job_id, dataset_id=ctx.params["dataset_id"],
                dataset_hash=ctx.params["dataset_hash"] or "", manifest=version.manifest,
                created_at=datetime.fromisoformat(created) if created else utcnow(),
            ))
        return {"model": name, "version": version.number,
                "metrics": version.manifest.get("metrics", {})}

    return record
