"""USD (``.usdc`` / ``.usd``, Pixar's binary crate) mesh caches, written with ``usd-core``.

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
from clothlayer.errors import ValidationError
from clothlayer.formats.archive import PathLike
from clothlayer.sequence import MeshSequence, Units, UpAxis, from_canonical_frame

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
    target.parent.mkdir(parents=True, exist_ok=True)
    # USD picks the format from the extension: the temporary file ends in .usdc (crate)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp.usdc",
                               dir=target.parent)
    os.close(fd)
    try:
        if not stage.GetRootLayer().Export(tmp):
            raise OSError(f"USD could not write {tmp}")
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
