"""The validated in-memory data: clothing and body sequences, and datasets of them.

Every constructor checks its arrays and raises :class:`~clothlayer.errors.ValidationError`
naming the file, frame, field and value that are wrong. Coordinates inside the library are
always metres, Z-up (Anny's frame); :func:`to_canonical_frame` converts declared units and
up-axes on the way in.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from clothlayer.constants import MAX_BODY_HEIGHT_M, MIN_BODY_HEIGHT_M, UNIT_SCALE
from clothlayer.errors import ValidationError
from clothlayer.typed import FloatArray, IntArray

Units = Literal["m", "cm", "mm"]
UpAxis = Literal["y", "z"]
ParameterValue = float | list[float]


def _first_bad_frame(values: FloatArray) -> tuple[int, int]:
    """Return (frame, vertex) of the first non-finite entry of a (T, n, 3) array."""
    bad = ~np.isfinite(values).all(axis=-1)
    frame, vertex = np.argwhere(bad)[0]
    return int(frame), int(vertex)


@dataclass(frozen=True)
class MeshSequence:
    """A fixed-topology triangle-mesh animation.

    Attributes
    ----------
    vertices : (T, n, 3) float64
        Vertex positions per frame, in the file's vertex order (never reordered).
    faces : (F, 3) int64
        Triangles indexing ``vertices``; polygons are fan-triangulated on read.
    fps : float
        Frames per second.
    uvs : (n_uv, 2) float64 or None
        Texture coordinates, if the source had them.
    face_uvs : (F, 3) int64 or None
        Per-corner indices into ``uvs`` (a vertex on a UV seam has several).
    source : str
        The file the sequence came from, for error messages.
    """

    vertices: FloatArray
    faces: IntArray
    fps: float = 30.0
    uvs: FloatArray | None = None
    face_uvs: IntArray | None = None
    source: str = ""

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        src = self.source or None
        if v.ndim != 3 or v.shape[-1] != 3:
            raise ValidationError(
                "vertices must have shape (frames, vertices, 3)", file=src, field="vertices",
                value=tuple(v.shape),
            )
        if v.shape[0] == 0:
            raise ValidationError("the sequence has no frames", file=src, field="vertices")
        if v.shape[1] == 0:
            raise ValidationError("the mesh has no vertices", file=src, field="vertices")
        if not np.isfinite(v).all():
            frame, vertex = _first_bad_frame(v)
            raise ValidationError(
                f"vertex {vertex} is not finite (NaN or Inf)", file=src, frame=frame,
                field="vertices", value=v[frame, vertex].tolist(),
            )
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValidationError(
                "faces must have shape (faces, 3)", file=src, field="faces", value=tuple(f.shape)
            )
        if f.size and (f.min() < 0 or f.max() >= v.shape[1]):
            bad = int(f.max()) if f.max() >= v.shape[1] else int(f.min())
            raise ValidationError(
                f"face index out of range for {v.shape[1]} vertices", file=src, field="faces",
                value=bad,
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValidationError("fps must be a positive number", file=src, field="fps",
                                  value=self.fps)
        if (self.uvs is None) != (self.face_uvs is None):
            raise ValidationError("uvs and face_uvs come together", file=src, field="uvs")
        if self.uvs is not None and self.face_uvs is not None:
            uv = np.asarray(self.uvs, dtype=np.float64)
            fuv = np.asarray(self.face_uvs, dtype=np.int64)
            object.__setattr__(self, "uvs", uv)
            object.__setattr__(self, "face_uvs", fuv)
            if uv.ndim != 2 or uv.shape[1] != 2 or not np.isfinite(uv).all():
                raise ValidationError("uvs must be finite with shape (n_uv, 2)", file=src,
                                      field="uvs", value=tuple(uv.shape))
            if fuv.shape != f.shape:
                raise ValidationError("face_uvs must have the shape of faces", file=src,
                                      field="face_uvs", value=tuple(fuv.shape))
            if fuv.size and (fuv.min() < 0 or fuv.max() >= len(uv)):
                raise ValidationError(f"uv index out of range for {len(uv)} uvs", file=src,
                                      field="face_uvs", value=int(fuv.max()))

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.vertices.shape[0])

    @property
    def n_vertices(self) -> int:
        """Number of vertices n per frame."""
        return int(self.vertices.shape[1])

    def with_vertices(self, vertices: FloatArray) -> MeshSequence:
        """Return a copy on the same topology with new positions ``(T', n, 3)``."""
        return replace(self, vertices=vertices)


@dataclass(frozen=True)
class BodySequence:
    """A body-model sequence: one shape and a pose per frame.

    Attributes
    ----------
    shape : dict[str, float]
        Body-model shape parameters by name (for Anny, phenotypes such as ``height`` in [0, 1]).
        May be empty when only ``vertices`` are known (the shape is then fitted).
    pose : (T, J, 3) float64 or None
        Per-bone local rotations as rotation vectors (axis * angle, radians), in the body
        model's joint order. None when only ``vertices`` are known (the pose is then fitted).
    translation : (T, 3) float64 or None
        Root translation per frame, metres (None together with ``pose``).
    vertices : (T, V, 3) float64 or None
        Body meshes in the body model's topology, when supplied instead of (or with) the pose.
    model : str
        Body model identifier (``"anny:<topology>"``).
    """

    shape: dict[str, float]
    pose: FloatArray | None
    translation: FloatArray | None
    vertices: FloatArray | None = None
    model: str = "anny:anny"
    source: str = ""

    def __post_init__(self) -> None:
        src = self.source or None
        if self.pose is None and self.vertices is None:
            raise ValidationError("a body needs a pose or vertices", file=src, field="pose")
        if (self.pose is None) != (self.translation is None):
            raise ValidationError("pose and translation come together", file=src,
                                  field="translation")
        n_frames = None
        if self.pose is not None and self.translation is not None:
            p = np.asarray(self.pose, dtype=np.float64)
            t = np.asarray(self.translation, dtype=np.float64)
            object.__setattr__(self, "pose", p)
            object.__setattr__(self, "translation", t)
            if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] == 0:
                raise ValidationError("pose must have shape (frames, joints, 3)", file=src,
                                      field="pose", value=tuple(p.shape))
            if t.shape != (p.shape[0], 3):
                raise ValidationError(
                    f"translation must have shape ({p.shape[0]}, 3) to match the pose",
                    file=src, field="translation", value=tuple(t.shape),
                )
            for name, arr in (("pose", p), ("translation", t)):
                if not np.isfinite(arr).all():
                    frame = int(np.argwhere(~np.isfinite(arr.reshape(arr.shape[0], -1)))[0, 0])
                    raise ValidationError("value is not finite (NaN or Inf)", file=src,
                                          frame=frame, field=name)
            n_frames = p.shape[0]
        for key, val in self.shape.items():
            if not np.isfinite(val):
                raise ValidationError("shape parameter is not finite", file=src,
                                      field=f"shape.{key}", value=val)
        if self.vertices is not None:
            v = np.asarray(self.vertices, dtype=np.float64)
            object.__setattr__(self, "vertices", v)
            if v.ndim != 3 or v.shape[-1] != 3 or v.shape[0] == 0:
                raise ValidationError("body vertices must have shape (frames, V, 3)", file=src,
                                      field="vertices", value=tuple(v.shape))
            if n_frames is not None and v.shape[0] != n_frames:
                raise ValidationError(
                    f"body has {v.shape[0]} mesh frames but {n_frames} pose frames", file=src,
                    field="vertices", value=v.shape[0],
                )
            if not np.isfinite(v).all():
                frame, vertex = _first_bad_frame(v)
                raise ValidationError(f"body vertex {vertex} is not finite", file=src,
                                      frame=frame, field="vertices")

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        if self.pose is not None:
            return int(self.pose.shape[0])
        assert self.vertices is not None
        return int(self.vertices.shape[0])


