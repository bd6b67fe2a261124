"""The surface a multi-view capture stage would record: a visual hull carried as one template.

A multi-view reconstruction (Vlasic et al. 2008: a scan of the dressed actor deformed to fit
the silhouettes of 8 cameras) is one watertight surface with one topology over all frames:
what no camera separates stays closed - the legs under a skirt share one volume, closed at
the hem, fingers are fused, an arm held against the torso is merged with it. A garment
skinned over a body (:func:`clothlayer.known_truth.dressed_capture`) is open at the hem and
made of separate surfaces, a different problem for body estimation.

:func:`visual_hull` builds such a surface from one frame of body and garment: silhouettes
from a ring of virtual cameras (:data:`CAMERA_AZIMUTHS_DEG`, :data:`CAMERA_ELEVATIONS_DEG`),
carved on a voxel grid, the largest solid kept and its cavities filled, iso-surfaced by
marching cubes and decimated to a capture's vertex count (libigl's ``marching_cubes`` and
``decimate``, already a dependency for the winding number). :func:`bind_template` then
carries that template to every frame as a capture's template is carried: each template
vertex rides on the nearest point of the source surface (body or garment); vertices far from
every surface (the membrane closing a skirt's hem) and those on a seam between parts that
move apart (the web between a hand and the hip it was fused with) follow the harmonic blend
of their neighbours' motion, so the membrane stretches evenly instead of tearing along one
edge (:class:`TemplateBinding`). :func:`edge_stretch` and :func:`folded_faces` measure how
well that went.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from clothlayer.typed import FloatArray, IntArray

#: Camera azimuths (degrees about Z): 16 around the actor. Vlasic et al.'s stage had 8, but
#: their template was a laser scan, accurate wherever a camera sees; a visual hull of only 8
#: views grows phantom wedges between the legs and octagonal limbs (a 20 cm skirt's hull
#: bulges 1.6 cm between views). 16 views keep the property that matters - nothing a ring of
#: cameras cannot separate is ever separated - and come closer to a scanned template's shape
#: (the small body in the skirt, CMU 131_01 frame 0: 121 L against 8 views' 128 L, the hull
#: a median 10.6 mm from the actor against 12.9 mm).
CAMERA_AZIMUTHS_DEG = tuple(22.5 * i for i in range(16))
#: Camera elevations (degrees above the horizontal through the actor's centre), alternating
#: around the ring: a capture stage mounts its cameras at and above the actor's middle,
#: never below, so no view looks up into a skirt and its hem stays closed.
CAMERA_ELEVATIONS_DEG = (5.0, 20.0)
#: Camera distance from the actor's centre, metres (a capture stage's radius).
CAMERA_DISTANCE_M = 4.0
#: Voxel edge, metres: fine enough for a hand, and marching cubes gives ~5x the target
#: vertex count (48-56k on the small body in a skirt or dress), so the decimation picks the
#: shape rather than the grid's steps.
VOXEL_M = 0.008
#: Pixel footprint at the actor, in voxels: half a voxel, so the silhouettes are finer than
#: the carving.
PIXEL_PER_VOXEL = 0.5
#: Smoothing of the carved volume's signed distance before iso-surfacing, voxels (Gaussian
#: sigma): takes the grid's steps off without rounding a finger away.
SMOOTHING_VOXELS = 0.75
#: The surface is placed this far outside the carved volume, metres: the clothing and skin
#: a capture records lie over the body, and the smoothing and the decimation pull convex
#: parts in by a few millimetres.
MARGIN_M = 0.005
#: Vertex count of a capture's template (crane: 10,002).
TEMPLATE_VERTICES = 10_002
#: Template vertices closer than this to the source surface follow their anchor (full
#: confidence); beyond :data:`BLEND_FAR_M` they follow their neighbours alone; in between a
#: smooth mix (metres). The hull lies 5-15 mm over skin and garment (half of it within
#: 10 mm); a hem membrane or an armpit web lies centimetres from both sides.
BLEND_NEAR_M = 0.015
BLEND_FAR_M = 0.04
#: Weight of the membrane term against a fully confident vertex's own anchor (per edge):
#: small, so a vertex on the actor stays on its anchor (an edge pulls at 2 % of it).
FILL_STIFFNESS = 0.02
#: An edge whose two anchors move apart (or together) by more than this factor over the
#: sequence marks a seam of parts that separate; by :data:`TEAR_FULL` its vertices follow
#: their neighbours alone; the mark spreads :data:`TEAR_RINGS` rings, fading by
#: :data:`TEAR_DECAY` per ring, so the stretch spreads over a few centimetres of membrane.
TEAR_START = 1.3
TEAR_FULL = 2.0
TEAR_RINGS = 4
TEAR_DECAY = 0.85


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking at a point.

    Attributes
    ----------
    centre : (3,) float
        Position, metres.
    rotation : (3, 3) float
        World to camera rows: right, down, forward.
    focal_px : float
    size_px : (int, int)
        Image width and height.
    """

    centre: FloatArray
    rotation: FloatArray
    focal_px: float
    size_px: tuple[int, int]

    def project(self, points: FloatArray) -> FloatArray:
        """Pixel coordinates (column, row) of world points, ``(n, 3) -> (n, 2)``."""
        cam = (np.asarray(points, dtype=np.float64) - self.centre) @ self.rotation.T
        z = np.maximum(cam[:, 2], 1e-6)
        return np.stack([self.focal_px * cam[:, 0] / z + self.size_px[0] / 2,
                         self.focal_px * cam[:, 1] / z + self.size_px[1] / 2], axis=1)


