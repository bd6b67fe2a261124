"""Garments bound to a body: procedural skirts and shirts, and MakeHuman ``.mhclo`` garments.

A :class:`GarmentBinding` places every garment vertex at a barycentric point of a body
triangle plus an offset (MakeHuman's own binding scheme), so the same garment can be evaluated
on any body shape ("bound directly to shape B") and skinned with the blend of its triangle's
skinning weights. This is the ground truth that tests and generated data are measured against;
the learned model never sees the binding, only the resulting meshes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy import sparse

from clothlayer.body.skinning import transfer_weights
from clothlayer.errors import FormatError, ValidationError
from clothlayer.typed import FloatArray, IntArray

#: Bones whose vertices a skirt must not wrap (arms hang beside the hips in Anny's rest pose).
_ARM_BONE = re.compile(r"(clavicle|shoulder|arm|wrist|finger|metacarpal|hand)")


@dataclass(frozen=True)
class GarmentBinding:
    """Garment vertices as barycentric body points plus offsets.

    Attributes
    ----------
    triangles : (n, 3) int
        Body vertex indices of each garment vertex's anchor triangle.
    barycentric : (n, 3) float
        Barycentric coordinates in that triangle (rows sum to 1).
    offsets : (n, 3) float
        Offset from the anchor point, metres, in the body's rest frame.
    faces : (F, 3) int
        Garment triangles.
    hang : (n,) float
        0 where the garment holds to the body (waistband), 1 where it hangs free (hem); drives
        the generated dynamics.
    scale_axes : (3, 2) int or None
        MakeHuman reference vertex pairs per axis: offsets scale with the body's extent.
    scale_ref : (3,) float or None
        The reference distances of those pairs.
    """

    triangles: IntArray
    barycentric: FloatArray
    offsets: FloatArray
    faces: IntArray
    hang: FloatArray
    scale_axes: IntArray | None = None
    scale_ref: FloatArray | None = None
    uvs: FloatArray | None = None
    face_uvs: IntArray | None = None

    @property
    def n_vertices(self) -> int:
        """Garment vertex count."""
        return int(self.triangles.shape[0])

    def anchors(self, body_rest: FloatArray) -> FloatArray:
        """Anchor points on a body, ``(n, 3)``."""
        return np.einsum("nk,nkd->nd", self.barycentric, body_rest[self.triangles])

    def rest_vertices(self, body_rest: FloatArray) -> FloatArray:
        """The garment on a body in the standard pose.

        Parameters
        ----------
        body_rest : (V, 3) float

        Returns
        -------
        (n, 3) float64
        """
        offsets = self.offsets
        if self.scale_axes is not None and self.scale_ref is not None:
            extent = np.abs(body_rest[self.scale_axes[:, 0]] - body_rest[self.scale_axes[:, 1]])
            scale = np.diagonal(extent) / self.scale_ref
            offsets = offsets * scale
        return self.anchors(body_rest) + offsets

    def skinning_weights(self, body_weights: sparse.csr_matrix) -> sparse.csr_matrix:
        """Garment skinning weights: the barycentric blend of the anchor triangle's, (n, J)."""
        return transfer_weights(body_weights, self.triangles, self.barycentric)


def _bind_points(points: FloatArray, body_rest: FloatArray, body_faces: IntArray
                 ) -> tuple[IntArray, FloatArray, FloatArray]:
    """Closest body surface point of each point: triangle, barycentric and offset."""
    mesh = trimesh.Trimesh(body_rest, body_faces, process=False)
    closest, _, tri = trimesh.proximity.closest_point(mesh, points)
    corners = body_faces[tri]
    bary = trimesh.triangles.points_to_barycentric(body_rest[corners], closest)
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    anchor = np.einsum("nk,nkd->nd", bary, body_rest[corners])
    return corners.astype(np.int64), bary, points - anchor


