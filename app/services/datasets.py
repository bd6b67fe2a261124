"""Datasets: sequences added from uploads (or a whole bundle) and ingested by a job.

Ingest reads every sequence with the core's readers (``clothlayer.formats``), which validate it
(NaN, topology changes, unsafe or truncated archives, implausible units...), and writes the
canonical arrays (``write_sequence_npz``). It is all or nothing: if any sequence of the request is
refused, the job fails listing every problem with its file and frame, and no sequence of it is
stored — a bad sequence never reaches a model.

Units and up axis follow one rule (``clothlayer.units``) on every path: ``"auto"`` (the default)
is detected, a declared value the data contradict fails the ingest naming the file, the frame
and the field. A garment with its body is judged against that body (``resolve_on_body``), a
bundle's clothing (converted by its manifest's declaration) the same way. Problems name files by
the uploaded file's name and the member inside it, never a path on the server.

A sequence uploaded without a body is a raw capture of the dressed person: its units and up
axis are resolved (declared or detected from the person's size, the sentence goes to the job
log), it is converted to metres Z-up, its height checked, and then — once every sequence of
the request has been read, so a bad file fails the request before minutes of fitting — the
body is estimated under the clothing (``clothlayer.estimation``) and stored as the sequence's
canonical body, with how far it pokes out of the clothing per frame in the sequence's metadata.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.db import utcnow
from app.errors import AppError, Conflict, InvalidRequest, NotFound
from app.files import files_for
from app.models import Dataset, DatasetSequence, Job
from app.queue import JobQueue
from app.repositories import datasets as repo
from app.repositories import uploads as uploads_repo
from app.repositories.scope import Scope
from app.schemas import DatasetCreate, SequencesAdd
from app.services import jobs, uploads
from app.services.jobs import JobContext, Recorder, handler
from app.settings import Settings
from models_store import sha256_file

# a .usd file may hold text or crate (usd-core tells them apart): every USD upload is stored so
CLOTHING_SUFFIXES = {"zip": ".zip", "tar": ".tar", "npz": ".npz", "pc2": ".pc2", "usd": ".usd"}

#: A body estimate whose mean share of body vertices > 5 mm outside the clothing exceeds this
#: gets a warning in the job log (issue 4's bound).
OUTSIDE_WARNING_FRACTION = 0.02

#: Job progress reached when the estimator reports each stage (its ``progress`` lines start
#: with these words); the stages' costs are roughly init 20 %, tracking 40 %, refinement 40 %.
_ESTIMATION_STAGES = {"init:": 0.2, "tracking:": 0.6, "shape:": 0.75, "smoothing:": 0.9,
                      "containment:": 0.95, "done": 1.0}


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
    return files_for(settings).size(uploads.completed_upload(session, scope, settings,
                                                             upload_id))


def estimation_options(values: dict[str, Any]) -> Any:
    """``clothlayer.estimation.EstimationOptions`` from a request's dict, refusing by name.

    Unknown options (every value a user would not set is a constant of the estimation, not an
    option) and out-of-range values raise a ``ValidationError`` whose field is
    ``estimation.<name>`` (a 422 before any job is queued). ``clothlayer.estimation`` imports
    no torch at module level, so the web layer may call this.
    """
    from clothlayer.errors import ValidationError
    from clothlayer.estimation import EstimationOptions

    defaults = EstimationOptions()
    fields = {f.name: getattr(defaults, f.name) for f in dataclasses.fields(EstimationOptions)}
    for name in sorted(values):
        if name not in fields:
            raise ValidationError(f"unknown estimation option; known: {sorted(fields)}",
                                  field=f"estimation.{name}", value=name)
    merged = {name: _checked_option(name, value, fields[name]) for name, value in values.items()}
    return EstimationOptions(**merged)


#: Estimation options that must be at least 1 (``lowpass_frames`` may be 0: no low-pass).
_AT_LEAST_ONE = ("init_iterations", "track_iterations", "refine_iterations", "threads")


def _checked_option(name: str, value: Any, default: Any) -> Any:
    """One estimation option checked against the type of its default; the value to use."""
    from clothlayer.errors import ValidationError

    field = f"estimation.{name}"
    if isinstance(default, int):
        low = 1 if name in _AT_LEAST_ONE else 0
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
            raise ValidationError(f"must be an integer >= {low}", field=field, value=value)
        return value
    # margin and hand_weight
    if not (_number(value) and math.isfinite(value) and value >= 0):
        raise ValidationError("must be a number >= 0", field=field, value=value)
    return float(value)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_body_model(name: str) -> None:
    from clothlayer.body.anny_model import parse_body_model_name
    from clothlayer.errors import ValidationError

    try:
        parse_body_model_name(name)
    except ValidationError as exc:
        raise ValidationError(exc.message, field="body_model", value=name) from None


def add_sequences(
    session: Session, queue: JobQueue, scope: Scope, settings: Settings, dataset_id: str,
    request: SequencesAdd,
) -> tuple[Job, int | None]:
    """Queue the ingest of sequences from finished uploads.

    Returns the job and the bytes it reads, or None for the size when a body is to be
    estimated (minutes of fitting: the request should not wait for it).
    """
    items = request.sequences
    estimate = any(item.body_upload_id is None for item in items)
    if estimate:
        check_body_model(request.body_model)
        estimation_options(request.estimation)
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
    params: dict[str, Any] = {
        "dataset_id": dataset.id, "sequences": [item.model_dump() for item in items],
    }
    if estimate:
        params.update(body_model=request.body_model, estimation=dict(request.estimation))
    job = jobs.create_job(session, queue, studio_id=dataset.studio_id, kind="ingest",
                          params=params)
    return job, None if estimate else total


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
def _named(settings: Settings, key: str, filename: str) -> Iterator[Path]:
    """The upload as a local file named with the right extension (the core's readers go by
    extension): linked from the folder, or fetched from S3, into a temporary folder."""
    files = files_for(settings)
    with files.tmp_dir() as tmp:
        target = tmp / filename
        files.materialize(key, target)
        yield target


def _upload_path(session: Session, ctx: JobContext, upload_id: str) -> tuple[str, str]:
    """The storage key and filename of a finished upload."""
    upload = uploads_repo.get_upload(session, Scope(ctx.studio_id), upload_id)
    if upload is None or upload.state != "complete":
        raise NotFound(f"no finished upload {upload_id!r}")
    return uploads.finished_key(ctx.settings, upload), upload.filename


def _clothing_name(spec: dict[str, Any], filename: str) -> str:
    fmt = spec.get("format")
    if fmt is None:
        lower = filename.lower()
        for suffix in (".tar.gz", ".tgz", ".zip", ".tar", ".npz", ".pc2"):
            if lower.endswith(suffix):
                return f"clothing{suffix}"
        if lower.endswith((".usd", ".usdc", ".usda")):
            return "clothing.usd"
        raise InvalidRequest(
            f"cannot tell the format of {filename or 'the clothing upload'!r}: give 'format' "
            "or upload with a filename ending in .zip, .tar, .npz, .pc2 or .usd/.usdc/.usda"
        )
    return f"clothing{CLOTHING_SUFFIXES[fmt]}"


@dataclass
class _Raw:
    """A bodiless sequence read and converted to metres Z-up, waiting for its body."""

    name: str
    clothing: Any
    parameters: dict[str, Any]
    metadata: dict[str, Any]


def _display_name(filename: str, upload_id: str) -> str:
    """How problems name an upload: its filename as uploaded (or its id when it had none)."""
    return os.path.basename(filename) or f"upload {upload_id}"


def _renamed(exc: Exception, names: dict[str, str]) -> Exception:
    """A core error naming server paths (the linked temporary files) renamed after the
    uploads: ``/…/tmpab12/clothing.zip/frame_0005.obj`` -> ``walk.zip/frame_0005.obj``."""
    from clothlayer.errors import ClothlayerError

    if not isinstance(exc, ClothlayerError):
        return exc

    def rename(text: str | None) -> str | None:
        if text is None:
            return None
        for path, name in names.items():
            text = text.replace(path, name)
        return text

    renamed = type(exc).__new__(type(exc))
    renamed.__dict__.update(exc.__dict__)
    renamed.file, renamed.message = rename(exc.file), rename(exc.message) or ""
    renamed.args = (renamed.message,)
    return renamed


def _read_spec(session: Session, ctx: JobContext, spec: dict[str, Any]) -> Any:
    """The sequence of one request item: a core ``Sequence``, or a :class:`_Raw` capture."""
    names: dict[str, str] = {}
    try:
        return _read_spec_files(session, ctx, spec, names)
    except Exception as exc:
        renamed = _renamed(exc, names)
        if renamed is exc:
            raise
        raise renamed from None


def _read_spec_files(session: Session, ctx: JobContext, spec: dict[str, Any],
                     names: dict[str, str]) -> Any:
    from clothlayer import formats
    from clothlayer.sequence import Sequence, to_canonical_frame
    from clothlayer.units import resolve_on_body

    def named(stack: contextlib.ExitStack, upload_id: str,
              as_name: str | Callable[[str], str]) -> tuple[Path, str]:
        key, filename = _upload_path(session, ctx, upload_id)
        shown = _display_name(filename, upload_id)
        linked = stack.enter_context(_named(ctx.settings, key, as_name(filename)
                                            if callable(as_name) else as_name))
        names[str(linked)] = shown
        own = files_for(ctx.settings).local_file(key)
        if own is not None:
            names[str(own)] = shown
        return linked, shown

    units, up_axis = spec.get("units") or "auto", spec.get("up_axis") or "auto"
    with contextlib.ExitStack() as stack:
        cloth_file, cloth_name = named(stack, spec["clothing_upload_id"],
                                       lambda f: _clothing_name(spec, f))
        if spec.get("body_upload_id") is None:
            # as stored: the units and axis are resolved on the raw positions below
            raw = formats.read_mesh_sequence(cloth_file, fps=spec.get("fps"), units="m",
                                             up_axis="z")
            return _canonical_capture(ctx, spec, dataclasses.replace(raw, source=cloth_name))
        rest = None
        if spec.get("rest_mesh_upload_id"):
            rest_file, _ = named(stack, spec["rest_mesh_upload_id"],
                                 lambda f: f"rest{Path(f).suffix or '.obj'}")
            rest = str(rest_file)
        raw = formats.read_mesh_sequence(cloth_file, fps=spec.get("fps"), units="m",
                                         up_axis="z", rest_mesh=rest)
        body_file, body_name = named(stack, spec["body_upload_id"], "body.npz")
        body = dataclasses.replace(formats.read_body(body_file), source=body_name)
    units, up_axis, message = resolve_on_body(
        raw.vertices, body.vertices, body.translation, units, up_axis, source=cloth_name)
    ctx.log(f"{spec['name']}: {message}")
    clothing = dataclasses.replace(
        raw.with_vertices(to_canonical_frame(raw.vertices, units, up_axis)), source=cloth_name)
    return Sequence(name=spec["name"], clothing=clothing, body=body,
                    parameters=dict(spec.get("parameters") or {}))


def _canonical_capture(ctx: JobContext, spec: dict[str, Any], raw: Any) -> _Raw:
    from clothlayer.sequence import check_person_height, to_canonical_frame
    from clothlayer.units import resolve_units_and_axis

    units, up_axis, message = resolve_units_and_axis(
        raw.vertices, spec.get("units") or "auto", spec.get("up_axis") or "auto",
        source=raw.source or None)
    ctx.log(f"{spec['name']}: {message}")
    clothing = raw.with_vertices(to_canonical_frame(raw.vertices, units, up_axis))
    height = check_person_height(clothing.vertices, source=clothing.source or None)
    return _Raw(spec["name"], clothing, dict(spec.get("parameters") or {}), {
        "units": units, "up_axis": up_axis, "height_m": round(height, 4),
    })


def _read_bundle(session: Session, ctx: JobContext, upload_id: str) -> list[Any]:
    """The bundle's sequences, each clothing judged on its body like a garment upload."""
    from clothlayer import formats
    from clothlayer.errors import ClothlayerError
    from clothlayer.units import resolve_on_body

    key, filename = _upload_path(session, ctx, upload_id)
    shown = _display_name(filename, upload_id)
    with _named(ctx.settings, key, "bundle.zip") as named:
        names = {str(named): shown}
        own = files_for(ctx.settings).local_file(key)
        if own is not None:
            names[str(own)] = shown
        try:
            sequences = list(formats.read_bundle(named).sequences)
            for i, seq in enumerate(sequences):
                try:
                    # converted by the manifest's declaration: does it put it on the body?
                    resolve_on_body(seq.clothing.vertices, seq.body.vertices,
                                    seq.body.translation, "m", "z",
                                    source=seq.clothing.source or None)
                except ClothlayerError as exc:
                    raise type(exc)(
                        f"{exc.message} (after converting by the manifest's units and up_axis)",
                        file=exc.file, frame=exc.frame, field=f"sequences[{i}].{exc.field}",
                        value=exc.value) from None
        except ClothlayerError as exc:
            raise _renamed(exc, names) from None
    return sequences


