"""Synthesis: a model version, a body shape, a motion and semantic parameters → a sequence.

Every synthesis runs in a worker (the web layer never imports torch). Requests with at most
``sync_max_frames`` frames are *synchronous* for the caller: the API queues the job on the
``synthesis`` queue and waits up to ``sync_wait_seconds`` for it; longer requests (or a slow
queue) answer 202 with the job. Results are stored as NPZ; other formats are converted from it on
first download.
"""

from __future__ import annotations

import contextlib
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app.errors import InvalidRequest, NotFound
from app.files import files_for
from app.models import ClothingModelRecord, Job, ModelVersion, SynthesisResultRecord
from app.queue import JobQueue
from app.repositories import models as repo
from app.repositories.scope import Scope
from app.schemas import SynthesisCreate
from app.services import datasets, jobs, training, uploads
from app.services.jobs import JobContext, Recorder, handler
from app.settings import Settings
from models_store import ModelStore


def _motion_frames(session: Session, scope: Scope, settings: Settings,
                   request: SynthesisCreate) -> int | None:
    """Frames of the requested motion when known without parsing files (None otherwise)."""
    motion = request.motion
    given = {"arrays": motion.arrays, "bvh_upload_id": motion.bvh_upload_id,
             "sequence_id": motion.sequence_id, "walk": motion.walk}
    named = [k for k, v in given.items() if v is not None]
    if len(named) != 1:
        raise InvalidRequest({
            "message": "motion needs exactly one of 'arrays', 'bvh_upload_id', 'sequence_id', "
                       f"'walk' (given: {', '.join(named) or 'none'})",
            "field": f"motion.{named[1]}" if len(named) > 1 else "motion",
            "value": named,
        })
    if motion.walk is not None:
        return motion.walk.frames
    if motion.arrays is not None:
        if len(motion.arrays.pose) != len(motion.arrays.translation):
            raise InvalidRequest(
                f"motion.arrays: pose has {len(motion.arrays.pose)} frames but translation has "
                f"{len(motion.arrays.translation)}"
            )
        return len(motion.arrays.pose)
    if motion.sequence_id is not None:
        return datasets.get_sequence(session, scope, motion.sequence_id).n_frames
    uploads.completed_upload(session, scope, settings, motion.bvh_upload_id or "")
    return None


def _check_parameters(version: ModelVersion, request: SynthesisCreate) -> None:
    """Refuse parameter names the model was not trained with (names come from its manifest)."""
    known = version.manifest.get("parameter_names")
    if known is None:
        return
    unknown = sorted(set(request.parameters) - set(known))
    if unknown:
        raise InvalidRequest({
            "message": f"unknown semantic parameter(s): {', '.join(unknown)}",
            "field": f"parameters.{unknown[0]}", "known": list(known),
        })


def request_synthesis(
    session: Session, queue: JobQueue, store: ModelStore, scope: Scope, settings: Settings,
    name: str, ref: str, request: SynthesisCreate,
) -> tuple[Job, bool]:
    """Queue a synthesis job; return it and whether the caller should wait for it."""
    record = training.get_model(session, scope, name)
    version = training.resolve_version(session, store, record, ref)
    _check_parameters(version, request)
    frames = _motion_frames(session, Scope(record.studio_id), settings, request)
    job = jobs.create_job(session, queue, studio_id=record.studio_id, kind="synthesize", params={
        "version_id": version.id, "model": record.name, "version": version.number,
        "request": request.model_dump(mode="json"),
    })
    return job, frames is not None and frames <= settings.sync_max_frames


def get_result(session: Session, scope: Scope, result_id: str) -> SynthesisResultRecord:
    result = repo.get_result(session, scope, result_id)
    if result is None:
        raise NotFound(f"no result {result_id!r}")
    return result


def result_for_job(session: Session, job: Job) -> SynthesisResultRecord | None:
    return repo.result_for_job(session, job.id)


def result_version(
    session: Session, result: SynthesisResultRecord
) -> tuple[ClothingModelRecord, ModelVersion]:
    version = repo.get_version_by_id(session, result.model_version_id)
    assert version is not None
    record = repo.get_model_by_id(session, version.model_id)
    assert record is not None
    return record, version


#: A result's files: the clothing, the body when the request asked for it (downloads carry
#: it then), else the body kept for the dashboard's preview only.
CLOTHING_FILE, BODY_FILE, PREVIEW_BODY_FILE = "clothing.npz", "body.npz", "preview-body.npz"


def result_key(result: SynthesisResultRecord, name: str) -> str:
    """The storage key of one of a result's files (``results/<studio>/<id>/<name>``)."""
    return f"results/{result.studio_id}/{result.id}/{name}"


def result_dir(settings: Settings, result: SynthesisResultRecord) -> Path:
    """A local folder with the result's NPZ files (clothing, and body or preview body when
    stored): the result's own folder, or on S3 the copies fetched once into the cache."""
    files = files_for(settings)
    if files.local_file(result_key(result, CLOTHING_FILE)) is None:
        for name in (CLOTHING_FILE, BODY_FILE, PREVIEW_BODY_FILE):
            with contextlib.suppress(FileNotFoundError):
                files.local(result_key(result, name))
    return files.local_path(result_key(result, CLOTHING_FILE)).parent


# --- the synthesis job ------

