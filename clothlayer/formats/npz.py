"""NPZ files: mesh sequences, body sequences and the service's canonical per-sequence arrays.

An ``.npz`` is a zip of ``.npy`` arrays, so it goes through the same safe-zip reader as any
upload (size and ratio limits, refused member names), each array header is checked against the
bytes actually present before numpy allocates anything, and arrays are loaded with
``np.load(..., allow_pickle=False)``: object arrays are refused, nothing is ever unpickled.
Strings are stored as fixed-width unicode arrays for that reason.

Layouts (all arrays in metres, Z-up):

- mesh sequence: ``vertices (T, n, 3)``, ``faces (F, 3)``, ``fps ()``, optional ``uvs (n_uv, 2)``
  + ``face_uvs (F, 3)``, optional ``body_vertices (T, V, 3)`` + ``body_faces (G, 3)``;
- body: ``shape_names (S,) str``, ``shape_values (S,)``, ``pose (T, J, 3)`` rotation vectors,
  ``translation (T, 3)``, optional ``vertices (T, V, 3)``, ``model () str``;
- sequence: ``format () = "clothlayer-sequence/1"``, ``name ()``, ``clothing_*`` (mesh layout),
  ``body_*`` (body layout), ``parameters ()`` JSON text.
"""

from __future__ import annotations

import io
import json
import math
from typing import Any

import numpy as np

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.archive import Budget, PathLike, ZipContainer, atomic_output
from clothlayer.sequence import BodySequence, MeshSequence, ParameterValue, Sequence

SEQUENCE_FORMAT = "clothlayer-sequence/1"


def load_npz(source: PathLike | bytes, *, name: str | None = None,
             budget: Budget | None = None) -> dict[str, np.ndarray]:
    """Load every array of an ``.npz`` safely.

    Parameters
    ----------
    source : path or bytes
        The file.
    name : str, optional
        Name for error messages (defaults to the path).
    budget : Budget, optional
        Decompression budget shared with an enclosing archive.

    Returns
    -------
    dict[str, ndarray]
        Arrays by key (the member name without ``.npy``).

    Raises
    ------
    FormatError
        Not a zip, a corrupt or truncated array, an object (pickled) array.
    """
    label = name or (str(source) if not isinstance(source, bytes) else "<npz>")
    container = ZipContainer(source, label=label, budget=budget)
    out: dict[str, np.ndarray] = {}
    try:
        for member in container.names():
            if not member.endswith(".npy"):
                continue
            out[member[:-4]] = _load_npy(container.read(member), label, member)
    finally:
        container.close()
    return out


def _load_npy(data: bytes, label: str, member: str) -> np.ndarray:
    fh = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
    except ValueError as exc:
        raise FormatError(f"malformed array header ({exc})", file=label, field=member) from exc
    if dtype.hasobject:
        raise FormatError("object arrays are refused (they would need unpickling)",
                          file=label, field=member[:-4], value=str(dtype))
    needed = math.prod(shape) * dtype.itemsize
    if needed > len(data) - fh.tell():
        raise FormatError(f"array data is truncated: header declares {needed} bytes",
                          file=label, field=member[:-4], value=len(data) - fh.tell())
    try:
        return np.asarray(np.load(io.BytesIO(data), allow_pickle=False))
    except ValueError as exc:
        raise FormatError(f"cannot read array ({exc})", file=label, field=member[:-4]) from exc


def _float(arrays: dict[str, np.ndarray], key: str, label: str, *, prefix: str = "",
           optional: bool = False) -> np.ndarray | None:
    full = prefix + key
    if full not in arrays:
        if optional:
            return None
        raise ValidationError(f"missing array {full!r} (present: {sorted(arrays)})",
                              file=label, field=full)
    arr = arrays[full]
    if arr.dtype.kind not in "fiub":
        raise ValidationError("array must be numeric", file=label, field=full,
                              value=str(arr.dtype))
    return arr


def _need(arr: np.ndarray | None) -> np.ndarray:
    assert arr is not None  # only for keys read with optional=False, which raise instead
    return arr


def _int(arrays: dict[str, np.ndarray], key: str, label: str, *, prefix: str = "",
         optional: bool = False) -> np.ndarray | None:
    arr = _float(arrays, key, label, prefix=prefix, optional=optional)
    if arr is not None and arr.dtype.kind not in "iu":
        raise ValidationError("array must hold integers", file=label, field=prefix + key,
                              value=str(arr.dtype))
    return arr


