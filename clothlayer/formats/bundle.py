"""Dataset bundles: a folder or a zip with a ``dataset.json`` manifest and the files it names.

See ``docs/dataset-format.md`` for the layout and an example. A zip bundle is read member by
member into memory (never extracted); archives nested in it (a clothing ``.zip`` or
``.tar.gz``) go through the same safety checks and share the outer decompression budget.
"""

from __future__ import annotations

import fnmatch
import io
import json
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from clothlayer.constants import MAX_BODY_HEIGHT_M
from clothlayer.errors import ClothlayerError, FormatError, ValidationError
from clothlayer.formats.archive import (
    DEFAULT_MAX_RATIO,
    DEFAULT_MAX_TOTAL_BYTES,
    Budget,
    Container,
    FolderContainer,
    PathLike,
    ZipContainer,
    atomic_output,
    is_tar_name,
    open_container,
)
from clothlayer.formats.manifest import (
    FORMAT,
    MANIFEST_NAME,
    VERSION,
    SequenceEntry,
    parse_manifest,
)
from clothlayer.formats.mesh_sequence import (
    MESH_SUFFIXES,
    canonical,
    mesh_members,
    read_frames,
    read_mesh_bytes,
)
from clothlayer.formats.npz import body_arrays, body_from_arrays, load_npz, mesh_arrays
from clothlayer.sequence import (
    Dataset,
    MeshSequence,
    Sequence,
    check_person_height,
)

_GLOB = re.compile(r"[*?\[]")


def _open_bundle(path: PathLike, budget: Budget) -> FolderContainer | ZipContainer:
    p = Path(path)
    if p.is_dir():
        return FolderContainer(p)
    if not p.is_file():
        raise ValidationError("bundle not found", file=str(path))
    if p.suffix.lower() != ".zip":
        raise FormatError("a dataset bundle is a folder or a .zip", file=str(path))
    return ZipContainer(p, budget=budget)


def _read_clothing(container: Container, names: list[str], entry: SequenceEntry, i: int,
                   budget: Budget) -> MeshSequence:
    """Resolve ``sequences[i].clothing`` (file, folder prefix or glob) and read it."""
    field = f"sequences[{i}].clothing"
    spec = entry.clothing.replace("\\", "/").strip("/")
    if _GLOB.search(spec):
        members = [n for n in names if fnmatch.fnmatchcase(n, spec)
                   and n.lower().endswith(MESH_SUFFIXES)]
        if not members:
            raise ValidationError("no .obj/.ply files in the bundle match the glob",
                                  file=container.label, field=field, value=entry.clothing)
        return read_frames(container, members, fps=entry.fps)
    if spec in names:
        rest = None
        if spec.lower().endswith(".pc2"):
            rest_name = entry.rest_mesh or str(PurePosixPath(spec).with_suffix(".obj"))
            if rest_name not in names:
                raise ValidationError("the rest mesh of the .pc2 cache is not in the bundle",
                                      file=container.label, field=f"sequences[{i}].rest_mesh",
                                      value=rest_name)
            rest = container.read(rest_name)
        lower = spec.lower()
        if isinstance(container, FolderContainer) and (lower.endswith(".zip")
                                                       or is_tar_name(lower)):
            # a local archive is opened in place rather than read whole into memory
            nested = open_container(container.path(spec), budget=budget)
            try:
                return read_frames(nested, mesh_members(nested.names()), fps=entry.fps)
            finally:
                nested.close()
        return read_mesh_bytes(container.read(spec), f"{container.label}/{spec}",
                               fps=entry.fps, rest_mesh=rest, budget=budget)
    prefix = spec + "/"
    inside = [n for n in names if n.startswith(prefix)]  # recursive, like an archive
    if inside:
        return read_frames(container, mesh_members(inside), fps=entry.fps)
    raise ValidationError("clothing file not found in the bundle", file=container.label,
                          field=field, value=entry.clothing)


def _check_clothing_height(clothing: MeshSequence) -> None:
    """Refuse clothing taller than a person: its units were declared wrong.

    Only the upper bound applies (a skirt is legitimately shorter than any person); the
    message is :func:`check_person_height`'s.
    """
    first = clothing.vertices[0]
    if float(np.ptp(first[:, 2])) > MAX_BODY_HEIGHT_M:
        check_person_height(clothing.vertices, source=clothing.source)