def stage_cameras(lower: FloatArray, upper: FloatArray, pixel_m: float) -> list[Camera]:
    """The ring of cameras around an actor's bounding box (see :data:`CAMERA_AZIMUTHS_DEG`).

    Parameters
    ----------
    lower, upper : (3,) float
        The actor's bounding box, Z-up.
    pixel_m : float
        Pixel footprint at the box centre, metres.
    """
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    target = (lower + upper) / 2
    focal = CAMERA_DISTANCE_M / pixel_m
    # the box seen from the camera distance, with room for perspective and a margin
    radius = float(np.linalg.norm(upper - lower)) / 2 * 1.15
    side = int(np.ceil(2 * radius * focal / (CAMERA_DISTANCE_M - radius)))
    out = []
    for i, az in enumerate(np.radians(CAMERA_AZIMUTHS_DEG)):
        el = np.radians(CAMERA_ELEVATIONS_DEG[i % len(CAMERA_ELEVATIONS_DEG)])
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        centre = target + CAMERA_DISTANCE_M * direction
        forward = -direction
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        out.append(Camera(centre, np.stack([right, down, forward]), focal, (side, side)))
    return out


def triangle_pixels(x: FloatArray, y: FloatArray, width: int, height: int,
                    tolerance: float = 0.0) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """The pixels whose centre lies in a triangle, for every triangle at once.

    Every triangle's bounding-box pixels are enumerated together (ragged, by ``np.repeat``)
    and kept where the pixel centre's barycentric coordinates are all at least
    ``-tolerance``; degenerate triangles cover nothing.

    Parameters
    ----------
    x, y : (F, 3) float
        The corners' pixel coordinates (column, row; pixel ``(i, j)`` spans ``[i, i + 1)``).
    width, height : int
        The image's size; pixels outside it are not enumerated.
    tolerance : float
        Slack on the barycentric test (a renderer keeps pixels on shared edges).

    Returns
    -------
    face, column, row : (S,) int
        One entry per covered pixel of each triangle.
    barycentric : (S, 3) float
        The pixel centre's coordinates in its triangle.
    """
    x0 = np.clip(np.floor(x.min(1)), 0, width - 1).astype(np.int64)
    x1 = np.clip(np.ceil(x.max(1)), 0, width - 1).astype(np.int64)
    y0 = np.clip(np.floor(y.min(1)), 0, height - 1).astype(np.int64)
    y1 = np.clip(np.ceil(y.max(1)), 0, height - 1).astype(np.int64)
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    counts = bw * bh
    face = np.repeat(np.arange(len(x)), counts)
    local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    cx = x0[face] + local % bw[face]
    cy = y0[face] + local // bw[face]
    sx, sy = cx + 0.5, cy + 0.5
    xa, xb, xc = x[face, 0], x[face, 1], x[face, 2]
    ya, yb, yc = y[face, 0], y[face, 1], y[face, 2]
    det = (yb - yc) * (xa - xc) + (xc - xb) * (ya - yc)
    ok = np.abs(det) > 1e-12
    det = np.where(ok, det, 1.0)
    l0 = ((yb - yc) * (sx - xc) + (xc - xb) * (sy - yc)) / det
    l1 = ((yc - ya) * (sx - xc) + (xa - xc) * (sy - yc)) / det
    l2 = 1.0 - l0 - l1
    inside = ok & (l0 >= -tolerance) & (l1 >= -tolerance) & (l2 >= -tolerance)
    return (face[inside], cx[inside], cy[inside],
            np.stack([l0[inside], l1[inside], l2[inside]], axis=1))


