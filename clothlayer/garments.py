"""Garments bound to a body: procedural skirts and shirts, and MakeHuman ``.mhclo`` garments.

A :class:`GarmentBinding` places every garment vertex at a barycentric point of a body
triangle plus an offset (MakeHuman's own binding scheme), so the same garment can be evaluated
on any body shape ("bound directly to shape B") and skinned with the blend of its triangle's
skinning weights. This is the ground truth that tests and generated data are measured against;
the learned model never sees the binding, only the resulting meshes.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import trimesh
from scipy import sparse
from scipy.sparse import csgraph

from clothlayer.body.skinning import transfer_weights
from clothlayer.errors import FormatError, ValidationError
from clothlayer.typed import FloatArray, IntArray

#: Bones whose vertices a skirt must not wrap (arms hang beside the hips in Anny's rest pose).
_ARM_BONE = re.compile(r"(clavicle|shoulder|arm|wrist|finger|metacarpal|hand)")
#: Leg bones (a dress's section fit stops where the legs part).
_LEG_BONE = re.compile(r"(upperleg|lowerleg|foot|toe)")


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
        return self.anchors(body_rest) + self.offsets * self.offset_scale(body_rest)

    def offset_scale(self, body_rest: FloatArray) -> FloatArray:
        """Per-axis scale of the offsets on a body, ``(3,)`` (ones without reference pairs)."""
        if self.scale_axes is None or self.scale_ref is None:
            return np.ones(3)
        extent = np.abs(body_rest[self.scale_axes[:, 0]] - body_rest[self.scale_axes[:, 1]])
        return np.asarray(np.diagonal(extent) / self.scale_ref, dtype=np.float64)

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


def _arm_share(joint_labels: list[str], body_weights: sparse.csr_matrix) -> FloatArray:
    """Per body vertex, the share of its skinning weight on arm and hand bones, ``(V,)``."""
    return _bone_share(joint_labels, body_weights, _ARM_BONE)


def _bone_share(joint_labels: list[str], body_weights: sparse.csr_matrix,
                pattern: re.Pattern[str]) -> FloatArray:
    """Per body vertex, the share of its skinning weight on the bones ``pattern`` matches."""
    cols = [i for i, name in enumerate(joint_labels) if pattern.search(name)]
    if not cols:
        return np.zeros(body_weights.shape[0])
    return np.asarray(body_weights[:, cols].sum(axis=1)).ravel()


def _ring_garment(
    body_rest: FloatArray, body_faces: IntArray, trunk: FloatArray, *, z_top: float,
    z_hem: float, n_rings: int, n_around: int, flare: float, ease: float, band: float,
    enclose: FloatArray | None = None,
) -> GarmentBinding:
    """A ring-grid tube from ``z_top`` down to ``z_hem`` that clears ``trunk`` and flares.

    Ring ``r`` is an ellipse around the centre of the trunk vertices within ``band`` of its
    height, with radii that clear them by ``ease``, never narrower than the rings above it
    (the tube hangs over the widest part), plus ``flare`` metres per metre of drop.
    ``enclose``, body edges ``(E, 2, 3)``, also grows each ellipse until every point where
    those edges cross its height lies inside it (the corners of a chest section, and the
    faces of a coarse body that span a ring, stick out of the ellipse the extents give).
    Ring 0 is
    the pinnable top band (``hang == 0``), the last ring the hem (``hang == 1``).
    """
    zs = np.linspace(z_top, z_hem, n_rings)
    angles = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    # per ring: centre and elliptic radii that clear the trunk and legs, then the A-line flare
    d = np.abs(trunk[None, :, 2] - zs[:, None]) < band  # (R, V')
    counts = np.maximum(d.sum(1), 1)
    cx = (d * trunk[None, :, 0]).sum(1) / counts
    cy = (d * trunk[None, :, 1]).sum(1) / counts
    rx = np.where(d, np.abs(trunk[None, :, 0] - cx[:, None]), 0).max(1) + ease
    ry = np.where(d, np.abs(trunk[None, :, 1] - cy[:, None]), 0).max(1) + ease
    if enclose is not None:  # grow each ellipse until the body's section at its height fits
        a, b = enclose[:, 0], enclose[:, 1]  # (E, 3) segment ends
        t = (zs[:, None] - a[None, :, 2]) / np.where(b[:, 2] == a[:, 2], np.nan,
                                                     b[:, 2] - a[:, 2])[None]
        crosses = (t >= 0) & (t <= 1)  # (R, E)
        px = a[None, :, 0] + t * (b[None, :, 0] - a[None, :, 0])
        py = a[None, :, 1] + t * (b[None, :, 1] - a[None, :, 1])
        reach = np.sqrt(((px - cx[:, None]) / (rx[:, None] - ease)) ** 2
                        + ((py - cy[:, None]) / (ry[:, None] - ease)) ** 2)
        grow = np.maximum(np.where(crosses, reach, 0).max(1), 1.0)
        rx, ry = (rx - ease) * grow + ease, (ry - ease) * grow + ease
    drop = z_top - zs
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

    Returns
    -------
    GarmentBinding
        ``n_rings * n_around`` vertices, ring 0 the waistband (``hang == 0``).
    """
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z_floor = body_rest[:, 2].min()
    trunk = body_rest[_arm_share(joint_labels, body_weights) < 0.2]
    z_waist = z_floor + 0.60 * height
    return _ring_garment(body_rest, body_faces, trunk, z_top=z_waist,
                         z_hem=z_waist - length * height, n_rings=n_rings, n_around=n_around,
                         flare=flare, ease=ease, band=0.02 * height)