def _estimate(ctx: JobContext, raw: _Raw, body_model: Any, options: Any, index: int,
              count: int) -> Any:
    """Fit the body under ``raw``'s clothing: a progress-reporting, cancellable stage."""
    from clothlayer.estimation import estimate_body
    from clothlayer.sequence import Sequence

    def progress(line: str) -> None:
        ctx.log(f"{raw.name}: estimation {line}")
        done = next((f for word, f in _ESTIMATION_STAGES.items() if line.startswith(word)), 0.0)
        ctx.progress("estimating body", (index + done) / count, force=True)
        ctx.check()  # raising here stops the estimator between its stages

    ctx.check()
    ctx.progress("estimating body", index / count, force=True)
    est = estimate_body(raw.clothing, body_model, options, progress=progress, check=ctx.check)
    mean = float(est.outside_fraction.mean())
    if mean > OUTSIDE_WARNING_FRACTION:
        ctx.log(f"{raw.name}: the estimated body is more than 5 mm outside the clothing on "
                f"{100 * mean:.2f} % of its vertices on average (above "
                f"{100 * OUTSIDE_WARNING_FRACTION:.0f} %); check the capture", "warning")
    metadata = {**raw.metadata, "body": "estimated", "body_model": est.body.model,
                "estimation": {
                    "outside_fraction": [round(float(x), 6) for x in est.outside_fraction],
                    "outside_max_mm": [round(float(x), 3) for x in est.outside_max_mm],
                    "mean_outside_fraction": round(mean, 6),
                    "seconds": round(float(est.seconds), 2),
                }}
    seq = Sequence(name=raw.name, clothing=raw.clothing, body=est.body,
                   parameters=raw.parameters)
    return seq, metadata