def silhouette(camera: Camera, vertices: FloatArray, faces: IntArray) -> np.ndarray:
    """The pixels a mesh covers in a camera's image, ``(height, width)`` bool.

    The pixels whose centre lies in a triangle (:func:`triangle_pixels`) and those holding a
    vertex, grown by one pixel, so a sliver thinner than a pixel still shows (a silhouette
    errs on the side of covering: the hull must hold the actor).
    """
    w, h = camera.size_px
    px = camera.project(vertices)
    _, cx, cy, _ = triangle_pixels(px[faces, 0], px[faces, 1], w, h)
    mask = np.zeros((h, w), dtype=bool)
    mask[cy, cx] = True
    # vertices too: a triangle seen edge-on covers no pixel centre
    vx = np.clip(px[:, 0].astype(np.int64), 0, w - 1)
    vy = np.clip(px[:, 1].astype(np.int64), 0, h - 1)
    mask[vy, vx] = True
    return np.asarray(ndimage.binary_dilation(mask, iterations=1))


@dataclass(frozen=True)
class HullReport:
    """What building a hull measured.

    Attributes
    ----------
    cameras : int
    voxels : (3,) int
        Grid size.
    marching_cubes_vertices : int
        Vertices before decimation.
    dropped_share : float
        Share of the carved volume outside the largest solid (dropped).
    filled_share : float
        Share of the kept volume that were cavities (filled).
    """

    cameras: int
    voxels: tuple[int, int, int]
    marching_cubes_vertices: int
    dropped_share: float
    filled_share: float


