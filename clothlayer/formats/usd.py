"""USD mesh caches with ``usd-core``: written as ``.usdc`` / ``.usd`` (Pixar's binary crate)
by :func:`write_usd`, read from ``.usd`` / ``.usdc`` / ``.usda`` uploads by
:func:`read_usd_sequence` (one mesh with time-sampled points; only the file's own layer).

Layout written by :func:`write_usd`:

- stage metadata ``upAxis = "Y"``, ``metersPerUnit = 1`` (by default), ``startTimeCode = 0``,
  ``endTimeCode = T - 1``, ``timeCodesPerSecond = framesPerSecond = fps``: time code ``k`` is
  frame ``k``, at ``k / fps`` seconds (the ``.glb``'s frame times);
- ``/sequence`` (an ``Xform``, the default prim) holding ``/sequence/clothing`` and, when a
  body is given, ``/sequence/body``: ``UsdGeomMesh`` prims with ``points`` and ``extent``
  time-sampled at every frame, ``faceVertexCounts`` (all 3) and ``faceVertexIndices``
  (the sequence's triangles), ``subdivisionScheme = "none"`` (a scanned or simulated
  triangle mesh is not a subdivision cage: USD's default, Catmull-Clark, would smooth and
  shrink it) and the clothing ``doubleSided`` (the inside of a skirt is seen);
- ``primvars:st`` (``texCoord2f[]``) when the sequence has uvs: ``vertex`` interpolation
  when every vertex has one uv (``face_uvs == faces``), else ``faceVarying`` with
  ``primvars:st:indices`` = ``face_uvs`` (a seam vertex has several uvs). USD's ``st`` has
  the OBJ convention (``v`` up): no flip.

Why Y-up metres: the library's frame is metres, Z-up (Anny's). USD's own fallback, and Maya,
Houdini (Solaris) and most USD pipelines, are Y-up; Blender and Omniverse convert a Y-up stage
on import from its ``upAxis``. A tool that ignores the metadata still shows the person
standing. Metres keep the numbers the library's (``metersPerUnit = 1``: Houdini's unit, and
Blender's); a caller that wants Maya's or Unreal's centimetres passes ``units="cm"`` and the
stage says ``metersPerUnit = 0.01``. Positions are converted by
:func:`clothlayer.sequence.from_canonical_frame`, a rotation (x, y, z) -> (x, z, -y), never a
mirror. Points are float32 (USD's ``point3f[]``), exact to float32 precision only.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from clothlayer.constants import UNIT_SCALE
from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.archive import DEFAULT_MAX_TOTAL_BYTES, PathLike, atomic_path
from clothlayer.sequence import (
    MeshSequence,
    Units,
    UpAxis,
    from_canonical_frame,
    to_canonical_frame,
)
from clothlayer.typed import FloatArray

USD_SUFFIXES = (".usdc", ".usd")
#: The one prim written above the meshes (the stage's default prim).
ROOT = "/sequence"


def _pxr() -> Any:
    """Import ``pxr`` (``usd-core``) with a clear message when it is missing."""
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:  # pragma: no cover - usd-core is a runtime dependency
        raise ImportError("USD files need usd-core: pip install usd-core") from exc
    return Usd, UsdGeom, Sdf, Vt, Gf


def uv_layout(n_vertices: int, faces: np.ndarray, uvs: np.ndarray | None,
              face_uvs: np.ndarray | None) -> str | None:
    """The USD interpolation of a sequence's uvs.

    Parameters
    ----------
    n_vertices : int
    faces : (F, 3) int
    uvs : (n_uv, 2) float or None
    face_uvs : (F, 3) int or None

    Returns
    -------
    {"vertex", "faceVarying"} or None
        ``"vertex"`` when the uvs are one per vertex in vertex order (``face_uvs`` equal to
        ``faces``, ``n_uv == n_vertices``); ``"faceVarying"`` otherwise; None without uvs.
    """
    if uvs is None or face_uvs is None:
        return None
    if len(uvs) == n_vertices and np.array_equal(face_uvs, faces):
        return "vertex"
    return "faceVarying"


def _define_mesh(stage: Any, path: str, seq: MeshSequence, points: np.ndarray, *,
                 double_sided: bool) -> None:
    """One time-sampled ``UsdGeomMesh``; ``points`` is ``(T, n, 3)`` float32 in stage units."""
    Usd, UsdGeom, Sdf, Vt, _ = _pxr()
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
        np.full(len(seq.faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
        np.ascontiguousarray(seq.faces.ravel(), dtype=np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateDoubleSidedAttr(double_sided)
    bounds = np.ascontiguousarray(np.stack([points.min(axis=1), points.max(axis=1)], axis=1))
    points_attr = mesh.CreatePointsAttr()
    extent_attr = mesh.CreateExtentAttr()
    # USD stores one value per time code: one Set per frame, each a single copy of a
    # contiguous (n, 3) block (no Python work per vertex)
    for k in range(seq.n_frames):
        time = Usd.TimeCode(float(k))
        points_attr.Set(Vt.Vec3fArray.FromNumpy(points[k]), time)
        extent_attr.Set(Vt.Vec3fArray.FromNumpy(bounds[k]), time)
    layout = uv_layout(seq.n_vertices, seq.faces, seq.uvs, seq.face_uvs)
    if layout is not None and seq.uvs is not None and seq.face_uvs is not None:
        interpolation = (UsdGeom.Tokens.vertex if layout == "vertex"
                         else UsdGeom.Tokens.faceVarying)
        primvar = UsdGeom.PrimvarsAPI(mesh.GetPrim()).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, interpolation)
        primvar.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(seq.uvs, dtype=np.float32)))
        if layout == "faceVarying":
            primvar.SetIndices(Vt.IntArray.FromNumpy(
                np.ascontiguousarray(seq.face_uvs.ravel(), dtype=np.int32)))


def build_usd_stage(clothing: MeshSequence, body: MeshSequence | None = None, *,
                    units: Units = "m", up_axis: UpAxis = "y") -> Any:
    """Build the in-memory stage :func:`write_usd` saves.

    Parameters
    ----------
    clothing : MeshSequence
        ``(T, n, 3)`` frames, metres, Z-up (the library frame).
    body : MeshSequence, optional
        ``(T, V, 3)`` frames with the same T, written as ``/sequence/body``.
    units : {"m", "cm", "mm"}
        Stage unit (``metersPerUnit`` 1, 0.01 or 0.001).
    up_axis : {"y", "z"}
        Stage up axis.

    Returns
    -------
    pxr.Usd.Stage
    """
    Usd, UsdGeom, _, _, _ = _pxr()
    if body is not None and body.n_frames != clothing.n_frames:
        raise ValidationError(f"body has {body.n_frames} frames, clothing "
                              f"{clothing.n_frames}", field="body", value=body.n_frames)
    if not np.isfinite(clothing.fps) or clothing.fps <= 0:
        raise ValidationError("fps must be a positive number", field="fps", value=clothing.fps)
    if units not in UNIT_SCALE:
        raise ValidationError("unknown length unit", field="units", value=units)
    if up_axis not in ("y", "z"):
        raise ValidationError("up axis must be 'y' or 'z'", field="up_axis", value=up_axis)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, UNIT_SCALE[units])
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(clothing.n_frames - 1))
    stage.SetTimeCodesPerSecond(float(clothing.fps))
    stage.SetFramesPerSecond(float(clothing.fps))
    root = UsdGeom.Xform.Define(stage, ROOT)
    stage.SetDefaultPrim(root.GetPrim())
    stage.GetRootLayer().documentation = "clothlayer mesh sequence"
    for role, seq in (("clothing", clothing), ("body", body)):
        if seq is None:
            continue
        points = from_canonical_frame(seq.vertices, units, up_axis).astype(np.float32)
        _define_mesh(stage, f"{ROOT}/{role}", seq, points, double_sided=role == "clothing")
    return stage


def write_usd(path: PathLike, clothing: MeshSequence, body: MeshSequence | None = None, *,
              units: Units = "m", up_axis: UpAxis = "y") -> None:
    """Write a clothing (and optional body) sequence as a binary USD mesh cache.

    Parameters
    ----------
    path : path
        ``.usdc`` or ``.usd`` (both written as binary crate files).
    clothing : MeshSequence
        ``(T, n, 3)`` frames, metres, Z-up.
    body : MeshSequence, optional
        ``(T, V, 3)`` frames (same T), a second mesh.
    units, up_axis
        The stage's frame (default metres, Y-up; see the module docstring).

    The file is exported to a temporary file next to ``path`` and moved into place.
    """
    target = Path(path)
    if not target.name.lower().endswith(USD_SUFFIXES):
        raise ValidationError("a USD file must end in .usdc or .usd", file=str(path),
                              field="path", value=target.suffix)
    stage = build_usd_stage(clothing, body, units=units, up_axis=up_axis)
    # USD picks the format from the extension: the temporary file ends in .usdc (crate)
    with atomic_path(target, ".tmp.usdc") as tmp:
        if not stage.GetRootLayer().Export(str(tmp)):
            raise OSError(f"USD could not write {tmp}")


# ------------------------------------------------------------------------------- reading

#: Suffixes :func:`read_usd_sequence` accepts (``.usd`` may hold text or crate).
USD_READ_SUFFIXES = (".usd", ".usdc", ".usda")


def _fan(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of polygons given by their corner counts.

    Parameters
    ----------
    counts : (P,) int
        Corners of each polygon (all >= 3).

    Returns
    -------
    corners : (F, 3) int
        Per triangle the indices of its three corners into the flat corner list
        (``faceVertexIndices``): ``(0, j, j + 1)`` of each polygon for ``j = 1 .. k - 2``.
    polygon : (F,) int
        The polygon each triangle comes from.
    """
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    polygon = np.repeat(np.arange(len(counts)), n_tri)
    j = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    first = starts[polygon]
    return np.stack([first, first + j, first + j + 1], axis=1), polygon