_MODEL_CACHE: OrderedDict[tuple[str, str, int], Any] = OrderedDict()
_MODEL_CACHE_SIZE = 8
_MODEL_LOCK = threading.Lock()


def _load_model(store: ModelStore, studio: str, name: str, number: int) -> Any:
    """A worker keeps recent models in memory; each is checksum-verified when first loaded."""
    from clothlayer.model import ClothingModel

    key = (studio, name, number)
    with _MODEL_LOCK:
        if key in _MODEL_CACHE:
            _MODEL_CACHE.move_to_end(key)
            return _MODEL_CACHE[key]
    model = ClothingModel.load(store.version_dir(studio, name, number))
    with _MODEL_LOCK:
        _MODEL_CACHE[key] = model
        while len(_MODEL_CACHE) > _MODEL_CACHE_SIZE:
            _MODEL_CACHE.popitem(last=False)
    return model


def _motion(session: Session, ctx: JobContext, motion: dict[str, Any], model_fps: float,
            body_model: str) -> tuple[Any, Any, float]:
    import numpy as np

    scope = Scope(ctx.studio_id)
    if motion.get("arrays") is not None:
        arrays = motion["arrays"]
        return (np.asarray(arrays["pose"], dtype=np.float64),
                np.asarray(arrays["translation"], dtype=np.float64),
                float(motion.get("fps") or arrays.get("fps") or 30.0))
    if motion.get("sequence_id") is not None:
        from clothlayer import formats

        row = datasets.get_sequence(session, scope, motion["sequence_id"])
        seq = formats.read_sequence_npz(datasets.canonical_path(ctx.settings, row))
        if seq.body.pose is None:
            raise InvalidRequest(f"sequence {row.name!r} has no body pose to reuse")
        return seq.body.pose, seq.body.translation, float(motion.get("fps") or seq.clothing.fps)
    if motion.get("walk") is not None:
        from clothlayer.body import load_body_model
        from clothlayer.motion import WalkParameters, walk

        options = dict(motion["walk"])
        frames = int(options.pop("frames"))
        fps = float(motion.get("fps") or model_fps)
        pose, translation = walk(load_body_model(body_model).joint_names, frames, fps,
                                 WalkParameters(**options))
        return pose, translation, fps
    from clothlayer.errors import ClothlayerError
    from clothlayer.motion import read_bvh, resample_motion

    # mocap is recorded at 120 fps: resampled to the requested rate, by default the model's
    data, filename = uploads.bvh_upload(session, scope, ctx.settings, motion["bvh_upload_id"])
    try:
        bvh = resample_motion(read_bvh(data), float(motion.get("fps") or model_fps))
    except ClothlayerError as exc:
        raise uploads.named_after_upload(exc, filename) from None
    return bvh.pose, bvh.translation, bvh.fps


@handler("synthesize")
def synthesize(ctx: JobContext) -> Recorder:
    from app.models import new_id
    from clothlayer import formats
    from clothlayer.synthesis import synthesize as core_synthesize

    with ctx.reading() as session:
        existing = repo.result_for_job(session, ctx.job_id)
        if existing is not None:
            done = {"result_id": existing.id, "warnings": existing.warnings,
                    "quality": existing.quality}
            return lambda _session: done
        version = repo.get_version_by_id(session, ctx.params["version_id"])
        if version is None:
            raise NotFound("the model version is gone")
        version_id, number = version.id, version.number
        request = ctx.params["request"]
    store: ModelStore = ctx.runtime.store
    ctx.progress("loading model", 0.1, force=True)
    model = _load_model(store, ctx.studio_id, ctx.params["model"], number)
    with ctx.reading() as session:
        pose, translation, fps = _motion(session, ctx, request["motion"], model.fps,
                                         model.body_model)
    ctx.check()
    ctx.progress("synthesizing", 0.3)
    out = core_synthesize(model, pose=pose, translation=translation, shape=request["shape"],
                          parameters=request["parameters"], fps=fps,
                          include_body=True,  # the preview shows it when not asked for
                          extrapolation=request.get("extrapolation", "bounded"),
                          resolve_collisions=request.get("resolve_collisions", True))
    quality = out.quality.to_dict() if out.quality is not None else None
    if quality is not None:
        ctx.log(f"quality: {quality['verdict']}" + "".join(f"; {r}" for r in quality["reasons"]))
    result = SynthesisResultRecord(
        id=new_id(), studio_id=ctx.studio_id, model_version_id=version_id, job_id=ctx.job_id,
        n_frames=int(out.clothing.n_frames), n_vertices=int(out.clothing.n_vertices),
        warnings=list(out.warnings), quality=quality,
    )
    ctx.progress("writing", 0.9)
    files = files_for(ctx.settings)
    with files.tmp_dir() as tmp:  # each file written whole, then put in one step
        if out.body is not None:
            body_file = BODY_FILE if request.get("include_body", False) else PREVIEW_BODY_FILE
            formats.write_sequence(tmp / body_file, out.body)
            files.put(result_key(result, body_file), tmp / body_file)
        # the clothing last: a result whose clothing file exists is whole
        formats.write_sequence(tmp / CLOTHING_FILE, out.clothing)
        files.put(result_key(result, CLOTHING_FILE), tmp / CLOTHING_FILE)

    def record(session: Session) -> dict[str, Any]:
        repo.add_result(session, result)
        return {"result_id": result.id, "warnings": list(out.warnings), "quality": quality}

    return record