def visual_hull(vertices: FloatArray, faces: IntArray, *,
                n_vertices: int = TEMPLATE_VERTICES) -> tuple[FloatArray, IntArray, HullReport]:
    """The visual hull of a mesh (one frame of body plus garment), as a capture's template.

    Parameters
    ----------
    vertices : (n, 3) float
        The actor: every surface that should appear in the capture (Z-up, metres).
    faces : (F, 3) int
    n_vertices : int
        Vertex count to decimate to (a closed genus-0 mesh of V vertices has 2V - 4 faces).

    Returns
    -------
    vertices : (m, 3) float64
    faces : (2m - 4 + 4g, 3) int64
        Outward-facing triangles of one closed surface (``g`` its genus, usually 0).
    report : HullReport
    """
    import igl

    # to a micrometre: the decimation's collapse order hangs on ties of edge lengths, so
    # round-off from another thread count (torch's posing) could pinch a different handle
    v = np.round(np.asarray(vertices, dtype=np.float64), 6)
    f = np.asarray(faces, dtype=np.int64)
    pad = 4 * VOXEL_M + MARGIN_M
    lower, upper = v.min(0) - pad, v.max(0) + pad
    cameras = stage_cameras(lower, upper, PIXEL_PER_VOXEL * VOXEL_M)
    masks = [silhouette(cam, v, f) for cam in cameras]
    shape = tuple(int(s) for s in np.ceil((upper - lower) / VOXEL_M).astype(np.int64) + 1)
    # coarse to fine: carve a grid of twice the voxel, then test only the fine voxels near
    # its boundary (those deep inside it are inside every silhouette, up to gaps narrower
    # than two voxels - which a capture fuses anyway)
    coarse_shape = tuple((s + 1) // 2 for s in shape)
    coarse = _carve(cameras, masks, lower + VOXEL_M / 2, 2 * VOXEL_M,
                    np.ones(coarse_shape, dtype=bool))
    near = ndimage.binary_dilation(coarse) & ~ndimage.binary_erosion(coarse)
    up = np.ones(3 * (2,), dtype=bool)
    candidates = np.kron(near, up)[:shape[0], :shape[1], :shape[2]]
    inner = np.kron(coarse & ~near, up)[:shape[0], :shape[1], :shape[2]]
    solid = inner | _carve(cameras, masks, lower, VOXEL_M, candidates)
    carved = int(solid.sum())
    labels, n = ndimage.label(solid)
    if n > 1:
        sizes = np.bincount(labels.ravel())[1:]
        solid = labels == 1 + int(np.argmax(sizes))
    kept = int(solid.sum())
    solid = np.asarray(ndimage.binary_fill_holes(solid))
    filled = int(solid.sum()) - kept
    # a signed distance (voxels, positive inside), smoothed so the iso-surface is not stepped
    field = (ndimage.distance_transform_edt(solid) - ndimage.distance_transform_edt(~solid)
             - 0.5 * solid + 0.5 * ~solid)
    field = ndimage.gaussian_filter(field, SMOOTHING_VOXELS)
    nx, ny, nz = shape
    # libigl indexes corner (x, y, z) at x + y * nx + z * nx * ny
    s = np.ascontiguousarray(field.transpose(2, 1, 0).ravel())
    gz, gy, gx = np.meshgrid(*(lower[i] + VOXEL_M * np.arange(shape[i]) for i in (2, 1, 0)),
                             indexing="ij")
    gv = np.ascontiguousarray(np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1))
    mv, mf, _ = igl.marching_cubes(-s, gv, nx, ny, nz, MARGIN_M / VOXEL_M)
    mv, mf = _weld(np.asarray(mv), np.asarray(mf))
    n_marched = len(mv)
    target = 2 * n_vertices - 4
    if len(mf) > target:
        # shortest edge first, collapsed to its midpoint: even triangles like a capture's
        # template (quadric collapses keep flat regions coarse), and 4x faster than qslim
        dv, df, _, _ = igl.decimate(np.asfortranarray(mv), np.asfortranarray(mf, dtype=np.int32),
                                    target)
        mv, mf = np.asarray(dv, dtype=np.float64), np.asarray(df, dtype=np.int64)
    # the edge collapses can pinch a thin handle (a hand on the hip) off into a sliver
    mv, mf = _largest_surface(*_weld(mv, mf))
    if _signed_volume(mv, mf) < 0:
        mf = mf[:, ::-1]
    report = HullReport(len(cameras), (nx, ny, nz), n_marched, 1.0 - kept / max(carved, 1),
                        filled / max(int(solid.sum()), 1))
    return mv, np.ascontiguousarray(mf), report


def _carve(cameras: list[Camera], masks: list[np.ndarray], origin: FloatArray, step: float,
           candidates: np.ndarray) -> np.ndarray:
    """The candidate voxels whose centres every camera sees inside its silhouette, (X, Y, Z)."""
    idx = np.flatnonzero(candidates)
    keep = np.ones(len(idx), dtype=bool)
    ijk = np.stack(np.unravel_index(idx, candidates.shape), axis=1)
    points = origin + step * ijk
    for cam, mask in zip(cameras, masks, strict=True):  # one silhouette per camera
        live = np.flatnonzero(keep)
        px = cam.project(points[live]).astype(np.int64)
        h, w = mask.shape
        seen = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        inside = np.zeros(len(live), dtype=bool)
        inside[seen] = mask[px[seen, 1], px[seen, 0]]
        keep[live[~inside]] = False
    out = np.zeros(candidates.shape, dtype=bool)
    out.flat[idx[keep]] = True
    return out


