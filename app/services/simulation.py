"""Simulated datasets: garments simulated on a moving Anny body by a ``simulate`` job (issue 5).

The garment is a procedural skirt, dress, T-shirt or trousers (``garment``); the motion is
Anny's procedural walk or an uploaded BVH clip (``motion.bvh_upload_id``). The request is
checked before anything is queued: material presets and parameter values
(``clothlayer.simulation.material``, which imports neither torch nor newton at module level),
sizes (the schema's bounds, then the garment's own ratios and ranges,
``clothlayer.garment_sizes.check_size``) and solver settings, the body model's name, and for a
BVH clip the upload (the studio's, complete), the file (``clothlayer.bvh.parse_bvh``, numpy
only) and the window ``start_frame`` + ``frames`` against the clip's length once resampled to
``fps``. Body shape names and the clip's joints need the body model (torch), so the job checks
them. The job simulates every material x size with ``clothlayer.simulation.simulate_dataset``
and stores each sequence as a canonical sequence of the dataset with its ``material`` / ``fit``
parameters, its material and its simulation report (penetration, stretch) in its metadata; a
simulation that explodes fails the job, the error naming the sequence and the frame, and
nothing is stored. Cancellation is checked after every simulated frame.
"""

from __future__ import annotations

import itertools
from typing import Any

from sqlalchemy.orm import Session

from app.errors import NotFound
from app.models import Dataset, Job
from app.queue import JobQueue
from app.repositories import datasets as repo
from app.repositories.scope import Scope
from app.schemas import DatasetCreate, SimulatedDatasetCreate, WalkMotion
from app.services import datasets, jobs, uploads
from app.services.jobs import JobContext, Recorder, handler
from app.settings import Settings

#: Defaults of the BVH-only motion fields.
BVH_DEFAULTS: dict[str, Any] = {"start_frame": 0, "units": "cm"}


def _materials(specs: list[str | dict[str, Any]]) -> list[Any]:
    """The core's ``Material`` of each spec; a bad one raises naming ``materials[i]...``."""
    from clothlayer.errors import ValidationError
    from clothlayer.simulation import material

    out = []
    for i, spec in enumerate(specs):
        try:
            out.append(material(spec))
        except ValidationError as exc:
            # "material.density" -> "materials[1].density"; "material" -> "materials[1]"
            field = f"materials[{i}]" + (exc.field or "material").removeprefix("material")
            raise ValidationError(exc.message, field=field, value=exc.value) from None
    return out