def _pxr_reason(exc: Exception, path: str, label: str) -> str:
    """The message of a pxr error without its C++ location, the server's path as ``label``."""
    text = str(exc)
    reasons = [line.split(" : ", 1)[1].strip().strip("'") for line in text.splitlines()
               if " : " in line]
    reason = "; ".join(reasons) or text.strip() or type(exc).__name__
    return reason.replace(path, label)[:300]


def _time_sampled_meshes(layer: Any) -> list[Any]:
    """Paths of ``Mesh`` prim specs whose ``points`` have time samples, in layer order."""
    _, _, Sdf, _, _ = _pxr()
    found: list[Any] = []

    def visit(path: Any) -> None:  # called per spec path (prims, properties): no vertex work
        if path.IsPrimPath():
            spec = layer.GetPrimAtPath(path)
            if spec is not None and spec.typeName == "Mesh" and layer.GetNumTimeSamplesForPath(
                    path.AppendProperty("points")) > 0:
                found.append(path)

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return sorted(found, key=lambda p: (p.pathElementCount, str(p)))


def _default(layer: Any, prim: Any, name: str) -> Any:
    spec = layer.GetAttributeAtPath(prim.AppendProperty(name))
    if spec is None or not spec.HasDefaultValue():
        return None
    return spec.default


