"""Datasets: sequences added from uploads (or a whole bundle) and ingested by a job.

Ingest reads every sequence with the core's readers (``clothlayer.formats``), which validate it
(NaN, topology changes, unsafe or truncated archives, implausible units...), and writes the
canonical arrays (``write_sequence_npz``). It is all or nothing: if any sequence of the request is
refused, the job fails listing every problem with its file and frame, and no sequence of it is
stored — a bad sequence never reaches a model.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.db import utcnow
from app.errors import AppError, Conflict, InvalidRequest, NotFound
from app.models import Dataset, DatasetSequence, Job
from app.queue import JobQueue
from app.repositories import datasets as repo
from app.repositories import uploads as uploads_repo
from app.repositories.scope import Scope
from app.schemas import DatasetCreate, SequenceCreate
from app.services import jobs, uploads
from app.services.jobs import JobContext, Recorder, handler
from app.settings import Settings
from models_store import sha256_file

CLOTHING_SUFFIXES = {"zip": ".zip", "tar": ".tar", "npz": ".npz", "pc2": ".pc2"}


class IngestRejected(AppError):
    """One or more sequences were refused; ``detail`` lists each problem."""

    status_code = 422
    code = "invalid_data"


def create_dataset(session: Session, scope: Scope, data: DatasetCreate) -> Dataset:
    if repo.dataset_by_name(session, scope.studio_id, data.name) is not None:
        raise Conflict(f"a dataset named {data.name!r} already exists")
    return repo.add_dataset(session, Dataset(
        studio_id=scope.studio_id, name=data.name, description=data.description,
    ))


def get_dataset(session: Session, scope: Scope, dataset_id: str) -> Dataset:
    dataset = repo.get_dataset(session, scope, dataset_id)
    if dataset is None:
        raise NotFound(f"no dataset {dataset_id!r}")
    return dataset


def list_datasets(session: Session, scope: Scope) -> list[Dataset]:
    return repo.list_datasets(session, scope)


def dataset_sequences(session: Session, dataset: Dataset) -> list[DatasetSequence]:
    return repo.sequences(session, dataset.id)


def content_hash(sequences: list[DatasetSequence]) -> str | None:
    """sha256 over the names and canonical-array hashes of a dataset's valid sequences."""
    valid = sorted((s.name, s.sha256 or "") for s in sequences if s.state == "valid")
    if not valid:
        return None
    h = hashlib.sha256()
    for name, digest in valid:
        h.update(f"{name}\0{digest}\n".encode())
    return h.hexdigest()


def _upload_size(session: Session, scope: Scope, settings: Settings, upload_id: str) -> int:
    path = uploads.completed_upload(session, scope, settings, upload_id)
    return path.stat().st_size


def add_sequences(
    session: Session, queue: JobQueue, scope: Scope, settings: Settings, dataset_id: str,
    items: list[SequenceCreate],
) -> tuple[Job, int]:
    """Queue the ingest of sequences from finished uploads; return the job and bytes to read."""
    dataset = get_dataset(session, scope, dataset_id)
    existing = repo.sequence_names(session, dataset.id)
    names = [item.name for item in items]
    dupes = sorted({n for n in names if names.count(n) > 1} | (set(names) & existing))
    if dupes:
        raise Conflict(f"sequence names already used in this dataset: {', '.join(dupes)}")
    total = 0
    for item in items:
        for upload_id in (item.clothing_upload_id, item.body_upload_id, item.rest_mesh_upload_id):
            if upload_id is not None:
                total += _upload_size(session, scope, settings, upload_id)
    job = jobs.create_job(session, queue, studio_id=dataset.studio_id, kind="ingest", params={
        "dataset_id": dataset.id, "sequences": [item.model_dump() for item in items],
    })
    return job, total


def add_bundle(
    session: Session, queue: JobQueue, scope: Scope, settings: Settings, dataset_id: str,
    upload_id: str,
) -> tuple[Job, int]:
    dataset = get_dataset(session, scope, dataset_id)
    size = _upload_size(session, scope, settings, upload_id)
    job = jobs.create_job(session, queue, studio_id=dataset.studio_id, kind="ingest", params={
        "dataset_id": dataset.id, "bundle_upload_id": upload_id,
    })
    return job, size


# --- the ingest job (runs in a worker) ------

@contextlib.contextmanager
def _named(path: Path, filename: str) -> Iterator[Path]:
    """The upload under a name with the right extension (the core's readers go by extension)."""
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        target = Path(tmp) / filename
        try:
            os.link(path, target)
        except OSError:
            os.symlink(path, target)
        yield target


def _upload_path(session: Session, ctx: JobContext, upload_id: str) -> tuple[Path, str]:
    upload = uploads_repo.get_upload(session, Scope(ctx.studio_id), upload_id)
    if upload is None or upload.state != "complete":
        raise NotFound(f"no finished upload {upload_id!r}")
    return uploads.final_path(ctx.settings, upload), upload.filename


def _clothing_name(spec: dict[str, Any], filename: str) -> str:
    fmt = spec.get("format")
    if fmt is None:
        lower = filename.lower()
        for suffix in (".tar.gz", ".tgz", ".zip", ".tar", ".npz", ".pc2"):
            if lower.endswith(suffix):
                return f"clothing{suffix}"
        raise InvalidRequest(
            f"cannot tell the format of {filename or 'the clothing upload'!r}: give 'format' "
            "or upload with a filename ending in .zip, .tar, .npz or .pc2"
        )
    return f"clothing{CLOTHING_SUFFIXES[fmt]}"