@dataclass(frozen=True)
class Sequence:
    """One training sequence i: clothing C_i, body B_i and its semantic parameters.

    Attributes
    ----------
    name : str
        Unique name inside the dataset.
    clothing : MeshSequence
        The aligned clothing frames C_i,k.
    body : BodySequence
        The body B_i,k (same number of frames).
    parameters : dict[str, float | list[float]]
        Per-sequence semantic parameters (material vector, fit ratios...).
    """

    name: str
    clothing: MeshSequence
    body: BodySequence
    parameters: dict[str, ParameterValue] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.clothing.n_frames != self.body.n_frames:
            raise ValidationError(
                f"clothing has {self.clothing.n_frames} frames but the body has "
                f"{self.body.n_frames}", file=self.clothing.source or self.name, field="frames",
                value=self.body.n_frames,
            )
        for key, val in self.parameters.items():
            arr = np.asarray(val, dtype=np.float64)
            if arr.ndim > 1 or not np.isfinite(arr).all():
                raise ValidationError("a semantic parameter must be a finite number or vector",
                                      file=self.name, field=f"parameters.{key}", value=val)


@dataclass(frozen=True)
class Dataset:
    """Sequences of one garment topology, the unit a model is trained on."""

    sequences: tuple[Sequence, ...]
    name: str = "dataset"

    def __post_init__(self) -> None:
        if not self.sequences:
            raise ValidationError("a dataset needs at least one sequence", field="sequences")
        first = self.sequences[0]
        names = [s.name for s in self.sequences]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise ValidationError("sequence names must be unique", field="name", value=dup)
        for seq in self.sequences[1:]:
            if seq.clothing.n_vertices != first.clothing.n_vertices or not np.array_equal(
                seq.clothing.faces, first.clothing.faces
            ):
                raise ValidationError(
                    "every sequence of a dataset must share the clothing topology of "
                    f"{first.name!r}", file=seq.clothing.source or seq.name, field="faces",
                    value=seq.clothing.n_vertices,
                )
            if set(seq.parameters) != set(first.parameters):
                raise ValidationError(
                    f"sequences must name the same semantic parameters as {first.name!r}",
                    file=seq.name, field="parameters", value=sorted(seq.parameters),
                )