def _sizes(garment: str, sizes: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Each size completed with the garment's defaults; a bad one raises naming
    ``sizes[i].<ratio>``."""
    from clothlayer.errors import ValidationError
    from clothlayer.garment_sizes import check_size

    out = []
    for i, size in enumerate(sizes):
        try:
            out.append(check_size(garment, {k: v for k, v in size.items() if v is not None}))
        except ValidationError as exc:
            field = f"sizes[{i}]" + (exc.field or "").removeprefix("fit")
            raise ValidationError(exc.message, field=field, value=exc.value) from None
    return out


def _check_window(n_frames: int, fps: float, start: int, frames: int, clip_frames: int,
                  clip_fps: float, filename: str, field: str = "motion") -> None:
    """Refuse a window ``[start, start + frames)`` beyond the resampled clip, naming
    ``<field>.start_frame`` or ``<field>.frames`` (``motions[2].frames``) and the clip's
    length."""
    from clothlayer.errors import ValidationError

    if start + frames <= n_frames:
        return
    key, value = ("start_frame", start) if start >= n_frames else ("frames", frames)
    raise ValidationError(
        f"the clip has {n_frames} frames at {fps:g} fps ({clip_frames} at its own "
        f"{clip_fps:g} fps): frames {start}-{start + frames - 1} do not fit",
        file=filename, field=f"{field}.{key}", value=value)


def _motion_params(session: Session, scope: Scope, settings: Settings, motion: WalkMotion,
                   field: str = "motion") -> dict[str, Any]:
    """The job's parameters of one motion; a BVH clip is checked first (upload, file, window).
    Errors name ``field`` (``motion`` or ``motions[i]``)."""
    from clothlayer.bvh import parse_bvh, resampled_length
    from clothlayer.errors import ClothlayerError, ValidationError

    # ``mirror`` is recorded when asked for (a ``motion`` without it stores what it did before)
    mirror = {"mirror": True} if motion.mirror else {}
    bvh_only = [k for k in BVH_DEFAULTS if getattr(motion, k) is not None]
    if motion.bvh_upload_id is None:
        if bvh_only:
            raise ValidationError(f"{bvh_only[0]} is for a BVH clip: give bvh_upload_id too",
                                  field=f"{field}.{bvh_only[0]}",
                                  value=getattr(motion, bvh_only[0]))
        # as before BVH clips
        return {**motion.model_dump(include={"frames", "fps", "speed"}), **mirror}
    if "speed" in motion.model_fields_set:
        raise ValidationError("speed is for the procedural walk; a BVH clip moves at its own",
                              field=f"{field}.speed", value=motion.speed)
    params = {**BVH_DEFAULTS, **motion.model_dump(exclude={"speed", "mirror"},
                                                  exclude_none=True), **mirror}
    data, filename = uploads.bvh_upload(session, scope, settings, motion.bvh_upload_id,
                                        field=f"{field}.bvh_upload_id")
    try:
        clip = parse_bvh(data)
    except ClothlayerError as exc:
        raise uploads.named_after_upload(exc, filename) from None
    n = clip.frames.shape[0]
    resampled = resampled_length(n, clip.fps, motion.fps)
    _check_window(resampled, motion.fps, params["start_frame"], motion.frames, n, clip.fps,
                  filename, field)
    return params


#: Most frames one request may simulate: cases (materials x sizes) x the sum over motions of
#: (frames + preroll_frames), the preroll being simulated too. The solver runs on one core
#: (warp's CPU kernels are single-threaded): the default 16 x 48 = 768-vertex skirt on
#: ``anny:anny`` at 10 substeps x 5 iterations took 0.37 s per frame here (20 frames, on 2
#: cores under load 3.9), so 4000 frames is about 25 minutes of a worker: one request cannot
#: hold it for hours (larger sets: several requests). More substeps or iterations, or a
#: subdivided T-shirt, cost more per frame; the cap does not weigh them.
MAX_SIMULATED_FRAMES = 4000


def _motion_suffix(i: int, motion: dict[str, Any]) -> str:
    """``_walk1``, ``_bvh2``, ``_bvh2_mirror``: the motion in a sequence's name (a BVH window
    by its index in ``motions``)."""
    kind = (f"walk{motion['speed']:g}" if motion.get("bvh_upload_id") is None
            else f"bvh{i}")
    return f"_{kind}" + ("_mirror" if motion.get("mirror") else "")


def _request_motions(session: Session, scope: Scope, settings: Settings,
                     data: SimulatedDatasetCreate) -> tuple[str, list[dict[str, Any]]]:
    """The job's motion parameters, ``("motion", [one])`` or ``("motions", [...])``, each
    checked; one fps for all, distinct sequence names, and the cost cap."""
    from clothlayer.errors import ValidationError

    if data.motions is None:
        key, given = "motion", [data.motion]
        fields = ["motion"]
    else:
        if "motion" in data.model_fields_set:
            raise ValidationError("give either motion or motions, not both", field="motions")
        key, given = "motions", data.motions
        fields = [f"motions[{i}]" for i in range(len(given))]
    # the sequences of one dataset share one frame rate (a BVH clip is resampled to it):
    # a mix is refused rather than resampled behind the studio's back
    for i, m in enumerate(given):
        if m.fps != given[0].fps:
            raise ValidationError(f"all motions share one fps; motions[0] has {given[0].fps:g}",
                                  field=f"{fields[i]}.fps", value=m.fps)
    total = len(data.materials) * len(data.sizes) * sum(m.frames + data.preroll_frames
                                                        for m in given)
    if total > MAX_SIMULATED_FRAMES:
        raise ValidationError(
            f"{len(data.materials)} material(s) x {len(data.sizes)} size(s) x the motions' "
            f"frames (each with {data.preroll_frames} preroll frames) is {total} simulated "
            f"frames; at most {MAX_SIMULATED_FRAMES} per request", field=key, value=total)
    out = [_motion_params(session, scope, settings, m, f) for m, f in zip(given, fields,
                                                                           strict=True)]
    if key == "motions":  # a new field: each entry says whether it is mirrored
        out = [{**m, "mirror": m.get("mirror", False)} for m in out]
    suffixes = [_motion_suffix(i, m) for i, m in enumerate(out)]
    for i, suffix in enumerate(suffixes):
        if suffix in suffixes[:i]:
            raise ValidationError(f"the same motion as motions[{suffixes.index(suffix)}]",
                                  field=fields[i], value=suffix.lstrip("_"))
    return key, out


def create_simulated_dataset(
    session: Session, queue: JobQueue, scope: Scope, settings: Settings,
    data: SimulatedDatasetCreate,
) -> tuple[Dataset, Job]:
    """Create the dataset and queue its ``simulate`` job (refusing a bad request first)."""
    _materials(data.materials)
    _sizes(data.garment, [s.model_dump() for s in data.sizes])
    datasets.check_body_model(data.body_model)
    key, motions = _request_motions(session, scope, settings, data)
    dataset = datasets.create_dataset(session, scope, DatasetCreate(
        name=data.name, description=data.description))
    job = jobs.create_job(session, queue, studio_id=dataset.studio_id, kind="simulate", params={
        "dataset_id": dataset.id,
        **data.model_dump(exclude={"name", "description", "motion", "motions"}),
        # one motion as before (the job names its sequences as before); several: a list
        key: motions[0] if key == "motion" else motions,
    })
    return dataset, job


def _job_motion(ctx: JobContext, body: Any, motion: dict[str, Any], field: str = "motion"
                ) -> tuple[Any, Any, str]:
    """Pose ``(T, J, 3)``, translation ``(T, 3)`` and a description of one motion of the job,
    mirrored left-right when asked (``clothlayer.motion.mirror``, as the CLI's ``--mirror``)."""
    from clothlayer.motion import WalkParameters, mirror, walk

    frames, fps = motion["frames"], motion["fps"]
    if motion.get("bvh_upload_id") is None:
        pose, translation = walk(body.joint_names, frames, fps,
                                 WalkParameters(speed=motion["speed"]))
        moving = f"a {motion['speed']:g} m/s walk"
    else:
        from clothlayer.bvh import read_bvh, resample_motion
        from clothlayer.errors import ClothlayerError

        upload_id, start = motion["bvh_upload_id"], motion["start_frame"]
        with ctx.reading() as session:
            data, filename = uploads.bvh_upload(session, Scope(ctx.studio_id), ctx.settings,
                                                upload_id)
        try:
            raw = read_bvh(data, body=body, units=motion["units"])
            # mocap is recorded at 120 fps: resampled to the dataset's rate, then the window
            clip = resample_motion(raw, fps)
        except ClothlayerError as exc:  # e.g. joints Anny cannot be driven by
            raise uploads.named_after_upload(exc, filename) from None
        _check_window(clip.n_frames, fps, start, frames, raw.n_frames, raw.fps, filename,
                      field)
        window = slice(start, start + frames)
        pose, translation = clip.pose[window], clip.translation[window]
        moving = f"BVH clip {filename!r} from frame {start}"
    if motion.get("mirror"):
        pose, translation = mirror(body.joint_names, pose, translation)
        moving += ", mirrored left-right"
    return pose, translation, moving


def _case_name(garment: str, mi: int, size: dict[str, float]) -> str:
    """``skirt_m1_l0.45_w1.6``: garment, material index, the ratios by initial."""
    return "_".join([garment, f"m{mi}", *(f"{k[0]}{v:g}" for k, v in size.items())])


@handler("simulate")
def simulate(ctx: JobContext) -> Recorder:
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.garment_sizes import garment_fit, sized_garment
    from clothlayer.simulation import SimulationCase, SimulationExploded, simulate_dataset

    p = ctx.params
    with ctx.reading() as session:
        dataset = repo.get_dataset(session, Scope(ctx.studio_id), p["dataset_id"])
        if dataset is None:
            raise NotFound("the dataset was deleted")
        dataset_id, studio_id, name = dataset.id, dataset.studio_id, dataset.name
    ctx.progress("preparing", 0.0, force=True)
    materials = _materials(p["materials"])
    body = load_body_model(p["body_model"])
    shape = dict(p.get("shape") or {})
    body.shape_vector(shape)  # unknown names, values outside [0, 1]: the job fails naming them
    # a job of one ``motion`` (and those queued before ``motions``) keeps its sequence names
    several = "motions" in p
    motions: list[dict[str, Any]] = p["motions"] if several else [p["motion"]]
    moves = []
    for i, motion in enumerate(motions):
        pose, translation, moving = _job_motion(ctx, body, motion,
                                                f"motions[{i}]" if several else "motion")
        # (one ``motion`` could not be mirrored before: a mirrored one says so)
        suffix = (_motion_suffix(i, motion) if several
                  else "_mirror" if motion.get("mirror") else "")
        moves.append((suffix, motion, pose, translation))
        if several:
            ctx.log(f"motion {i} ({suffix.lstrip('_')}): {motion['frames']} frames of "
                    f"{moving}")
    rest = body.rest_vertices(shape)
    kind = p.get("garment", "skirt")  # jobs queued before garments had a choice: skirts
    sizes = _sizes(kind, p["sizes"])
    built = []
    for size in sizes:
        binding = sized_garment(kind, body, rest, size, n_rings=p["rings"],
                                n_around=p["around"], subdivisions=p.get("subdivisions", 0))
        built.append((size, binding, garment_fit(kind, binding, body, rest, p["around"])))
    cases, case_motion = [], {}
    for (suffix, motion, pose, translation), (mi, mat), (size, binding, fit) in (
            itertools.product(moves, enumerate(materials), built)):
        case = SimulationCase(_case_name(kind, mi, size) + suffix, binding, mat, fit=fit,
                              pose=pose, translation=translation)
        cases.append(case)
        case_motion[case.name] = motion
    what = (f"{motions[0]['frames']} frames of {moving}" if not several
            else f"{len(motions)} motions")
    ctx.log(f"simulating {len(cases)} sequence(s) of {what} on {body.name} "
            f"({cases[0].garment.n_vertices} cloth vertices)")

    def progress(case: str, fraction: float) -> None:
        ctx.check()
        ctx.progress("simulating", fraction, force=True)
        if case != "done":
            ctx.log(f"simulating {case}")

    index = {c.name: i for i, c in enumerate(cases)}

    def on_frame(case: str, frame: int, n_frames: int) -> None:
        # cancellation takes effect within a sequence; both calls are throttled (0.2 s)
        ctx.check()
        # (preroll frames come with negative indices: progress stays at the case's start)
        ctx.progress("simulating", (index[case] + max(frame + 1, 0) / n_frames) / len(cases))

    # the varying groups are the regression inputs (as the CLI records them)
    groups = [g for g, n in (("material", len(materials)), ("fit", len(sizes))) if n > 1]
    try:
        sim = simulate_dataset(
            body, cases, shape=shape, fps=motions[0]["fps"],
            substeps=p["substeps"], iterations=p["iterations"],
            preroll_frames=p["preroll_frames"], parameters=groups or ("material", "fit"),
            name=name, progress=progress, on_frame=on_frame,
        )
    except SimulationExploded as exc:
        ctx.log(f"{exc.file}: simulation exploded at frame {exc.frame}: {exc.message}", "error")
        raise
    by_name = {c.name: c for c in cases}
    ready = []
    for seq in sim.dataset.sequences:
        report = sim.reports[seq.name]
        ctx.log(f"{seq.name}: penetration max {report['penetration_mm_max']:.1f} mm (mean "
                f"{report['penetration_mm_mean']:.1f}), {100 * report['inside_fraction_mean']:.2f}"
                f" % of cloth vertices inside on average, stretch {report['stretch_min']:.2f}-"
                f"{report['stretch_max']:.2f}, {report['seconds']:.1f} s")
        case = by_name[seq.name]
        ready.append((seq, {
            "body": "simulated", "body_model": body.name, "material": case.material.to_dict(),
            "fit": dict(case.fit), "motion": dict(case_motion[seq.name]),
            "simulation": _json_ready(report),
        }))
    return datasets.store_sequences(ctx, dataset_id, studio_id, ready)


def _json_ready(value: Any) -> Any:
    """Reports hold numpy scalars and tuples; the JSON column wants plain data."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if hasattr(value, "item"):
        return value.item()
    return value