def procedural_dress(
    body_rest: FloatArray, body_faces: IntArray, joint_labels: list[str],
    body_weights: sparse.csr_matrix, *, n_rings: int = 20, n_around: int = 48,
    top: float = 0.72, length: float = 0.40, flare: float = 0.15, ease: float = 0.02,
) -> GarmentBinding:
    """A loose strapless A-line dress from the chest (under the arms) down past the hips.

    The same ring grid as :func:`procedural_skirt`, started at the chest: every ring clears
    the trunk (arms left out) and is never narrower than the rings above it, so the dress
    falls straight from the bust over the hips and flares to the hem. Its top ring is the
    band it hangs from (``hang == 0``, what ``pin="waistband"`` holds).

    Parameters
    ----------
    body_rest : (V, 3) float
        The body it is built on (Anny rest pose: Z-up).
    body_faces : (F, 3) int
    joint_labels : list of str
        Skinning joint names (arm vertices are left out of the fit).
    body_weights : (V, J) sparse
    n_rings, n_around : int
        Resolution: ``n_rings * n_around`` vertices.
    top : float
        Height of the top band as a fraction of the body height from the floor (0.72: the
        chest under the arms of Anny's rest pose).
    length : float
        Dress length (top band to hem) as a fraction of the body height.
    flare : float
        Extra radius at the hem per metre of length.
    ease : float
        Clearance over the body, metres.

    Returns
    -------
    GarmentBinding
        ``n_rings * n_around`` vertices, ring 0 the top band, the last ring the hem.
    """
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z_floor = body_rest[:, 2].min()
    if not 0.3 < top < 0.95:
        raise ValidationError("the dress top must lie between 30 % and 95 % of the height",
                              field="top", value=top)
    if not 0.0 < length < top - 0.02:
        raise ValidationError("the dress length must be positive and end above the floor",
                              field="length", value=length)
    arm = _arm_share(joint_labels, body_weights)
    trunk = body_rest[arm < 0.2]
    edges = trimesh.Trimesh(body_rest, body_faces, process=False).edges_unique
    leg = _bone_share(joint_labels, body_weights, _LEG_BONE)
    # the trunk and the armpits, not the arms and legs (the A-line clears the legs)
    edges = edges[((arm[edges] < 0.5) & (leg[edges] < 0.5)).all(axis=1)]
    z_top = z_floor + top * height
    return _ring_garment(body_rest, body_faces, trunk, z_top=z_top,
                         z_hem=z_top - length * height, n_rings=n_rings, n_around=n_around,
                         flare=flare, ease=ease, band=0.02 * height,
                         enclose=body_rest[edges])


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