def read_bundle(
    path: PathLike,
    *,
    check_height: bool = True,
    max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES,
    max_ratio: float = DEFAULT_MAX_RATIO,
) -> Dataset:
    """Read a dataset bundle (a folder or a ``.zip`` with ``dataset.json``).

    Parameters
    ----------
    path : path
        The bundle.
    check_height : bool
        Refuse sequences whose clothing (after unit conversion) is taller than a person,
        or whose body meshes are not person-sized (:func:`check_person_height`).
    max_total_bytes, max_ratio
        Zip-bomb limits for the bundle and every archive nested in it, together.

    Returns
    -------
    Dataset
        Sequences in manifest order, clothing in metres, Z-up.

    Raises
    ------
    FormatError
        Unreadable/unsafe archive, invalid JSON (with line and column).
    ValidationError
        Schema or rule violations naming the field (``sequences[2].fps``), missing files,
        implausible heights, topology mismatches between sequences.
    """
    budget = Budget(max_total_bytes, max_ratio)
    container = _open_bundle(path, budget)
    try:
        names = container.names()
        if MANIFEST_NAME not in names:
            raise ValidationError(f"the bundle has no {MANIFEST_NAME} at its root",
                                  file=container.label, field=MANIFEST_NAME)
        manifest = parse_manifest(container.read(MANIFEST_NAME),
                                  file=f"{container.label}/{MANIFEST_NAME}")
        sequences = []
        for i, entry in enumerate(manifest.sequences):
            clothing = canonical(_read_clothing(container, names, entry, i, budget),
                                 entry.units, entry.up_axis)
            if entry.body not in names:
                raise ValidationError("body file not found in the bundle",
                                      file=container.label, field=f"sequences[{i}].body",
                                      value=entry.body)
            body_label = f"{container.label}/{entry.body}"
            body = body_from_arrays(load_npz(container.read(entry.body), name=body_label,
                                             budget=budget), body_label)
            if check_height:
                _check_clothing_height(clothing)
                if body.vertices is not None:
                    check_person_height(body.vertices, source=body_label)
            try:
                sequences.append(Sequence(entry.name, clothing, body, entry.parameters))
            except ClothlayerError as exc:
                where = f"sequences[{i}]" + (f".{exc.field}" if exc.field else "")
                raise type(exc)(exc.message, file=exc.file, frame=exc.frame, field=where,
                                value=exc.value) from exc
        name = manifest.name or Path(path).stem
        return Dataset(tuple(sequences), name=name)
    finally:
        container.close()


# --- writing -----------------------------------------------------------------------------------

def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")[:60] or "sequence"


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **arrays)
    return buf.getvalue()


def _declared(dataset: Dataset) -> dict[str, dict[str, Any]]:
    """Parameter declarations covering the dataset's values (range = observed min/max)."""
    out: dict[str, dict[str, Any]] = {}
    for key in dataset.sequences[0].parameters:
        values = [s.parameters[key] for s in dataset.sequences]
        flat = np.concatenate([np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in values])
        spec: dict[str, Any] = {"range": [float(flat.min()), float(flat.max())]}
        if isinstance(values[0], list):
            spec["size"] = len(values[0])
        out[key] = spec
    return out


def bundle_files(dataset: Dataset) -> dict[str, bytes]:
    """The files of a bundle for ``dataset``: ``dataset.json`` and one folder per sequence.

    Returns
    -------
    dict[str, bytes]
        Relative POSIX path -> content; ``sequences/<index>_<name>/clothing.npz`` and
        ``body.npz`` in metres, Z-up.
    """
    files: dict[str, bytes] = {}
    entries = []
    for i, seq in enumerate(dataset.sequences):
        folder = f"sequences/{i:04d}_{_slug(seq.name)}"
        files[f"{folder}/clothing.npz"] = _npz_bytes(mesh_arrays(seq.clothing))
        files[f"{folder}/body.npz"] = _npz_bytes(body_arrays(seq.body))
        entry: dict[str, Any] = {"name": seq.name, "clothing": f"{folder}/clothing.npz",
                                 "body": f"{folder}/body.npz", "fps": seq.clothing.fps}
        if seq.parameters:
            entry["parameters"] = {k: v for k, v in seq.parameters.items()}
        entries.append(entry)
    manifest: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": dataset.name,
                                "units": "m", "up_axis": "z"}
    if dataset.sequences[0].parameters:
        manifest["parameters"] = _declared(dataset)
    manifest["sequences"] = entries
    text = json.dumps(manifest, indent=2, allow_nan=False) + "\n"
    files[MANIFEST_NAME] = text.encode("utf-8")
    return dict(sorted(files.items()))


def write_bundle(path: PathLike, dataset: Dataset) -> None:
    """Write ``dataset`` as a bundle: a ``.zip`` when ``path`` ends so, else a new folder.

    The zip is deterministic and written to a temporary file then ``os.replace``-d; the
    folder is built next to ``path`` and renamed into place, and must not exist already
    (an empty folder is replaced).
    """
    files = bundle_files(dataset)
    target = Path(path)
    if target.suffix.lower() == ".zip":
        with atomic_output(target) as fh, zipfile.ZipFile(fh, "w") as zf:
            for name, data in files.items():
                info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)
        return
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise ValidationError("the bundle folder already exists and is not empty",
                              file=str(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        for name, data in files.items():
            out = tmp / name
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(data)
        if target.exists():
            target.rmdir()
        os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