def to_canonical_frame(
    vertices: FloatArray, units: Units = "m", up_axis: UpAxis = "z"
) -> FloatArray:
    """Convert positions to the library's frame: metres, Z-up, right-handed.

    Parameters
    ----------
    vertices : (..., 3) float
        Positions in the declared units and up-axis.
    units : {"m", "cm", "mm"}
        Declared length unit.
    up_axis : {"y", "z"}
        Declared up axis. Y-up is turned Z-up by the proper rotation (x, y, z) -> (x, -z, y);
        a plain axis swap would mirror left and right.

    Returns
    -------
    (..., 3) float64
    """
    _check_frame(units, up_axis)
    out = np.asarray(vertices, dtype=np.float64) * UNIT_SCALE[units]
    if up_axis == "y":
        out = np.stack([out[..., 0], -out[..., 2], out[..., 1]], axis=-1)
    return out


def _check_frame(units: str, up_axis: str) -> None:
    """Refuse a length unit or up axis that neither frame conversion knows."""
    if units not in UNIT_SCALE:
        raise ValidationError("unknown length unit", field="units", value=units)
    if up_axis not in ("y", "z"):
        raise ValidationError("up axis must be 'y' or 'z'", field="up_axis", value=up_axis)


def from_canonical_frame(
    vertices: FloatArray, units: Units = "m", up_axis: UpAxis = "z"
) -> FloatArray:
    """Convert positions from the library's frame (metres, Z-up) to ``units`` and ``up_axis``.

    The inverse of :func:`to_canonical_frame`: Z-up is turned Y-up by the proper rotation
    (x, y, z) -> (x, z, -y), so a body facing -Y faces +Z (the Y-up front of Maya, Houdini
    and glTF) and left stays left.

    Parameters
    ----------
    vertices : (..., 3) float
        Positions in metres, Z-up.
    units : {"m", "cm", "mm"}
    up_axis : {"y", "z"}

    Returns
    -------
    (..., 3) float64
    """
    _check_frame(units, up_axis)
    out = np.asarray(vertices, dtype=np.float64) / UNIT_SCALE[units]
    if up_axis == "y":
        out = np.stack([out[..., 0], out[..., 2], -out[..., 1]], axis=-1)
    return out


def check_person_height(vertices: FloatArray, *, source: str | None = None) -> float:
    """Check that a canonical-frame person has a plausible height and return it (metres).

    Parameters
    ----------
    vertices : (T, n, 3) float
        Canonical-frame (Z-up, metres) positions of a body or a dressed person.

    Raises
    ------
    ValidationError
        If the first frame is taller than 3 m or shorter than 0.3 m: the units or the up axis
        were declared wrong.
    """
    first = np.asarray(vertices)[0]
    height = float(first[:, 2].max() - first[:, 2].min())
    if not MIN_BODY_HEIGHT_M <= height <= MAX_BODY_HEIGHT_M:
        raise ValidationError(
            f"the person is {height:.3f} m tall after unit conversion; expected "
            f"{MIN_BODY_HEIGHT_M}-{MAX_BODY_HEIGHT_M} m (check the declared units and up axis)",
            file=source, frame=0, field="units", value=round(height, 4),
        )
    return height
