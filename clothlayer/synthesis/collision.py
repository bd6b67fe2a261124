"""Collision-free output: garment vertices inside the body are moved out, with their neighbours.

**Inside test.** For every garment vertex of every frame, the closest point on that frame's body
surface and the sign of the offset from the angle-weighted pseudo-normal there (warp's
``mesh_query_point_sign_normal``: exact for a closed, well-shaped mesh such as Anny's, and
cheap). One warp mesh refitted to each frame, one kernel launch for all of a frame's vertices;
after a push only the frames that had a vertex inside are queried again.

**Push.** A vertex inside moves to ``margin`` above its closest body point, along the outward
direction there (from the vertex to the closest point). Its garment neighbours follow, the push
fading over ``rings`` rings of the garment's mesh adjacency: the displacement field is the
harmonic interpolation (Jacobi iterations of the graph Laplacian, one sparse product for all
frames at once) between the pushed vertices and zero beyond the rings, so a fold is carried out
of the body instead of torn. A vertex pushed out of one limb can land in another: a few rounds
test and push again, and whatever is still inside after them is moved out alone.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse

from clothlayer.body.anny_model import configure_caches
from clothlayer.constants import COLLISION_MARGIN_M, COLLISION_RINGS, COLLISION_ROUNDS
from clothlayer.simulation import unique_edges
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: Body-surface queries look this far (metres): further is outside, whatever the sign says.
_QUERY_DISTANCE_M = 1.0e3
#: Below this distance to the surface the outward direction is the face normal.
_DIRECTION_EPS_M = 1.0e-7


@functools.lru_cache(maxsize=1)
def _closest_kernel() -> Any:
    """The warp kernel: closest body point, its face normal and the inside/outside sign."""
    configure_caches()
    import warp as wp

    wp.config.quiet = True  # type: ignore[attr-defined]

    @wp.kernel
    def closest(  # type: ignore[no-untyped-def]
        mesh: wp.uint64,  # type: ignore[name-defined]
        points: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        offset: int,
        max_dist: float,
        nearest: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        normal: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        sign: wp.array(dtype=float),  # type: ignore[valid-type]
    ):
        tid = wp.tid() + offset  # type: ignore[operator]
        p = points[tid]
        q = wp.mesh_query_point_sign_normal(mesh, p, max_dist)
        if q.result:  # type: ignore[attr-defined]
            nearest[tid] = wp.mesh_eval_position(mesh, q.face, q.u, q.v)  # type: ignore[attr-defined]
            normal[tid] = wp.mesh_eval_face_normal(mesh, q.face)  # type: ignore[attr-defined]
            sign[tid] = q.sign  # type: ignore[attr-defined]
        else:
            nearest[tid] = p
            normal[tid] = wp.vec3(0.0, 0.0, 0.0)
            sign[tid] = 1.0

    return closest


@dataclass(frozen=True)
class SurfaceQuery:
    """Where garment vertices lie against the body, per frame.

    Attributes
    ----------
    signed_distance : (T, n) float64
        Metres, negative inside the body.
    nearest : (T, n, 3) float64
        Closest body-surface point.
    outward : (T, n, 3) float64
        Unit outward direction of the body at that point.
    """

    signed_distance: FloatArray
    nearest: FloatArray
    outward: FloatArray

    @property
    def depth_mm(self) -> FloatArray:
        """How deep each vertex is inside the body, mm (0 outside), ``(T, n)``."""
        return np.maximum(-self.signed_distance, 0.0) * 1000.0


class BodySurface:
    """The posed body of every frame, for closest-point and inside queries.

    One warp mesh, its hierarchy built on the first frame and refitted to each frame queried
    (on Anny's 27,000 triangles a build costs 14 ms, a refit 0.5 ms).

    Parameters
    ----------
    vertices : (T, V, 3) float
        The posed body.
    faces : (F, 3) int
        Its triangles; turned to face outward if they wind inward (negative signed volume).
    """

    def __init__(self, vertices: FloatArray, faces: IntArray) -> None:
        configure_caches()
        import warp as wp

        self._vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.asarray(faces, dtype=np.int32)
        tri = self._vertices[0][f].astype(np.float64)
        if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) < 0:
            f = f[:, ::-1]
        self.n_frames = len(self._vertices)
        self._mesh = wp.Mesh(points=wp.array(self._vertices[0], dtype=wp.vec3, device="cpu"),
                             indices=wp.array(np.ascontiguousarray(f.ravel()), dtype=wp.int32,
                                              device="cpu"))
        self._frame = 0

    def _at(self, frame: int) -> Any:
        if frame != self._frame:
            self._mesh.points.assign(self._vertices[frame])
            self._mesh.refit()
            self._frame = frame
        return self._mesh.id

    def query(self, points: FloatArray, frames: IntArray | None = None) -> SurfaceQuery:
        """Closest point, outward direction and signed distance of garment vertices.

        Parameters
        ----------
        points : (m, n, 3) float
            One set of points per body frame queried.
        frames : (m,) int, optional
            The frames (default all, ``m = T``).

        Returns
        -------
        SurfaceQuery
            Of shape ``(m, n)``.
        """
        import warp as wp

        p = np.asarray(points, dtype=np.float64)
        which = np.arange(self.n_frames) if frames is None else np.asarray(frames)
        t, n = p.shape[:2]
        if t != len(which):
            raise ValueError(f"points have {t} frames, {len(which)} were named")
        total = t * n
        pts: Any = wp.array(np.ascontiguousarray(p.reshape(-1, 3), dtype=np.float32),
                            dtype=wp.vec3, device="cpu")
        nearest: Any = wp.zeros(total, dtype=wp.vec3, device="cpu")
        normal: Any = wp.zeros(total, dtype=wp.vec3, device="cpu")
        sign: Any = wp.zeros(total, dtype=float, device="cpu")
        kernel = _closest_kernel()
        for i, frame in enumerate(which):  # each launch: all the frame's vertices at once
            wp.launch(kernel, dim=n, device="cpu", inputs=[
                self._at(int(frame)), pts, i * n, _QUERY_DISTANCE_M, nearest, normal, sign])
        c = nearest.numpy().astype(np.float64).reshape(t, n, 3)
        face_normal = normal.numpy().astype(np.float64).reshape(t, n, 3)
        s = sign.numpy().astype(np.float64).reshape(t, n)
        gap = p - c  # from the surface to the point
        dist = np.linalg.norm(gap, axis=-1)
        # outward: along the gap outside, against it inside, the face normal on the surface
        along = gap * (np.where(s < 0, -1.0, 1.0) / np.maximum(dist, _DIRECTION_EPS_M))[..., None]
        outward = np.where((dist > _DIRECTION_EPS_M)[..., None], along, face_normal)
        return SurfaceQuery(signed_distance=np.where(s < 0, -dist, dist), nearest=c,
                            outward=outward)

    def requery(self, previous: SurfaceQuery, points: FloatArray, frames: IntArray
                ) -> SurfaceQuery:
        """``previous`` with the given frames of ``points`` ``(T, n, 3)`` queried again."""
        sub = self.query(points[frames], frames)
        merged = []
        for old, new in ((previous.signed_distance, sub.signed_distance),
                         (previous.nearest, sub.nearest), (previous.outward, sub.outward)):
            out = old.copy()
            out[frames] = new
            merged.append(out)
        return SurfaceQuery(*merged)


def garment_adjacency(faces: IntArray, n_vertices: int) -> sparse.csr_matrix:
    """Symmetric 0/1 vertex adjacency of a triangle mesh, ``(n, n)`` sparse."""
    e = unique_edges(np.asarray(faces))
    ones = np.ones(2 * len(e))
    adj = sparse.csr_matrix((ones, (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                            shape=(n_vertices, n_vertices))
    return adj


def spread_push(push: FloatArray, pushed: BoolArray, adjacency: sparse.csr_matrix,
                rings: int = COLLISION_RINGS) -> FloatArray:
    """Extend the pushes of some vertices smoothly to their neighbours, all frames at once.

    Harmonic interpolation on the garment graph: ``push`` on the pushed vertices, zero on
    vertices more than ``rings`` rings from any of them, the neighbour average in between
    (Jacobi iterations, enough for the rings to converge).

    Parameters
    ----------
    push : (T, n, 3) float
        Displacement of the pushed vertices (others ignored).
    pushed : (T, n) bool
    adjacency : (n, n) sparse
        :func:`garment_adjacency`.
    rings : int

    Returns
    -------
    (T, n, 3) float64
        Displacement of every vertex.
    """
    t, n = pushed.shape
    # (n, T·3) layout: one sparse product per iteration covers every frame
    fixed = np.repeat(pushed.T, 3, axis=1)
    target = np.asarray(push, dtype=np.float64).transpose(1, 0, 2).reshape(n, 3 * t)
    reach = pushed.T.astype(np.float64)
    near = pushed.T.copy()
    for _ in range(rings):
        reach = adjacency @ reach
        near |= reach > 0
    free = np.repeat(near & ~pushed.T, 3, axis=1)
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    inv_degree = (1.0 / np.maximum(degree, 1.0))[:, None]
    field = np.where(fixed, target, 0.0)
    for _ in range(3 * rings * rings):  # Jacobi on a path of `rings` nodes converges in O(r²)
        field = np.where(free, (adjacency @ field) * inv_degree, field)
    return np.asarray(field.reshape(n, t, 3).transpose(1, 0, 2))


def push_out(garment: FloatArray, faces: IntArray, surface: BodySurface, *,
             margin: float = COLLISION_MARGIN_M, rings: int = COLLISION_RINGS,
             rounds: int = COLLISION_ROUNDS, query: SurfaceQuery | None = None
             ) -> tuple[FloatArray, SurfaceQuery]:
    """Move garment vertices inside the body out to ``margin``, their neighbours with them.

    Parameters
    ----------
    garment : (T, n, 3) float
    faces : (F, 3) int
        The garment's triangles.
    surface : BodySurface
        The body of the same frames.
    margin : float
        Metres above the body surface a pushed vertex ends.
    rings, rounds : int
    query : SurfaceQuery, optional
        ``surface.query(garment)``, when the caller has it already.

    Returns
    -------
    garment : (T, n, 3) float64
        Every vertex outside the body (to float32 precision of the queries).
    query : SurfaceQuery
        The final positions against the body.
    """
    out = np.array(garment, dtype=np.float64, copy=True)
    adjacency = garment_adjacency(faces, out.shape[1])
    query = surface.query(out) if query is None else query
    for _ in range(rounds):
        inside = query.signed_distance < 0
        if not inside.any():
            return out, query
        active = np.flatnonzero(inside.any(axis=1))  # the frames with something to push
        push = query.nearest[active] + margin * query.outward[active] - out[active]
        out[active] += spread_push(push, inside[active], adjacency, rings)
        query = surface.requery(query, out, active)
    for _ in range(rounds):  # the stragglers, alone: being outside matters more than smoothness
        inside = query.signed_distance < 0
        if not inside.any():
            break
        out[inside] = query.nearest[inside] + margin * query.outward[inside]
        query = surface.requery(query, out, np.flatnonzero(inside.any(axis=1)))
    return out, query