def _weld(vertices: FloatArray, faces: IntArray) -> tuple[FloatArray, IntArray]:
    """Drop unreferenced vertices and degenerate faces."""
    f = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
              & (faces[:, 0] != faces[:, 2])]
    used = np.unique(f)
    remap = -np.ones(len(vertices), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.asarray(vertices[used], dtype=np.float64), remap[f]


def _largest_surface(vertices: FloatArray, faces: IntArray) -> tuple[FloatArray, IntArray]:
    """The connected piece with the most faces."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(vertices)
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, labels = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                                shape=(n, n)), directed=False)
    face_label = labels[faces[:, 0]]
    biggest = np.argmax(np.bincount(face_label))
    return _weld(vertices, faces[face_label == biggest])


def _signed_volume(vertices: FloatArray, faces: IntArray) -> float:
    t = vertices[faces]
    return float(np.einsum("fk,fk->f", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


def surface_topology(vertices: FloatArray, faces: IntArray) -> dict[str, int | bool]:
    """Components, boundary edges, non-manifold edges and genus of a triangle mesh.

    Returns
    -------
    dict
        ``components`` (connected by faces), ``boundary_edges`` (used by one face),
        ``nonmanifold_edges`` (by more than two), ``watertight`` (neither), ``euler``
        (V - E + F) and ``genus`` ((2 - euler) / 2 of a closed connected surface; -1
        otherwise).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    used = np.unique(f)
    n = len(vertices)
    adj = coo_matrix((np.ones(len(uniq)), (uniq[:, 0], uniq[:, 1])), shape=(n, n))
    _, labels = connected_components(adj, directed=False)
    components = len(np.unique(labels[used]))
    boundary = int((counts == 1).sum())
    nonmanifold = int((counts > 2).sum())
    euler = len(used) - len(uniq) + len(f)
    closed = boundary == 0 and nonmanifold == 0
    genus = (2 - euler) // 2 if closed and components == 1 else -1
    return {"components": components, "boundary_edges": boundary,
            "nonmanifold_edges": nonmanifold, "watertight": closed, "euler": euler,
            "genus": genus}


def _vertex_frames(vertices: FloatArray, faces: IntArray) -> FloatArray:
    """An orthonormal frame per vertex and frame, ``(T, n, 3, 3)`` rows tangent, bitangent,
    normal: the area-weighted normal and the direction to one fixed neighbour, made
    orthogonal to it. The faces' own orientation is used as given (a frame's sign
    convention only has to be the same on every frame)."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[:, faces]  # (T, F, 3, 3)
    fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    normal = np.zeros((v.shape[1], v.shape[0], 3))  # vertex-major for the scatter
    for k in range(3):  # the three corners of every face, over all frames at once
        np.add.at(normal, faces[:, k], fn.transpose(1, 0, 2))
    normal = normal.transpose(1, 0, 2)
    neighbour = np.arange(v.shape[1])
    neighbour[faces[:, 0]] = faces[:, 1]
    neighbour[faces[:, 1]] = faces[:, 2]
    neighbour[faces[:, 2]] = faces[:, 0]
    return _frames(normal, v[:, neighbour] - v)


def _frames(normal: FloatArray, towards: FloatArray) -> FloatArray:
    """Orthonormal frames ``(..., 3, 3)`` from a normal and a direction in the tangent plane."""
    n = normal / np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    t = towards - np.einsum("...k,...k->...", towards, n)[..., None] * n
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
    return np.stack([t, np.cross(n, t), n], axis=-2)


@dataclass(frozen=True)
class TemplateBinding:
    """Template vertices attached to a source surface, so they follow it frame by frame.

    Each template vertex rides on the closest point of the source surface at the binding
    frame (a triangle, barycentrics, and the vertex's coordinates in the frame there: the
    normal part is its offset, the tangential parts ~0). That is what a capture's template
    does where it lies on the actor; where it spans a gap no camera saw into (the membrane
    closing a skirt's hem, the web between a hand and the hip), its nearest point is an
    accident of distance and neighbours bound to two parts that move apart would tear the
    membrane along one seam. So the motion is blended: each vertex's displacement from the
    binding frame minimises ``sum_i c_i |d_i - b_i|^2 + FILL_STIFFNESS * sum_edges |d_i -
    d_j|^2`` with ``b_i`` its bound displacement and ``c_i`` its confidence, 1 on the
    source surface (closer than :data:`BLEND_NEAR_M`) falling smoothly to 0 at
    :data:`BLEND_FAR_M`: far vertices take the harmonic blend of the displacements around
    them, so a membrane stretches evenly between the hem and the legs.

    Attributes
    ----------
    template : (m, 3) float
        The template on the binding frame.
    faces : (F', 3) int
        The template's triangles.
    triangles : (m, 3) int
        Source vertex indices of each template vertex's anchor triangle.
    barycentric : (m, 3) float
    local : (m, 3) float
        Coordinates in the anchor point's frame (tangent, bitangent, normal).
    confidence : (m,) float
    distance : (m,) float
        Distance of each template vertex to the source surface on the binding frame, metres.
    source_faces : (F, 3) int
    """

    template: FloatArray
    faces: IntArray
    triangles: IntArray
    barycentric: FloatArray
    local: FloatArray
    confidence: FloatArray
    distance: FloatArray
    source_faces: IntArray

    def bound(self, source: FloatArray) -> FloatArray:
        """Each template vertex at its own anchor on every frame (no blending), (T, m, 3)."""
        s = np.asarray(source, dtype=np.float64)
        frames = _vertex_frames(s, self.source_faces)  # (T, n, 3, 3)
        corners = s[:, self.triangles]  # (T, m, 3, 3)
        point = np.einsum("mk,tmkd->tmd", self.barycentric, corners)
        nrm = np.einsum("mk,tmkd->tmd", self.barycentric, frames[:, self.triangles, 2])
        frame = _frames(nrm, corners[:, :, 1] - corners[:, :, 0])
        return np.asarray(point + np.einsum("mj,tmjd->tmd", self.local, frame))

    def pose(self, source: FloatArray) -> FloatArray:
        """The template on every frame of the source surface.

        The seams are found over the frames given (an edge whose anchors part anywhere in
        them), so pose a whole sequence at once: a sub-range may blend fewer vertices.

        Parameters
        ----------
        source : (T, n, 3) float
            The source surface (same topology as at binding).

        Returns
        -------
        (T, m, 3) float64
            Exactly the template on the binding frame.
        """
        from scipy.sparse import csr_matrix, diags
        from scipy.sparse.linalg import splu

        bound = self.bound(source)  # (T, m, 3)
        m = len(self.template)
        e = np.unique(np.sort(self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
        adj = csr_matrix((np.ones(2 * len(e)), (e.ravel(), e[:, ::-1].ravel())), shape=(m, m))
        lap = diags(np.asarray(adj.sum(axis=1)).ravel()) - adj
        # where neighbours ride on parts that move apart (a hand leaving the hip it was fused
        # with), the seam between them would tear: trust such vertices, and a few rings
        # around them, less, so the membrane between spreads the stretch
        ratio = (np.linalg.norm(bound[:, e[:, 0]] - bound[:, e[:, 1]], axis=-1)
                 / np.maximum(np.linalg.norm(self.template[e[:, 0]] - self.template[e[:, 1]],
                                             axis=-1), 1e-9))
        worst = np.maximum(ratio, 1.0 / np.maximum(ratio, 1e-9)).max(axis=0)  # (E,)
        u = np.clip((worst - TEAR_START) / (TEAR_FULL - TEAR_START), 0.0, 1.0)
        tear = np.zeros(m)
        np.maximum.at(tear, e.ravel(), np.repeat(u * u * (3 - 2 * u), 2))
        for _ in range(TEAR_RINGS):  # spread over the rings around the seam
            tear = np.maximum(tear, TEAR_DECAY * adj.multiply(tear[None, :]).max(axis=1)
                              .toarray().ravel())
        c = np.maximum(self.confidence * (1.0 - tear), 1e-6)
        solve = splu((diags(c) + FILL_STIFFNESS * lap).tocsc())
        # blend what is left after the best rigid motion of the whole template (a turn of
        # the actor is no membrane stretch: the blend reproduces it exactly)
        rot, shift = _rigid_fit(self.template, bound, c)
        rigid = np.einsum("tij,mj->tmi", rot, self.template) + shift[:, None]
        t = bound.shape[0]
        rhs = (c[:, None, None] * (bound - rigid).transpose(1, 0, 2)).reshape(m, -1)
        d = solve.solve(rhs).reshape(m, t, 3).transpose(1, 0, 2)  # all frames at once
        return np.asarray(rigid + d)


def bind_template(template: FloatArray, faces: IntArray, source: FloatArray,
                  source_faces: IntArray) -> TemplateBinding:
    """Attach a template to a source surface on one frame (see :class:`TemplateBinding`).

    Parameters
    ----------
    template : (m, 3) float
        The template on the binding frame.
    faces : (F', 3) int
        Its triangles.
    source : (n, 3) float
        The source surface (body and garment, one vertex array) on the same frame.
    source_faces : (F, 3) int

    Returns
    -------
    TemplateBinding
    """
    import igl

    x = np.asarray(template, dtype=np.float64)
    s = np.asarray(source, dtype=np.float64)
    sf = np.asarray(source_faces, dtype=np.int64)
    sq, tri, closest = igl.point_mesh_squared_distance(x, s, sf)
    corners = sf[np.asarray(tri, dtype=np.int64)]
    a, b, c = (np.ascontiguousarray(s[corners[:, k]]) for k in range(3))
    bary = np.asarray(igl.barycentric_coordinates(np.ascontiguousarray(closest), a, b, c))
    bary = np.clip(bary, 0.0, None)
    bary /= np.maximum(bary.sum(1, keepdims=True), 1e-12)
    frames = _vertex_frames(s[None], sf)[0]  # (n, 3, 3)
    point = np.einsum("mk,mkd->md", bary, s[corners])
    nrm = np.einsum("mk,mkd->md", bary, frames[corners, 2])
    local = np.einsum("mjd,md->mj", _frames(nrm, b - a), x - point)
    d = np.sqrt(np.asarray(sq))
    u = np.clip((d - BLEND_NEAR_M) / (BLEND_FAR_M - BLEND_NEAR_M), 0.0, 1.0)
    confidence = 1.0 - u * u * (3 - 2 * u)
    return TemplateBinding(x, np.asarray(faces, dtype=np.int64), corners, bary, local,
                           confidence, d, sf)


def _rigid_fit(points: FloatArray, targets: FloatArray,
               weights: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted least-squares rotation and translation taking ``points (m, 3)`` to each
    frame of ``targets (T, m, 3)`` (Kabsch), ``(T, 3, 3)`` and ``(T, 3)``."""
    w = weights / weights.sum()
    p0 = w @ points
    q0 = np.einsum("m,tmd->td", w, targets)
    cov = np.einsum("m,mi,tmj->tij", w, points - p0, targets - q0[:, None])
    u, _, vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", u, vt)))
    fix = np.tile(np.eye(3), (len(cov), 1, 1))
    fix[:, 2, 2] = sign
    rot = np.einsum("tji,tjk,tlk->til", vt, fix, u)  # V diag(1, 1, sign) U^T
    return rot, q0 - np.einsum("tij,j->ti", rot, p0)


def edge_stretch(vertices: FloatArray, faces: IntArray) -> FloatArray:
    """Each edge's length on every frame over its length on frame 0, ``(T, E)``."""
    e = np.unique(np.sort(np.asarray(faces)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1),
                  axis=0)
    length = np.linalg.norm(vertices[:, e[:, 0]] - vertices[:, e[:, 1]], axis=-1)
    return np.asarray(length / np.maximum(length[:1], 1e-12))


def folded_faces(vertices: FloatArray, faces: IntArray, angle_deg: float = 120.0) -> IntArray:
    """Per frame, the faces that meet a neighbour across an edge at more than ``angle_deg``
    between their normals (folded over it), ``(T,)``."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(len(f)), 3)
    key = e[:, 0] * (int(e.max()) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    k = key[order]
    pair = np.flatnonzero(k[1:] == k[:-1])
    fa, fb = owner[order][pair], owner[order][pair + 1]
    tri = np.asarray(vertices, dtype=np.float64)[:, f]
    fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=-1, keepdims=True), 1e-15)
    cos = np.einsum("tek,tek->te", fn[:, fa], fn[:, fb])
    bad = cos < np.cos(np.radians(angle_deg))  # (T, pairs)
    out = np.zeros((len(tri), len(f)), dtype=bool)
    t_idx, p_idx = np.nonzero(bad)
    out[t_idx, fa[p_idx]] = True
    out[t_idx, fb[p_idx]] = True
    return np.asarray(out.sum(1))