def _text(arrays: dict[str, np.ndarray], key: str, label: str, default: str | None = None
          ) -> str:
    if key not in arrays:
        if default is None:
            raise ValidationError(f"missing array {key!r}", file=label, field=key)
        return default
    arr = arrays[key]
    if arr.dtype.kind != "U" or arr.ndim != 0:
        raise ValidationError("must be a 0-d unicode string array", file=label, field=key,
                              value=str(arr.dtype))
    return str(arr[()])


def _fps(arrays: dict[str, np.ndarray], key: str, label: str) -> float:
    arr = _float(arrays, key, label, optional=True)
    if arr is None:
        return 30.0
    if arr.size != 1:
        raise ValidationError("fps must be a single number", file=label, field=key,
                              value=tuple(arr.shape))
    return float(arr.reshape(()))


def mesh_from_arrays(arrays: dict[str, np.ndarray], label: str, *, prefix: str = "",
                     fps: float | None = None) -> MeshSequence:
    """Build a :class:`MeshSequence` from ``{prefix}vertices``, ``{prefix}faces``... arrays."""
    vertices = _float(arrays, "vertices", label, prefix=prefix)
    faces = _int(arrays, "faces", label, prefix=prefix)
    uvs = _float(arrays, "uvs", label, prefix=prefix, optional=True)
    face_uvs = _int(arrays, "face_uvs", label, prefix=prefix, optional=True)
    return MeshSequence(
        vertices=_need(vertices), faces=_need(faces),
        fps=fps if fps is not None else _fps(arrays, prefix + "fps", label),
        uvs=uvs, face_uvs=face_uvs, source=label,
    )


def mesh_arrays(seq: MeshSequence, prefix: str = "") -> dict[str, np.ndarray]:
    """The arrays of a :class:`MeshSequence` under ``prefix`` (inverse of ``mesh_from_arrays``)."""
    out = {f"{prefix}vertices": seq.vertices, f"{prefix}faces": seq.faces,
           f"{prefix}fps": np.asarray(seq.fps, dtype=np.float64)}
    if seq.uvs is not None and seq.face_uvs is not None:
        out[f"{prefix}uvs"] = seq.uvs
        out[f"{prefix}face_uvs"] = seq.face_uvs
    return out


def read_npz_meshes(source: PathLike | bytes, *, name: str | None = None,
                    fps: float | None = None, budget: Budget | None = None
                    ) -> tuple[MeshSequence, MeshSequence | None]:
    """Read a mesh-sequence ``.npz`` (or the clothing of a sequence ``.npz``).

    Returns
    -------
    clothing : MeshSequence
    body : MeshSequence or None
        From ``body_vertices`` + ``body_faces`` when present.
    """
    label = name or str(source)
    arrays = load_npz(source, name=label, budget=budget)
    prefix = "clothing_" if "clothing_vertices" in arrays else ""
    clothing = mesh_from_arrays(arrays, label, prefix=prefix, fps=fps)
    body = None
    if "body_vertices" in arrays and "body_faces" in arrays:
        body = MeshSequence(arrays["body_vertices"], arrays["body_faces"], fps=clothing.fps,
                            source=f"{label}:body")
    return clothing, body


