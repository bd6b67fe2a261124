"""Helpers of ``bench/simulated_report.py``: the simulation cache, garment descriptors, baselines.

Cache: every simulated dataset is stored as a bundle (``clothlayer.formats.write_bundle``) plus
its simulation reports as JSON under ``${CLOTHLAYER_CACHE_DIR:-~/.cache/clothlayer}/simulated/
<key>/``; the key hashes every setting that changes the simulation: the garment's arrays and
size, materials, body shape, the motion arrays, frames, fps, substeps, iterations, preroll, the
solver constants of ``clothlayer.simulation``, the newton and warp versions, a digest of the
simulation and garment code (:data:`SIMULATION_SOURCES`: a change there re-simulates) and
:data:`CACHE_VERSION` (bump it for any other reason to re-simulate). An entry is
written into a temporary folder and renamed into place, so a folder under its key is always
complete. A simulation that exploded is stored as such (``exploded.json``, no bundle), and
:func:`simulate_cached` raises the same :class:`~clothlayer.simulation.SimulationExploded`
again on reuse.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from _common import source_digest

from clothlayer.body.anny_model import AnnyBody
from clothlayer.body.skinning import skin
from clothlayer.formats import read_bundle, write_bundle
from clothlayer.garments import GarmentBinding
from clothlayer.model import ClothingModel
from clothlayer.offsets import OffsetLayer
from clothlayer.sequence import Dataset
from clothlayer.simulation import (
    CONTACT_GAP_M,
    DEFAULT_CONTACT_STIFFNESS,
    GRAVITY,
    PinMode,
    SimulationCase,
    SimulationExploded,
    simulate_dataset,
)
from clothlayer.typed import FloatArray

#: Bump to invalidate every cached simulation (e.g. after a solver change newton's version
#: does not show).
CACHE_VERSION = 1
#: The library code a simulation's result depends on (part of the cache key).
SIMULATION_SOURCES = ("clothlayer/simulation.py", "clothlayer/garments.py",
                      "clothlayer/garment_sizes.py", "clothlayer/body/anny_model.py",
                      "clothlayer/body/skinning.py")


def cache_root() -> Path:
    """``${CLOTHLAYER_CACHE_DIR:-~/.cache/clothlayer}/simulated``."""
    base = os.environ.get("CLOTHLAYER_CACHE_DIR") or str(Path.home() / ".cache/clothlayer")
    return Path(base) / "simulated"


def _digest(*arrays: Any) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        arr = np.ascontiguousarray(np.asarray(a))
        h.update(str((arr.dtype.str, arr.shape)).encode())
        h.update(arr.tobytes())
    return h.hexdigest()[:20]


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def garment_digest(g: GarmentBinding) -> str:
    """Hash of every array that defines a garment binding."""
    return _digest(g.triangles, g.barycentric, g.offsets, g.faces, g.hang, g.scale_axes,
                   g.scale_ref)


@dataclass(frozen=True)
class Simulated:
    """A simulated dataset, its per-sequence reports and whether it came from the cache."""

    label: str
    dataset: Dataset
    reports: dict[str, dict[str, Any]]
    reused: bool
    key: str


def simulation_settings(
    body: AnnyBody, cases: Sequence[SimulationCase], *, shape: Mapping[str, float],
    pose: FloatArray, translation: FloatArray, fps: float, sim: Mapping[str, int],
    parameters: Sequence[str], describe: Mapping[str, Any],
    pin: str = "waistband", garment_body: AnnyBody | None = None,
) -> dict[str, Any]:
    """Every setting that changes a simulated dataset, as JSON-ready data (the pinning and
    the garment's own topology only when they are not the default, so the keys of earlier
    entries stay valid)."""
    extra: dict[str, Any] = {}
    if pin != "waistband":
        extra["pin"] = pin
    if garment_body is not None:
        extra["garment_body"] = garment_body.name
    return {**extra,
        "cache_version": CACHE_VERSION, "code": source_digest(*SIMULATION_SOURCES),
        "newton": _version("newton"), "warp": _version("warp-lang"),
        "body": body.name,
        "shape": dict(zip(body.shape_names, body.shape_vector(shape), strict=True)),
        "motion": dict(describe.get("motion", {})),
        "pose": _digest(np.asarray(pose, dtype=np.float64)),
        "translation": _digest(np.asarray(translation, dtype=np.float64)),
        "frames": int(np.asarray(pose).shape[0]), "fps": float(fps), "sim": dict(sim),
        "solver_constants": {"gravity": list(GRAVITY), "contact_gap_m": CONTACT_GAP_M,
                             "contact_stiffness": DEFAULT_CONTACT_STIFFNESS},
        "parameters": list(parameters),
        "cases": [{"name": c.name, "material": c.material.to_dict(), "fit": dict(c.fit),
                   "garment": dict(describe.get("garments", {}).get(c.name, {})),
                   "garment_arrays": garment_digest(c.garment),
                   "garment_vertices": c.garment.n_vertices} for c in cases],
    }


def simulate_cached(
    label: str, body: AnnyBody, cases: Sequence[SimulationCase], *,
    shape: Mapping[str, float] | None = None, pose: FloatArray, translation: FloatArray,
    fps: float, sim: Mapping[str, int], parameters: Sequence[str],
    describe: Mapping[str, Any] | None = None, log: Callable[[str], None] = print,
    pin: PinMode = "waistband", garment_body: AnnyBody | None = None,
) -> Simulated:
    """Simulate ``cases`` (as :func:`clothlayer.simulation.simulate_dataset`, ``pin`` and
    ``garment_body`` as there: a MakeHuman garment is pinned at its ``"tops"`` and bound to
    ``anny-full``) or reuse the cached result of the same settings."""
    shape = dict(shape or {})
    settings = simulation_settings(body, cases, shape=shape, pose=pose, translation=translation,
                                   fps=fps, sim=sim, parameters=parameters,
                                   describe=describe or {}, pin=pin, garment_body=garment_body)
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    folder = cache_root() / key
    if (folder / "exploded.json").exists():  # the same settings exploded before
        raise SimulationExploded(**json.loads((folder / "exploded.json").read_text()))
    if (folder / "reports.json").exists():
        dataset = read_bundle(folder / "bundle")
        reports = json.loads((folder / "reports.json").read_text())
        log(f"{label}: reused {len(dataset.sequences)} sequences from {folder}")
        return Simulated(label, dataset, reports, True, key)
    started = time.perf_counter()
    try:
        result = simulate_dataset(
            body, list(cases), shape=shape, pose=pose, translation=translation, fps=fps,
            parameters=tuple(parameters), name=label,
            substeps=sim["substeps"], iterations=sim["iterations"],
            preroll_frames=sim["preroll_frames"], pin=pin, garment_body=garment_body,
            progress=lambda name, f: log(f"{label}: simulating {name} ({100 * f:.0f} %)"))
    except SimulationExploded as exc:
        _store(folder, key, {"settings.json": json.dumps(settings, indent=1, sort_keys=True),
                             "exploded.json": json.dumps(
                                 {"message": exc.message, "file": exc.file,
                                  "frame": exc.frame, "field": exc.field, "value": exc.value})})
        raise
    log(f"{label}: simulated {len(cases)} sequences in {time.perf_counter() - started:.0f} s")
    _store(folder, key, {"settings.json": json.dumps(settings, indent=1, sort_keys=True),
                         "reports.json": json.dumps(result.reports, indent=1)},
           result.dataset)
    return Simulated(label, result.dataset, result.reports, False, key)


def _store(folder: Path, key: str, texts: Mapping[str, str], dataset: Dataset | None = None
           ) -> None:
    """Write a cache entry into a temporary folder and rename it into place."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".tmp-{key}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    if dataset is not None:
        write_bundle(tmp / "bundle", dataset)
    for name, text in texts.items():
        (tmp / name).write_text(text)
    try:
        os.rename(tmp, folder)
    except OSError:  # written meanwhile by another run: keep theirs
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------- descriptors