def _grid_faces(n_rings: int, n_around: int) -> IntArray:
    """Quads of a ring grid (closed around, open at both ends), split into triangles."""
    r, a = np.meshgrid(np.arange(n_rings - 1), np.arange(n_around), indexing="ij")
    v00 = r * n_around + a
    v01 = r * n_around + (a + 1) % n_around
    v10 = v00 + n_around
    v11 = v01 + n_around
    tris = np.concatenate([np.stack([v00, v10, v11], -1), np.stack([v00, v11, v01], -1)], -1)
    return tris.reshape(-1, 3).astype(np.int64)


def procedural_skirt(
    body_rest: FloatArray, body_faces: IntArray, joint_labels: list[str],
    body_weights: sparse.csr_matrix, *, n_rings: int = 16, n_around: int = 48,
    length: float = 0.22, flare: float = 0.35, ease: float = 0.015,
) -> GarmentBinding:
    """An A-line skirt from the waist down, wide enough that its hem hangs free of the legs.

    Parameters
    ----------
    body_rest : (V, 3) float
        The body it is built on (Anny rest pose: Z-up, pelvis at the origin).
    body_faces : (F, 3) int
    joint_labels : list of str
        Skinning joint names (arm vertices are left out of the fit).
    body_weights : (V, J) sparse
    n_rings, n_around : int
        Resolution: ``n_rings * n_around`` vertices.
    length : float
        Skirt length as a fraction of the body height.
    flare : float
        Extra radius at the hem per metre of length.
    ease : float
        Clearance over the body, metres.
    """
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z_floor = body_rest[:, 2].min()
    arm_cols = [i for i, name in enumerate(joint_labels) if _ARM_BONE.search(name)]
    arm_share = np.asarray(body_weights[:, arm_cols].sum(axis=1)).ravel()
    trunk = body_rest[arm_share < 0.2]
    z_waist = z_floor + 0.60 * height
    z_hem = z_waist - length * height
    zs = np.linspace(z_waist, z_hem, n_rings)
    band = 0.02 * height
    angles = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    # per ring: centre and elliptic radii that clear the trunk and legs, then the A-line flare
    d = np.abs(trunk[None, :, 2] - zs[:, None]) < band  # (R, V')
    counts = np.maximum(d.sum(1), 1)
    cx = (d * trunk[None, :, 0]).sum(1) / counts
    cy = (d * trunk[None, :, 1]).sum(1) / counts
    rx = np.where(d, np.abs(trunk[None, :, 0] - cx[:, None]), 0).max(1) + ease
    ry = np.where(d, np.abs(trunk[None, :, 1] - cy[:, None]), 0).max(1) + ease
    drop = z_waist - zs
    rx = np.maximum.accumulate(rx) + flare * drop
    ry = np.maximum.accumulate(ry) + flare * drop
    pts = np.stack([
        cx[:, None] + rx[:, None] * np.cos(angles)[None],
        cy[:, None] + ry[:, None] * np.sin(angles)[None],
        np.broadcast_to(zs[:, None], (n_rings, n_around)),
    ], axis=-1).reshape(-1, 3)
    tri, bary, off = _bind_points(pts, body_rest, body_faces)
    hang = np.repeat(np.linspace(0.0, 1.0, n_rings), n_around)
    return GarmentBinding(tri, bary, off, _grid_faces(n_rings, n_around), hang)


def procedural_shirt(
    body_rest: FloatArray, body_faces: IntArray, *, clearance: float = 0.012,
    z_range: tuple[float, float] = (0.55, 0.80),
) -> GarmentBinding:
    """A tight garment: the body's torso surface pushed out along its normals.

    Parameters
    ----------
    body_rest : (V, 3) float
    body_faces : (F, 3) int
    clearance : float
        Distance above the skin, metres.
    z_range : (float, float)
        Band of the body height (fractions from the floor) the garment covers.
    """
    mesh = trimesh.Trimesh(body_rest, body_faces, process=False)
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z = (body_rest[:, 2] - body_rest[:, 2].min()) / height
    radial = np.linalg.norm(body_rest[:, :2] - body_rest[:, :2].mean(0), axis=1)
    keep = (z > z_range[0]) & (z < z_range[1]) & (radial < 0.25)
    face_keep = keep[body_faces].all(axis=1)
    used = np.unique(body_faces[face_keep])
    remap = -np.ones(len(body_rest), dtype=np.int64)
    remap[used] = np.arange(len(used))
    faces = remap[body_faces[face_keep]]
    if len(used) < 3:
        raise ValidationError("the shirt band holds no body surface", field="z_range",
                              value=z_range)
    tri = np.repeat(used[:, None], 3, axis=1)
    bary = np.tile([1.0, 0.0, 0.0], (len(used), 1))
    off = mesh.vertex_normals[used] * clearance
    return GarmentBinding(tri, bary, off, faces, np.zeros(len(used)))