def read_usd_bytes(data: bytes, name: str, *, fps: float | None = None,
                   max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES) -> MeshSequence:
    """:func:`read_usd_sequence` of a file held in memory (an archive member); ``name`` labels
    errors. USD reads from a path: the bytes go through a temporary ``.usd`` file, whose
    suffix lets usd-core tell text from crate by the content."""
    fd, tmp = tempfile.mkstemp(prefix=".clothlayer-", suffix=".usd")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return read_usd_sequence(tmp, fps=fps, name=name, max_total_bytes=max_total_bytes)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def read_usd_sequence(path: PathLike, *, fps: float | None = None, mesh: str | None = None,
                      name: str | None = None,
                      max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES) -> MeshSequence:
    """Read a USD mesh cache: one ``UsdGeomMesh`` whose ``points`` are time-sampled.

    The file's own layer is read (``Sdf``), never composed: sublayers, references and payloads
    are not followed, so an upload cannot make the server open other files. Points are taken
    as stored on the mesh (prim transforms are not applied), converted to metres, Z-up by the
    layer's ``metersPerUnit`` and ``upAxis`` when it authors them (left as they are when it
    does not: the caller's units rule decides, as for an OBJ).

    Parameters
    ----------
    path : path
        ``.usd``, ``.usdc`` or ``.usda``.
    fps : float, optional
        Frames per second; default the layer's ``timeCodesPerSecond`` over the step between
        time samples.
    mesh : str, optional
        Prim path of the mesh to read; default a mesh named ``clothing`` (what
        :func:`write_usd` writes), else the first time-sampled mesh (shallowest, then by path).
    name : str, optional
        For error messages (default ``path``).
    max_total_bytes : int
        Cap on the points read (float64, all frames): crate files compress their arrays, so a
        small upload could otherwise unpack to more than the machine's memory (the archives'
        zip-bomb cap, by default).

    Returns
    -------
    MeshSequence
        ``vertices (T, n, 3)`` (one frame per time sample, in time order), ``faces (F, 3)``
        fan-triangulated from ``faceVertexCounts``/``faceVertexIndices`` (wound
        counter-clockwise: a ``leftHanded`` mesh is flipped), ``uvs``/``face_uvs`` from
        ``primvars:st`` when it is ``vertex`` or ``faceVarying``.

    Raises
    ------
    FormatError
        Not a USD file, or a corrupt one.
    ValidationError
        No time-sampled mesh (``field="points"``), no topology, a frame with another point
        count (named), time samples at uneven steps, bad indices.
    """
    _, _, Sdf, _, _ = _pxr()
    label = name or str(path)
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))  # a fresh copy: no stale registry entry
    except Exception as exc:  # pxr raises Tf.ErrorException (a RuntimeError) on bad files
        raise FormatError(f"not a readable USD file ({_pxr_reason(exc, str(path), label)})",
                          file=label) from exc
    if layer is None:
        raise FormatError("not a readable USD file", file=label)
    meshes = _time_sampled_meshes(layer)
    if mesh is not None:
        chosen = [p for p in meshes if str(p) == mesh]
        if not chosen:
            raise ValidationError("no time-sampled mesh at that prim path", file=label,
                                  field="mesh", value=mesh)
        prim = chosen[0]
    elif meshes:
        named = [p for p in meshes if p.name == "clothing"]
        prim = (named or meshes)[0]
    else:
        raise ValidationError(
            "the USD file has no time-sampled mesh (a Mesh prim whose points have time "
            "samples; references, payloads and sublayers are not followed)", file=label,
            field="points")
    points_path = prim.AppendProperty("points")
    times = np.asarray(layer.ListTimeSamplesForPath(points_path), dtype=np.float64)
    first = np.asarray(layer.QueryTimeSample(points_path, float(times[0])), dtype=np.float64)
    if first.nbytes * len(times) > max_total_bytes:
        raise FormatError(
            f"{len(times)} time samples of {len(first)} points unpack to "
            f"{first.nbytes * len(times)} bytes, over the limit of {max_total_bytes} (raise "
            "max_total_bytes if the data is genuine)", file=label, field="max_total_bytes",
            value=first.nbytes * len(times))
    frames = [first] + [np.asarray(layer.QueryTimeSample(points_path, float(t)),
                                   dtype=np.float64) for t in times[1:]]  # a C copy per sample
    counts_seen = np.array([f.shape[0] if f.ndim == 2 else -1 for f in frames])
    bad = np.flatnonzero(counts_seen != counts_seen[0])
    if counts_seen[0] <= 0 or len(bad):
        k = int(bad[0]) if len(bad) else 0
        raise ValidationError(f"time sample {times[k]:g} has {counts_seen[k]} points, the "
                              f"first {counts_seen[0]}: the topology must not change",
                              file=label, frame=k, field="points", value=int(counts_seen[k]))
    vertices: FloatArray = np.stack(frames)
    counts = _default(layer, prim, "faceVertexCounts")
    indices = _default(layer, prim, "faceVertexIndices")
    if counts is None or indices is None:
        raise ValidationError("the mesh has no faceVertexCounts/faceVertexIndices (or they "
                              "are time-sampled)", file=label, field="faceVertexCounts",
                              value=str(prim))
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    if len(counts) == 0 or counts.min() < 3 or counts.sum() != len(indices):
        raise ValidationError("faceVertexCounts must be >= 3 each and sum to the number of "
                              "faceVertexIndices", file=label, field="faceVertexCounts",
                              value=[int(counts.sum()), len(indices)])
    corners, _ = _fan(counts)
    if _default(layer, prim, "orientation") == "leftHanded":
        corners = corners[:, [0, 2, 1]]
    faces = indices[corners]
    uvs, face_uvs = _read_st(layer, prim, corners, indices, vertices.shape[1])
    step = float(np.diff(times).min()) if len(times) > 1 else 1.0
    if len(times) > 1 and not np.allclose(np.diff(times), step, rtol=1e-6, atol=1e-9):
        raise ValidationError("time samples are not evenly spaced", file=label,
                              field="points", value=times[:8].tolist())
    rate = fps if fps is not None else float(layer.timeCodesPerSecond) / step
    root = layer.pseudoRoot
    if root.HasInfo("metersPerUnit"):
        vertices = vertices * float(root.GetInfo("metersPerUnit"))
    if root.HasInfo("upAxis") and str(root.GetInfo("upAxis")).upper() == "Y":
        vertices = to_canonical_frame(vertices, "m", "y")
    return MeshSequence(vertices, faces, fps=rate, uvs=uvs, face_uvs=face_uvs, source=label)