# ---------------------------------------------------------------------------- body-surface garments

#: Hand bones (a sleeve or trouser band never takes their vertices).
_HAND_BONE = re.compile(r"(wrist|finger|metacarpal|hand)")
#: Neck and head bones (a T-shirt's collar stops where they take over).
_NECK_BONE = re.compile(r"(neck|head|eye|jaw|tongue|teeth)")
#: Foot bones (trousers stop above the ankles).
_FOOT_BONE = re.compile(r"(foot|toe)")


def connected_pieces(faces: IntArray, n_vertices: int) -> IntArray:
    """The connected piece of every vertex of a triangle mesh, ``(n_vertices,)`` int64.

    A MakeHuman suit: jacket and trousers; Anny's mesh: the skin and the eyeballs.
    """
    rows = faces.ravel()
    cols = np.roll(faces, 1, axis=1).ravel()
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices,) * 2)
    return np.asarray(csgraph.connected_components(graph, directed=False)[1], dtype=np.int64)


def _largest_piece(faces: IntArray, n_vertices: int) -> IntArray:
    """The faces of the largest vertex-connected piece of a face set, ``(F', 3)``."""
    face_piece = connected_pieces(faces, n_vertices)[faces[:, 0]]
    return faces[face_piece == np.bincount(face_piece).argmax()]


def _free_distance(points: FloatArray, normals: FloatArray, mesh: trimesh.Trimesh,
                   max_dist: float, n_steps: int = 16) -> FloatArray:
    """How far each point may move along its normal before another part of the body is nearer.

    A step ``t`` is blocked when the offset point is closer to the body than ``0.9 t`` and its
    closest body point lies more than ``t`` from where it started: another surface (the other
    thigh, the torso beside an arm) has come nearer than the skin it was pushed from. The
    result is the last free step, ``(n,)`` metres (``max_dist`` when nothing blocks).
    """
    steps = max_dist * np.arange(1, n_steps + 1) / n_steps
    q = points[:, None, :] + normals[:, None, :] * steps[None, :, None]  # (n, S, 3)
    closest, dist, _ = trimesh.proximity.closest_point(mesh, q.reshape(-1, 3))
    dist = dist.reshape(len(points), n_steps)
    moved = np.linalg.norm(closest.reshape(q.shape) - points[:, None, :], axis=-1)
    blocked = (dist < 0.9 * steps[None]) & (moved > steps[None])
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), n_steps)
    return np.where(first > 0, steps[np.maximum(first - 1, 0)], 0.0)