def save_npz(path: PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays to ``path`` atomically (temporary file, then ``os.replace``)."""
    for key, arr in arrays.items():
        if np.asarray(arr).dtype.hasobject:
            raise ValidationError("object arrays cannot be stored without pickle", field=key)
    with atomic_output(path) as fh:
        np.savez(fh, allow_pickle=False, **arrays)


def write_npz_meshes(path: PathLike, clothing: MeshSequence,
                     body: MeshSequence | None = None) -> None:
    """Write a mesh-sequence ``.npz`` (keys ``vertices``, ``faces``, ``fps``, ``uvs``...)."""
    arrays = mesh_arrays(clothing)
    if body is not None:
        arrays["body_vertices"] = body.vertices
        arrays["body_faces"] = body.faces
    save_npz(path, arrays)


# --- body ------------------------------------------------------------------------------------

def body_arrays(body: BodySequence, prefix: str = "") -> dict[str, np.ndarray]:
    """The arrays of a :class:`BodySequence` (shape names as fixed-width unicode)."""
    names = list(body.shape)
    out = {
        f"{prefix}shape_names": np.array(names, dtype=str) if names else np.zeros(0, "<U1"),
        f"{prefix}shape_values": np.array([body.shape[n] for n in names], dtype=np.float64),
        f"{prefix}model": np.array(body.model, dtype=str),
    }
    if body.pose is not None and body.translation is not None:
        out[f"{prefix}pose"] = body.pose
        out[f"{prefix}translation"] = body.translation
    if body.vertices is not None:
        out[f"{prefix}vertices"] = body.vertices
    return out


def body_from_arrays(arrays: dict[str, np.ndarray], label: str, prefix: str = ""
                     ) -> BodySequence:
    """Build a :class:`BodySequence` from the body layout under ``prefix``."""
    names = arrays.get(f"{prefix}shape_names", np.zeros(0, "<U1"))
    values = _float(arrays, "shape_values", label, prefix=prefix, optional=True)
    if values is None:
        values = np.zeros(0)
    if names.dtype.kind != "U" or names.ndim != 1:
        raise ValidationError("shape_names must be a 1-d unicode array", file=label,
                              field=f"{prefix}shape_names", value=str(names.dtype))
    if values.shape != names.shape:
        raise ValidationError(f"shape_values must have {len(names)} entries like shape_names",
                              file=label, field=f"{prefix}shape_values",
                              value=tuple(values.shape))
    if len(set(names.tolist())) != len(names):
        raise ValidationError("shape_names has duplicates", file=label,
                              field=f"{prefix}shape_names")
    return BodySequence(
        shape={str(n): float(v) for n, v in zip(names.tolist(), values.tolist(), strict=True)},
        pose=_float(arrays, "pose", label, prefix=prefix, optional=True),
        translation=_float(arrays, "translation", label, prefix=prefix, optional=True),
        vertices=_float(arrays, "vertices", label, prefix=prefix, optional=True),
        model=_text(arrays, f"{prefix}model", label, default="anny:anny"),
        source=label,
    )


def read_body(path: PathLike | bytes, *, name: str | None = None,
              budget: Budget | None = None) -> BodySequence:
    """Read a body ``.npz``.

    Parameters
    ----------
    path : path or bytes
        File with ``shape_names (S,)`` unicode, ``shape_values (S,)``, ``pose (T, J, 3)``
        rotation vectors, ``translation (T, 3)`` metres, optional ``vertices (T, V, 3)``
        metres Z-up and ``model`` (0-d unicode, default ``"anny:anny"``).

    Returns
    -------
    BodySequence
    """
    label = name or str(path)
    return body_from_arrays(load_npz(path, name=label, budget=budget), label)


def write_body(path: PathLike, body: BodySequence) -> None:
    """Write a body ``.npz`` (the layout :func:`read_body` reads), atomically."""
    save_npz(path, body_arrays(body))


# --- sequence --------------------------------------------------------------------------------

def write_sequence_npz(path: PathLike, seq: Sequence) -> None:
    """Write a whole :class:`Sequence` (clothing, body, parameters) as one ``.npz``.

    The parameters are stored as JSON text in a 0-d unicode array, so the file loads with
    ``allow_pickle=False``.
    """
    arrays = {"format": np.array(SEQUENCE_FORMAT), "name": np.array(seq.name, dtype=str),
              "parameters": np.array(json.dumps(seq.parameters, sort_keys=True), dtype=str)}
    arrays.update(mesh_arrays(seq.clothing, "clothing_"))
    arrays.update(body_arrays(seq.body, "body_"))
    save_npz(path, arrays)


def read_sequence_npz(path: PathLike | bytes, *, name: str | None = None,
                      budget: Budget | None = None) -> Sequence:
    """Read a :class:`Sequence` written by :func:`write_sequence_npz`."""
    label = name or str(path)
    arrays = load_npz(path, name=label, budget=budget)
    fmt = _text(arrays, "format", label)
    if fmt != SEQUENCE_FORMAT:
        raise FormatError(f"not a {SEQUENCE_FORMAT} file", file=label, field="format",
                          value=fmt)
    text = _text(arrays, "parameters", label, default="{}")
    try:
        raw: Any = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"parameters are not valid JSON ({exc.msg})", file=label,
                          field="parameters") from exc
    if not isinstance(raw, dict):
        raise ValidationError("parameters must be a JSON object", file=label,
                              field="parameters")
    params: dict[str, ParameterValue] = {}
    for key, val in raw.items():
        if isinstance(val, list) and all(_is_number(x) for x in val):
            params[str(key)] = [float(x) for x in val]
        elif _is_number(val):
            params[str(key)] = float(val)
        else:
            raise ValidationError("a parameter must be a number or a list of numbers",
                                  file=label, field=f"parameters.{key}", value=val)
    return Sequence(name=_text(arrays, "name", label),
                    clothing=mesh_from_arrays(arrays, label, prefix="clothing_"),
                    body=body_from_arrays(arrays, label, prefix="body_"), parameters=params)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)