# ---------------------------------------------------------------------------- MakeHuman

#: Anny's world transform of the MakeHuman mesh: decimetres Y-up -> metres Z-up, 0.1 * RotX(90°).
_MH_TO_ANNY = 0.1 * np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def load_mhclo(path: str | Path) -> GarmentBinding:
    """Read a MakeHuman ``.mhclo`` garment (CC0 assets) and its ``.obj`` mesh.

    Every garment vertex is ``w1 v1 + w2 v2 + w3 v3 + offset * scale`` on the MakeHuman
    ``hm08`` base mesh (19,158 vertices, helper geometry included: evaluate it on Anny's
    ``anny-full`` topology, whose vertices are the base mesh's in order). Offsets are given in
    MakeHuman's frame and scaled per axis by the distance between two reference vertices
    (``x_scale v1 v2 dist``); they are converted here to Anny's frame (metres, Z-up), with the
    per-axis scaling mapped to Anny's axes (MakeHuman Y is Anny Z).

    Parameters
    ----------
    path : str or Path
        The ``.mhclo`` file; the mesh is the ``obj_file`` it names, beside it.
    """
    path = Path(path)
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise FormatError(f"cannot read garment: {exc}", file=str(path)) from exc
    obj_name = None
    scales: dict[str, tuple[int, int, float]] = {}
    rows: list[list[float]] = []
    in_verts = False
    for line in lines:
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        key = parts[0]
        if key == "obj_file":
            obj_name = parts[1]
        elif key in ("x_scale", "y_scale", "z_scale"):
            scales[key[0]] = (int(parts[1]), int(parts[2]), float(parts[3]))
        elif key == "verts":
            in_verts = True
        elif in_verts and len(parts) == 9 and key.lstrip("-").isdigit():
            rows.append([float(x) for x in parts])
        elif in_verts and key in ("delete_verts", "weights", "z_depth", "material"):
            in_verts = False
        elif in_verts and len(parts) == 1 and key.isdigit():
            rows.append([float(key), float(key), float(key), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    if obj_name is None or not rows:
        raise FormatError("not a MakeHuman .mhclo garment (no obj_file or verts)",
                          file=str(path))
    data = np.asarray(rows)
    tri = data[:, :3].astype(np.int64)
    bary = data[:, 3:6]
    offsets_mh = data[:, 6:9]
    mesh = trimesh.load(path.parent / obj_name, process=False, maintain_order=True,
                        force="mesh")
    if not isinstance(mesh, trimesh.Trimesh):
        raise FormatError("garment mesh is not a triangle mesh", file=obj_name)
    if len(mesh.vertices) != len(tri):
        raise FormatError(
            f"garment mesh has {len(mesh.vertices)} vertices "
            f"but the binding {len(tri)}",
            file=obj_name, field="verts", value=len(tri),
        )
    # MakeHuman axes (x, y, z) become Anny axes (x, -z, y): Anny's x/y/z scales come from
    # MakeHuman's x/z/y reference pairs.
    axes = np.array([scales["x"][:2], scales["z"][:2], scales["y"][:2]], dtype=np.int64)
    ref = 0.1 * np.array([scales["x"][2], scales["z"][2], scales["y"][2]])
    offsets = offsets_mh @ _MH_TO_ANNY.T
    faces = np.asarray(mesh.faces, dtype=np.int64)
    return GarmentBinding(tri, bary / bary.sum(axis=1, keepdims=True), offsets, faces,
                          np.zeros(len(tri)), scale_axes=axes, scale_ref=ref)