def _read_spec(session: Session, ctx: JobContext, spec: dict[str, Any]) -> Any:
    from clothlayer import formats
    from clothlayer.sequence import Sequence

    clothing_path, clothing_filename = _upload_path(session, ctx, spec["clothing_upload_id"])
    body_path, _ = _upload_path(session, ctx, spec["body_upload_id"])
    with contextlib.ExitStack() as stack:
        rest = None
        if spec.get("rest_mesh_upload_id"):
            rest_path, rest_name = _upload_path(session, ctx, spec["rest_mesh_upload_id"])
            suffix = Path(rest_name).suffix or ".obj"
            rest = str(stack.enter_context(_named(rest_path, f"rest{suffix}")))
        cloth_file = stack.enter_context(
            _named(clothing_path, _clothing_name(spec, clothing_filename))
        )
        clothing = formats.read_mesh_sequence(
            cloth_file, fps=spec.get("fps"), units=spec.get("units", "m"),
            up_axis=spec.get("up_axis", "z"), rest_mesh=rest,
        )
        body = formats.read_body(stack.enter_context(_named(body_path, "body.npz")))
    return Sequence(name=spec["name"], clothing=clothing, body=body,
                    parameters=dict(spec.get("parameters") or {}))


def _problem(name: str, exc: Exception) -> dict[str, Any]:
    to_dict = getattr(exc, "to_dict", None)
    if callable(to_dict):
        return {"sequence": name, **to_dict()}
    if isinstance(exc, AppError):
        return {"sequence": name, "message": str(exc.detail)}
    raise exc


@handler("ingest")
def ingest(ctx: JobContext) -> Recorder:
    from clothlayer import formats
    from clothlayer.errors import ClothlayerError

    with ctx.reading() as session:
        dataset = repo.get_dataset(session, Scope(ctx.studio_id), ctx.params["dataset_id"])
        if dataset is None:
            raise NotFound("the dataset was deleted")
        dataset_id, studio_id = dataset.id, dataset.studio_id
    out_dir = ctx.settings.sequences_dir / studio_id / dataset_id
    out_dir.mkdir(parents=True, exist_ok=True)
    problems: list[dict[str, Any]] = []
    loaded: list[Any] = []
    ctx.progress("reading", 0.0, force=True)
    if "bundle_upload_id" in ctx.params:
        try:
            with ctx.reading() as session:
                path, _ = _upload_path(session, ctx, ctx.params["bundle_upload_id"])
            with _named(path, "bundle.zip") as named:
                loaded = list(formats.read_bundle(named).sequences)
        except (ClothlayerError, AppError) as exc:
            problems.append(_problem("<bundle>", exc))
    else:
        specs = ctx.params["sequences"]
        for i, spec in enumerate(specs):
            ctx.check()
            ctx.progress("reading", i / max(len(specs), 1))
            try:
                with ctx.reading() as session:
                    loaded.append(_read_spec(session, ctx, spec))
            except (ClothlayerError, AppError) as exc:
                problems.append(_problem(spec["name"], exc))
    if problems:
        raise IngestRejected({"message": f"{len(problems)} sequence(s) refused; nothing was "
                              "stored", "problems": problems})
    written: list[tuple[Any, Path, str]] = []
    try:
        for i, seq in enumerate(loaded):
            ctx.check()
            ctx.progress("writing", i / max(len(loaded), 1))
            final = out_dir / f"{_new_id()}.npz"
            tmp = out_dir / f".{final.stem}.tmp.npz"
            formats.write_sequence_npz(tmp, seq)
            os.replace(tmp, final)
            written.append((seq, final, sha256_file(final)))
    except BaseException:
        _remove([p for _, p, _ in written])
        raise

    def record(session: Session) -> dict[str, Any]:
        try:
            taken = repo.sequence_names(session, dataset_id)
            clash = [{"sequence": s.name, "message": "name already used in the dataset",
                      "field": "name", "value": s.name} for s, _, _ in written if s.name in taken]
            if clash:
                raise IngestRejected({"message": "sequence names already used; nothing was "
                                      "stored", "problems": clash})
            rows = []
            for seq, final, digest in written:
                rows.append(repo.add_sequence(session, DatasetSequence(
                    id=final.stem, studio_id=studio_id, dataset_id=dataset_id, name=seq.name,
                    state="valid", ingest_job_id=ctx.job_id, created_at=utcnow(),
                    canonical_path=str(final.relative_to(ctx.settings.sequences_dir)),
                    sha256=digest, n_frames=int(seq.clothing.n_frames),
                    n_vertices=int(seq.clothing.n_vertices),
                    source={"parameters": dict(seq.parameters)},
                )))
        except BaseException:
            _remove([p for _, p, _ in written])
            raise
        return {"dataset_id": dataset_id, "sequences": [r.id for r in rows],
                "names": [r.name for r in rows]}

    return record


def _remove(paths: list[Path]) -> None:
    for path in paths:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _new_id() -> str:
    from app.models import new_id

    return new_id()


def canonical_path(settings: Settings, sequence: DatasetSequence) -> Path:
    if sequence.canonical_path is None:
        raise Conflict(f"sequence {sequence.name!r} has no canonical arrays")
    return settings.sequences_dir / sequence.canonical_path


def get_sequence(session: Session, scope: Scope, sequence_id: str) -> DatasetSequence:
    seq = repo.get_sequence(session, scope, sequence_id)
    if seq is None or seq.state != "valid":
        raise NotFound(f"no sequence {sequence_id!r}")
    return seq