def _offset_surface(
    body_rest: FloatArray, body_faces: IntArray, keep: npt.NDArray[np.bool_],
    hang_of: Callable[[FloatArray], FloatArray], ease_top: float, ease_hem: float, *,
    min_ease: float, subdivisions: int, field: str,
) -> GarmentBinding:
    """The body surface of the kept vertices, pushed out along its normals.

    Parameters
    ----------
    body_rest : (V, 3) float
    body_faces : (F, 3) int
    keep : (V,) bool
        Body vertices the garment covers; faces with all three kept, largest piece only.
    hang_of : callable, (n, 3) -> (n,)
        ``hang`` of the garment's (unpushed) vertices: 0 on the band it hangs from, rising to
        the hem; it is then also 0 on the top boundary loop and above its lowest vertex, and
        rescaled to reach 1 at the hem.
    ease_top, ease_hem : float
        Clearance over the skin at ``hang`` 0 and 1 (linear in between), metres. Where the
        normal runs into another part of the body (the crotch, the armpit) the clearance is cut
        to 90 % of the free distance (:func:`_free_distance`), never below ``min_ease``, and
        the cut is smoothed over the neighbours so the surfaces of two legs do not cross.
    min_ease : float
    subdivisions : int
        Midpoint subdivisions of the surface (each multiplies the triangle count by 4).
    field : str
        Named in the error when nothing is covered.
    """
    faces = body_faces[keep[body_faces].all(axis=1)]
    if len(faces) < 4:
        raise ValidationError("the garment covers no body surface", field=field)
    faces = _largest_piece(faces, len(body_rest))
    used = np.unique(faces)
    remap = np.full(len(body_rest), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    vertices, faces = body_rest[used], remap[faces]
    for _ in range(subdivisions):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    surface = trimesh.Trimesh(vertices, faces, process=False)
    normals = np.asarray(surface.vertex_normals)
    # the band it hangs from: the highest boundary loop and everything above its lowest point
    boundary = surface.edges[trimesh.grouping.group_rows(surface.edges_sorted, require_count=1)]
    n_loops, loop = csgraph.connected_components(sparse.coo_matrix(
        (np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])),
        shape=(len(vertices),) * 2), directed=False)
    on_boundary = np.zeros(len(vertices), dtype=bool)
    on_boundary[boundary.ravel()] = True
    loop_z = np.bincount(loop[on_boundary], vertices[on_boundary, 2], n_loops) / np.maximum(
        np.bincount(loop[on_boundary], minlength=n_loops), 1)
    top_loop = on_boundary & (loop == loop_z.argmax())
    hang = np.clip(hang_of(vertices), 0.0, 1.0)
    hang[vertices[:, 2] >= vertices[top_loop, 2].min()] = 0.0
    hang = hang / max(float(hang.max()), 1e-9)  # 1 at the lowest hem vertex
    ease = ease_top + (ease_hem - ease_top) * hang
    body = trimesh.Trimesh(body_rest, body_faces, process=False)
    cap = np.maximum(0.9 * _free_distance(vertices, normals, body, float(ease.max()) / 0.9),
                     min_ease)
    # smooth the cut over the neighbours (an abrupt change of clearance folds the cloth)
    edges = surface.edges_unique
    pairs = (edges.ravel(), edges[:, ::-1].ravel())
    adjacency = sparse.coo_matrix((np.ones(2 * len(edges)), pairs),
                                  shape=(len(vertices),) * 2).tocsr()
    adjacency = sparse.diags(1.0 / np.maximum(adjacency.sum(axis=1).A1, 1)) @ adjacency
    ease = np.minimum(ease, cap)
    for _ in range(3):  # a few averaging sweeps, never above the cut
        ease = np.minimum(0.5 * (ease + adjacency @ ease), cap)
    tri, bary, off = _bind_points(vertices, body_rest, body_faces)
    return GarmentBinding(tri, bary, off + normals * ease[:, None], faces.astype(np.int64),
                          hang)


def _band_hang(z_top: float, z_hem: float) -> Callable[[FloatArray], FloatArray]:
    """``hang`` falling linearly with height: 0 above ``z_top``, 1 at ``z_hem``."""
    def hang(points: FloatArray) -> FloatArray:
        return np.clip((z_top - points[:, 2]) / max(z_top - z_hem, 1e-6), 0.0, 1.0)
    return hang