def _problem(name: str, exc: Exception) -> dict[str, Any]:
    to_dict = getattr(exc, "to_dict", None)
    if callable(to_dict):
        return {"sequence": name, **to_dict()}
    if isinstance(exc, AppError):
        return {"sequence": name, "message": str(exc.detail)}
    raise exc


@handler("ingest")
def ingest(ctx: JobContext) -> Recorder:
    from clothlayer.errors import ClothlayerError

    with ctx.reading() as session:
        dataset = repo.get_dataset(session, Scope(ctx.studio_id), ctx.params["dataset_id"])
        if dataset is None:
            raise NotFound("the dataset was deleted")
        dataset_id, studio_id = dataset.id, dataset.studio_id
    problems: list[dict[str, Any]] = []
    loaded: list[Any] = []
    ctx.progress("reading", 0.0, force=True)
    if "bundle_upload_id" in ctx.params:
        try:
            with ctx.reading() as session:
                loaded = _read_bundle(session, ctx, ctx.params["bundle_upload_id"])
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
    ready = _estimate_bodies(ctx, loaded)
    return store_sequences(ctx, dataset_id, studio_id, ready)


def store_sequences(ctx: JobContext, dataset_id: str, studio_id: str,
                    ready: list[tuple[Any, dict[str, Any]]]) -> Recorder:
    """Write each core ``Sequence``'s canonical arrays; the recorder adds their rows.

    ``ready`` pairs each sequence with its metadata (kept in the row's ``source``, shown as the
    sequence's ``metadata``). All or nothing: on any failure, every file written is removed.
    Shared by the ingest and simulate jobs.
    """
    from clothlayer import formats
    from clothlayer.body import posed_body_mesh
    from clothlayer.errors import ValidationError

    files = files_for(ctx.settings)
    folder = f"{studio_id}/{dataset_id}"
    written: list[tuple[Any, str, str, dict[str, Any]]] = []  # seq, canonical path, sha256, ...
    stored: list[str] = []  # keys, removed again if anything fails

    def remove() -> None:
        for key in stored:
            files.delete(key)

    try:
        with files.tmp_dir() as tmp:
            for i, (seq, metadata) in enumerate(ready):
                ctx.check()
                ctx.progress("writing", i / max(len(ready), 1))
                rel = f"{folder}/{_new_id()}.npz"
                arrays = tmp / Path(rel).name
                # the body's meshes for the dashboard's preview, posed here: the web
                # process never loads the body model (torch). A preview never fails an ingest
                try:
                    body = posed_body_mesh(seq.body, seq.clothing.fps)
                except ValidationError as exc:
                    ctx.log(f"{seq.name}: no body preview ({exc})")
                else:
                    preview = body_mesh_file(arrays)
                    formats.write_sequence(preview, body)
                    stored.append(sequence_key(body_mesh_file(Path(rel)).as_posix()))
                    files.put(stored[-1], preview)
                formats.write_sequence_npz(arrays, seq)
                digest = sha256_file(arrays)
                stored.append(sequence_key(rel))
                files.put(stored[-1], arrays)
                written.append((seq, rel, digest, metadata))
    except BaseException:
        remove()
        raise

    def record(session: Session) -> dict[str, Any]:
        try:
            taken = repo.sequence_names(session, dataset_id)
            clash = [{"sequence": s.name, "message": "name already used in the dataset",
                      "field": "name", "value": s.name} for s, _, _, _ in written
                     if s.name in taken]
            if clash:
                raise IngestRejected({"message": "sequence names already used; nothing was "
                                      "stored", "problems": clash})
            rows = []
            for seq, rel, digest, metadata in written:
                rows.append(repo.add_sequence(session, DatasetSequence(
                    id=Path(rel).stem, studio_id=studio_id, dataset_id=dataset_id,
                    name=seq.name, state="valid", ingest_job_id=ctx.job_id,
                    created_at=utcnow(), canonical_path=rel,
                    sha256=digest, n_frames=int(seq.clothing.n_frames),
                    n_vertices=int(seq.clothing.n_vertices),
                    source={"parameters": dict(seq.parameters), **metadata},
                )))
        except BaseException:
            remove()
            raise
        return {"dataset_id": dataset_id, "sequences": [r.id for r in rows],
                "names": [r.name for r in rows]}

    return record


