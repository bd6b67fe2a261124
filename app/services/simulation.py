"""Simulated datasets: garments simulated on a walking Anny body by a ``simulate`` job (issue 5).

The garment is a procedural skirt, dress, T-shirt or trousers (``garment``). The request is
checked before anything is queued: material presets and parameter values
(``clothlayer.simulation.material``, which imports neither torch nor newton at module level),
sizes (the schema's bounds, then the garment's own ratios and ranges,
``clothlayer.garment_sizes.check_size``) and solver settings, the body model's name. Body
shape names need the body model (torch), so the job checks them. The job simulates every
material x size with ``clothlayer.simulation.simulate_dataset`` and stores each sequence as a
canonical sequence of the dataset with its ``material`` / ``fit`` parameters, its material and
its simulation report (penetration, stretch) in its metadata; a simulation that explodes fails
the job, the error naming the sequence and the frame, and nothing is stored.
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
from app.schemas import DatasetCreate, SimulatedDatasetCreate
from app.services import datasets, jobs
from app.services.jobs import JobContext, Recorder, handler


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


def create_simulated_dataset(
    session: Session, queue: JobQueue, scope: Scope, data: SimulatedDatasetCreate,
) -> tuple[Dataset, Job]:
    """Create the dataset and queue its ``simulate`` job (refusing a bad request first)."""
    _materials(data.materials)
    _sizes(data.garment, [s.model_dump() for s in data.sizes])
    datasets.check_body_model(data.body_model)
    dataset = datasets.create_dataset(session, scope, DatasetCreate(
        name=data.name, description=data.description))
    job = jobs.create_job(session, queue, studio_id=dataset.studio_id, kind="simulate", params={
        "dataset_id": dataset.id,
        **data.model_dump(exclude={"name", "description"}),
    })
    return dataset, job


def _case_name(garment: str, mi: int, size: dict[str, float]) -> str:
    """``skirt_m1_l0.45_w1.6``: garment, material index, the ratios by initial."""
    return "_".join([garment, f"m{mi}", *(f"{k[0]}{v:g}" for k, v in size.items())])


@handler("simulate")
def simulate(ctx: JobContext) -> Recorder:
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.garment_sizes import garment_fit, sized_garment
    from clothlayer.motion import WalkParameters, walk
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
    motion = p["motion"]
    pose, translation = walk(body.joint_names, motion["frames"], motion["fps"],
                             WalkParameters(speed=motion["speed"]))
    rest = body.rest_vertices(shape)
    kind = p.get("garment", "skirt")  # jobs queued before garments had a choice: skirts
    sizes = _sizes(kind, p["sizes"])
    built = []
    for size in sizes:
        binding = sized_garment(kind, body, rest, size, n_rings=p["rings"],
                                n_around=p["around"], subdivisions=p.get("subdivisions", 0))
        built.append((size, binding, garment_fit(kind, binding, body, rest, p["around"])))
    cases = [SimulationCase(_case_name(kind, mi, size), binding, mat, fit=fit)
             for (mi, mat), (size, binding, fit) in itertools.product(enumerate(materials),
                                                                      built)]
    ctx.log(f"simulating {len(cases)} sequence(s) of {motion['frames']} frames on "
            f"{body.name} ({cases[0].garment.n_vertices} cloth vertices)")

    def progress(case: str, fraction: float) -> None:
        ctx.check()  # cancellation takes effect between sequences
        ctx.progress("simulating", fraction, force=True)
        if case != "done":
            ctx.log(f"simulating {case}")

    # the varying groups are the regression inputs (as the CLI records them)
    groups = [g for g, n in (("material", len(materials)), ("fit", len(sizes))) if n > 1]
    try:
        sim = simulate_dataset(
            body, cases, shape=shape, pose=pose, translation=translation, fps=motion["fps"],
            substeps=p["substeps"], iterations=p["iterations"],
            preroll_frames=p["preroll_frames"], parameters=groups or ("material", "fit"),
            name=name, progress=progress,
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
            "fit": dict(case.fit), "simulation": _json_ready(report),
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