def procedural_trousers(
    body_rest: FloatArray, body_faces: IntArray, joint_labels: list[str],
    body_weights: sparse.csr_matrix, *, waist: float = 0.60, length: float = 0.45,
    ease_waist: float = 0.01, ease_hem: float = 0.04, band: float = 0.03,
    subdivisions: int = 0,
) -> GarmentBinding:
    """Trousers: the body surface from the waist down both legs, pushed out with growing ease.

    The body between the two heights already has the topology of trousers (the pelvis joined
    to two leg tubes); arms and hands are left out, and only the largest piece is kept. The
    clearance grows from ``ease_waist`` at the waistband to ``ease_hem`` at the hem, cut
    where the normal meets the other leg (the crotch) so the two legs never cross.

    Parameters
    ----------
    body_rest : (V, 3) float
        The body it is built on (Anny rest pose: Z-up).
    body_faces : (F, 3) int
    joint_labels : list of str
        Skinning joint names (arms, hands and feet are left out).
    body_weights : (V, J) sparse
    waist : float
        Waistband height, fraction of the body height from the floor.
    length : float
        Waistband to hem, fraction of the body height (the hem stays above the ankles).
    ease_waist, ease_hem : float
        Clearance over the skin at the waistband and at the hem, metres.
    band : float
        ``hang`` rises linearly from 0 at ``band`` metres under the top to 1 at the hem; the
        waistband (``hang == 0``, what ``pin="waistband"`` holds) is that band and the whole
        top boundary loop with everything above its lowest vertex.
    subdivisions : int
        Midpoint subdivisions of the body's triangles (the resolution otherwise follows the
        body topology's).

    Returns
    -------
    GarmentBinding
        Vertices ``(n,)`` on the covered body surface plus their clearance, ``hang (n,)``.
    """
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z_floor = body_rest[:, 2].min()
    foot = _bone_share(joint_labels, body_weights, _FOOT_BONE) > 0.2
    ankle = float(body_rest[foot, 2].max()) if foot.any() else z_floor + 0.05 * height
    z_waist, z_hem = z_floor + waist * height, z_floor + (waist - length) * height
    if not 0 < length or z_hem <= ankle:
        raise ValidationError("the trouser hem must lie between the waist and the ankles",
                              field="length", value=length)
    keep = ((_arm_share(joint_labels, body_weights) < 0.2) & ~foot
            & (body_rest[:, 2] <= z_waist) & (body_rest[:, 2] >= z_hem))
    top = float(body_rest[keep, 2].max()) if keep.any() else z_waist
    return _offset_surface(body_rest, body_faces, keep, _band_hang(top - band, z_hem),
                           ease_waist, ease_hem, min_ease=min(ease_waist, 0.006),
                           subdivisions=subdivisions, field="length")


def arm_progress(body_rest: FloatArray, joint_labels: list[str],
                 body_weights: sparse.csr_matrix) -> tuple[FloatArray, FloatArray]:
    """How far along its arm each body vertex lies, and that arm's length.

    Each arm's axis runs from its shoulder seam (the vertices whose skinning is 30-70 % arm
    bones) to its wrist (the mean hand vertex); the side is the sign of ``x``.

    Parameters
    ----------
    body_rest : (V, 3) float
    joint_labels : list of str
    body_weights : (V, J) sparse

    Returns
    -------
    along : (V,) float64
        Distance along the arm axis of the vertex's side from the seam, metres (negative
        towards the torso).
    length : (V,) float64
        Seam-to-wrist length of that arm, metres.

    Raises
    ------
    ValidationError
        When the body has no arm on a side (``field="sleeve"``).
    """
    arm = _arm_share(joint_labels, body_weights)
    hand = _bone_share(joint_labels, body_weights, _HAND_BONE) > 0.2
    along, length = np.zeros(len(body_rest)), np.ones(len(body_rest))
    for side in (body_rest[:, 0] >= 0, body_rest[:, 0] < 0):  # the two arms
        seam = side & (arm > 0.3) & (arm < 0.7) & ~hand
        wrist = side & hand
        if not seam.any() or not wrist.any():
            raise ValidationError("the body has no arms to put sleeves on", field="sleeve")
        root, tip = body_rest[seam].mean(axis=0), body_rest[wrist].mean(axis=0)
        span = float(np.linalg.norm(tip - root))
        along[side] = (body_rest[side] - root) @ ((tip - root) / span)
        length[side] = span
    return along, length