def _estimate_bodies(ctx: JobContext, loaded: list[Any]) -> list[tuple[Any, dict[str, Any]]]:
    """Every sequence with its metadata; raw captures get their estimated body here."""
    from clothlayer.errors import ClothlayerError

    raws = [item for item in loaded if isinstance(item, _Raw)]
    if not raws:
        return [(seq, {"body": "supplied"}) for seq in loaded]
    from clothlayer.body.anny_model import load_body_model

    options = estimation_options(ctx.params.get("estimation") or {})
    body_model = load_body_model(ctx.params.get("body_model", "anny:anny"))
    ctx.log(f"estimating the body of {len(raws)} sequence(s) on {body_model.name}")
    out: list[tuple[Any, dict[str, Any]]] = []
    problems: list[dict[str, Any]] = []
    for item in loaded:
        if not isinstance(item, _Raw):
            out.append((item, {"body": "supplied"}))
            continue
        try:
            out.append(_estimate(ctx, item, body_model, options, raws.index(item), len(raws)))
        except ClothlayerError as exc:
            problems.append(_problem(item.name, exc))
    if problems:
        raise IngestRejected({"message": f"{len(problems)} sequence(s) refused; nothing was "
                              "stored", "problems": problems})
    return out


def _new_id() -> str:
    from app.models import new_id

    return new_id()