def root_frame(vertices: FloatArray, transforms: FloatArray) -> FloatArray:
    """Vertices in the body's root frame: the inverse of the root bone's skinning transform.

    Parameters
    ----------
    vertices : (T, n, 3) float
    transforms : (T, J, 4, 4) float
        Skinning transforms (rest -> posed); joint 0 is Anny's root.
    """
    rot, trans = transforms[:, 0, :3, :3], transforms[:, 0, :3, 3]
    return np.einsum("tji,tnj->tni", rot, np.asarray(vertices) - trans[:, None])


def descriptors(vertices: FloatArray, transforms: FloatArray, n_around: int) -> dict[str, float]:
    """Measured garment descriptors of a ring-grid skirt sequence, mm.

    - ``length``: waist ring to hem ring height, in the root frame, mean over time;
    - ``hem_width``: hem ring circumference (polyline length), mean over time;
    - ``swing``: RMS over hem vertices of their temporal standard deviation (3-D) in the root
      frame: how much the hem moves relative to the pelvis.
    """
    local = root_frame(vertices, transforms)
    waist, hem = local[:, :n_around], local[:, -n_around:]
    length = (waist[..., 2].mean(1) - hem[..., 2].mean(1)).mean()
    perimeter = np.linalg.norm(hem - np.roll(hem, 1, axis=1), axis=-1).sum(1).mean()
    swing = np.sqrt((hem.var(axis=0).sum(-1)).mean())
    return {"length": 1000 * float(length), "hem_width": 1000 * float(perimeter),
            "swing": 1000 * float(swing)}


# ---------------------------------------------------------------------------- baselines


def carried(layer: OffsetLayer, src_vertices: FloatArray, src_transforms: FloatArray,
            src_rest: FloatArray, dst_transforms: FloatArray, dst_rest: FloatArray
            ) -> FloatArray:
    """A sequence's offsets (frame by frame) reposed on another body shape and/or motion."""
    w_c = layer.cloth_weights
    offsets = layer.extract(src_vertices, src_transforms, src_rest, cloth_weights=w_c)
    return layer.repose(offsets, dst_transforms, dst_rest, cloth_weights=w_c)


def quasi_static(model: ClothingModel, transforms: FloatArray, rest: FloatArray) -> FloatArray:
    """The model's mean offsets on every frame, reposed with ``transforms`` (T, J, 4, 4) on
    the body ``rest``: the garment the body carries without any dynamics, (T, n, 3)."""
    layer = model.offset_layer()
    mean_offsets = model.pca.inverse_transform(np.zeros((1, model.pca.n_components_)))
    return layer.repose(np.repeat(mean_offsets.reshape(1, -1, 3), len(transforms), axis=0),
                        transforms, rest, cloth_weights=layer.cloth_weights)


def skinned(body: AnnyBody, garment: GarmentBinding, shape: Mapping[str, float],
            transforms: FloatArray) -> FloatArray:
    """The garment's rest placement on ``shape`` posed by linear blend skinning, (T, n, 3)."""
    rest = body.rest_vertices(shape)
    return skin(garment.skinning_weights(body.skinning_weights), transforms,
                garment.rest_vertices(rest))