def procedural_tshirt(
    body_rest: FloatArray, body_faces: IntArray, joint_labels: list[str],
    body_weights: sparse.csr_matrix, *, hem: float = 0.52, sleeve: float = 0.3,
    ease_top: float = 0.012, ease_hem: float = 0.035, band: float = 0.03,
    subdivisions: int = 0,
) -> GarmentBinding:
    """A loose T-shirt: torso and short sleeves, the body surface pushed out with ease.

    Covers the trunk from the neck (where neck and head bones take over) down to the hem, and
    each arm from the shoulder out to ``sleeve`` of its length (measured along the arm from
    where the arm's skinning takes over to the wrist). The clearance grows from ``ease_top``
    at the shoulders to ``ease_hem`` at the hem, cut where a normal meets another part of the
    body (the torso under a sleeve).

    Parameters
    ----------
    body_rest : (V, 3) float
        The body it is built on (Anny rest pose: Z-up, arms held out).
    body_faces : (F, 3) int
    joint_labels : list of str
        Skinning joint names (arm, hand and neck bones decide the cut).
    body_weights : (V, J) sparse
    hem : float
        Hem height as a fraction of the body height from the floor.
    sleeve : float
        Sleeve length as a fraction of the arm (shoulder seam to wrist).
    ease_top, ease_hem : float
        Clearance over the skin at the shoulders and at the hem, metres.
    band : float
        ``hang`` rises linearly with the drop from 0 at ``band`` metres under the top to 1 at
        the hem; the band it hangs from (``hang == 0``) is that band and the whole collar loop
        with everything above its lowest vertex (the shoulders).
    subdivisions : int
        Midpoint subdivisions of the body's triangles.

    Returns
    -------
    GarmentBinding
    """
    if not 0.0 < sleeve < 1.0:
        raise ValidationError("the sleeve length must lie in (0, 1) of the arm",
                              field="sleeve", value=sleeve)
    height = body_rest[:, 2].max() - body_rest[:, 2].min()
    z_floor = body_rest[:, 2].min()
    arm = _arm_share(joint_labels, body_weights)
    hand = _bone_share(joint_labels, body_weights, _HAND_BONE) > 0.2
    neck = _bone_share(joint_labels, body_weights, _NECK_BONE) > 0.5
    along, arm_length = arm_progress(body_rest, joint_labels, body_weights)
    within = (arm < 0.5) | (along <= sleeve * arm_length)
    z_hem = z_floor + hem * height
    keep = ~hand & ~neck & within & (body_rest[:, 2] >= z_hem)
    if not keep.any():
        raise ValidationError("the T-shirt covers no body surface", field="hem", value=hem)
    top = float(body_rest[keep, 2].max())
    if not z_hem < top - band:
        raise ValidationError("the T-shirt hem must lie under its shoulders", field="hem",
                              value=hem)
    return _offset_surface(body_rest, body_faces, keep, _band_hang(top - band, z_hem),
                           ease_top, ease_hem, min_ease=min(ease_top, 0.006),
                           subdivisions=subdivisions, field="hem")


def clear_of_body(binding: GarmentBinding, garment_body_rest: FloatArray,
                  collider_rest: FloatArray, collider_faces: IntArray, *,
                  clearance: float = 0.006) -> GarmentBinding:
    """The garment with every vertex lifted at least ``clearance`` off a collider's skin.

    MakeHuman garments dip into the body where MakeHuman hides the skin under them
    (``delete_verts``), up to about a centimetre on Anny; a cloth solver started there pushes
    them out violently. Each vertex inside the collider, or nearer than ``clearance``, is moved
    to its closest skin point plus ``clearance`` along that face's normal (inside: the offset
    to the closest point runs against the face normal); the move is folded into the offsets,
    so it follows the body shape like the rest of the binding.

    Parameters
    ----------
    binding : GarmentBinding
    garment_body_rest : (V, 3) float
        The rest vertices of the topology the binding refers to (``anny-full`` for MakeHuman).
    collider_rest : (W, 3) float
        The collider's rest vertices in the same shape and frame.
    collider_faces : (F, 3) int
    clearance : float
        Metres.

    Returns
    -------
    GarmentBinding
        The same topology and anchors, new offsets.
    """
    points = binding.rest_vertices(garment_body_rest)
    mesh = trimesh.Trimesh(collider_rest, collider_faces, process=False)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, points)
    normal = np.asarray(mesh.face_normals)[tri]
    inside = np.einsum("nd,nd->n", points - closest, normal) < 0
    move = inside | (dist < clearance)
    delta = np.where(move[:, None], closest + normal * clearance - points, 0.0)
    offsets = binding.offsets + delta / binding.offset_scale(garment_body_rest)
    return dataclasses.replace(binding, offsets=offsets)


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