def _read_st(layer: Any, prim: Any, corners: np.ndarray, indices: np.ndarray, n_vertices: int
             ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``primvars:st`` as ``uvs (n_uv, 2)`` and ``face_uvs (F, 3)``, or ``(None, None)``."""
    spec = layer.GetAttributeAtPath(prim.AppendProperty("primvars:st"))
    if spec is None or not spec.HasDefaultValue():
        return None, None
    values = np.asarray(spec.default, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != 2 or len(values) == 0:
        return None, None
    interpolation = spec.GetInfo("interpolation") if spec.HasInfo("interpolation") else ""
    uv_index = _default(layer, prim, "primvars:st:indices")
    if interpolation == "faceVarying":
        per_corner = (np.asarray(uv_index, dtype=np.int64) if uv_index is not None
                      else np.arange(len(indices)))
        if len(per_corner) != len(indices):
            return None, None
        face_uvs = per_corner[corners]
    elif interpolation == "vertex":
        per_vertex = (np.asarray(uv_index, dtype=np.int64) if uv_index is not None
                      else np.arange(n_vertices))
        if len(per_vertex) != n_vertices:
            return None, None
        face_uvs = per_vertex[indices[corners]]
    else:  # constant or uniform uvs carry no texture layout
        return None, None
    if face_uvs.min() < 0 or face_uvs.max() >= len(values):
        return None, None
    return values, face_uvs