def sequence_key(canonical: str) -> str:
    """The storage key of a sequence's file from its ``canonical_path`` (relative to the
    sequences' folder: ``<studio>/<dataset>/<id>.npz``)."""
    return f"sequences/{canonical}"


def canonical_path(settings: Settings, sequence: DatasetSequence) -> Path:
    """A local path of the sequence's canonical arrays, its body meshes beside it when stored
    (:func:`body_mesh_file`): the files themselves in a folder, copies fetched once on S3."""
    if sequence.canonical_path is None:
        raise Conflict(f"sequence {sequence.name!r} has no canonical arrays")
    files = files_for(settings)
    key = sequence_key(sequence.canonical_path)
    own = files.local_file(key)
    if own is not None:
        return own
    path = files.local(key)
    with contextlib.suppress(FileNotFoundError):
        files.local(sequence_key(body_mesh_file(Path(sequence.canonical_path)).as_posix()))
    return path


def body_mesh_file(canonical: Path) -> Path:
    """Where the body meshes of the sequence stored at ``canonical`` are (``<id>.body.npz``,
    a mesh-sequence ``.npz``): the dashboard previews the body from it."""
    return canonical.with_name(f"{canonical.stem}.body.npz")


def get_sequence(session: Session, scope: Scope, sequence_id: str) -> DatasetSequence:
    seq = repo.get_sequence(session, scope, sequence_id)
    if seq is None or seq.state != "valid":
        raise NotFound(f"no sequence {sequence_id!r}")
    return seq
