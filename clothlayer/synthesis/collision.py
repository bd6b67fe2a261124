"""Collision-free output: garment vertices inside the body are moved out, with their neighbours.

**Inside test.** For every garment vertex of every frame, the closest point on that frame's body
surface and the sign of the offset from the angle-weighted pseudo-normal there (warp's
``mesh_query_point_sign_normal``: exact for a closed, well-shaped mesh such as Anny's). One warp
mesh refitted to each frame, one kernel launch per frame; after a push only the frames that had
a vertex inside are queried again.

An unbounded closest-point query costs 3-4 µs a vertex on Anny's 27,000 triangles (warp's CPU
kernels run on one thread), so the test goes in two passes with the same answer:

1. every vertex is queried with the search bounded to ``reach`` (``COLLISION_REACH_M``, raised
   to half of nearly every garment edge, at most ``COLLISION_REACH_MAX_M``): warp prunes its
   hierarchy to that radius, 20x cheaper. A vertex with the body that close gets its exact
   closest point and sign; the others are proved at least ``reach`` from the surface.
2. The side of those others comes from the garment: the distance to the surface is
   1-Lipschitz, so a garment edge whose two ends' distances add up to more than its length
   cannot have the surface between them, and its ends are on the same side. The garment's
   vertices joined by such edges form components (all frames in one graph, per frame
   disconnected); a component takes the side of its vertices found in pass 1, or of one
   vertex queried unbounded if none was (one such probe a frame goes with pass 1, and so do
   the vertices that were such a part's in earlier frames: a second query after pass 1
   costs the frame a second refit). A frame
   where anything is found inside is queried whole, unbounded, for the depths and closest
   points, and because the side handed on is the body's inside while the pseudo-normal sign
   is that only where the body does not intersect itself: where it does, the sign can differ
   between neighbours on one side (CMU 131_01, frames 89-99), and a side handed on would differ
   from the unbounded query's. A vertex proved outside keeps ``reach`` as its distance (a lower
   bound) and no closest point (NaN).

The saving is on the frames with nothing inside (every frame of a walk like the training's);
on a frame with something inside the test costs what the unbounded one does, plus pass 1.
Measured equal to the unbounded test on every vertex-frame of a walk and of CMU 131_01, before
and after the push (``tests/clothlayer/test_synthesis_collision.py``,
``bench/bench_synthesis_quality.py``). Not excluded by construction: a frame where pass 1 finds
nothing inside while the unbounded query would, which takes a body intersecting itself and a
vertex there that warp says is inside with every neighbour it shares a side with said outside.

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
from typing import Any

import numpy as np
from scipy import sparse

from clothlayer.body.anny_model import configure_warp
from clothlayer.constants import (
    COLLISION_MARGIN_M,
    COLLISION_REACH_M,
    COLLISION_REACH_MAX_M,
    COLLISION_RINGS,
    COLLISION_ROUNDS,
)
from clothlayer.simulation import unique_edges
from clothlayer.synthesis.kernels import edge_lengths, same_side_parts
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: Body-surface queries look this far (metres): further is outside, whatever the sign says.
_QUERY_DISTANCE_M = 1.0e3
#: Below this distance to the surface the outward direction is the face normal: the queries are
#: float32 (a few 1e-7 m near the body), so the direction of a shorter gap is rounding noise, and
#: a push of ``margin`` along it moved the garment up to 0.6 mm between two float64 inputs 1e-8 m
#: apart (0.06 mm with this bound; ``tests/clothlayer/test_synthesis_precision.py``).
_DIRECTION_EPS_M = 1.0e-5
#: An edge proves its ends on one side when their distances to the surface exceed its length by
#: this much (metres): the queries are float32, a few 1e-7 m on a body 2 m tall.
_SIDE_EPS_M = 1.0e-5
#: The two-pass test holds this many vertex-frames or edge-frames at a time (memory).
_PRETEST_CHUNK = 2_000_000
#: At most this many vertices found in lone parts are probed unbounded in later frames' first
#: pass (3-5 µs a probe; a frame with a lone part costs a second refit, 0.4 ms): on the 10k
#: skirt walking, 8 vertices made every lone part of 1,000 frames (585 frames refitted twice).
_MAX_PROBES = 32


@functools.lru_cache(maxsize=1)
def _closest_kernel() -> Any:
    """The warp kernel: closest body point within each point's ``max_dist``, its face
    normal, the inside/outside sign and whether a point was found."""
    configure_warp()
    import warp as wp

    @wp.kernel
    def closest(  # type: ignore[no-untyped-def]
        mesh: wp.uint64,  # type: ignore[name-defined]
        points: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        offset: int,
        max_dist: wp.array(dtype=float),  # type: ignore[valid-type]
        nearest: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        normal: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        sign: wp.array(dtype=float),  # type: ignore[valid-type]
        hit: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
    ):
        tid = wp.tid() + offset  # type: ignore[operator]
        p = points[tid]
        q = wp.mesh_query_point_sign_normal(mesh, p, max_dist[tid])
        if q.result:  # type: ignore[attr-defined]
            nearest[tid] = wp.mesh_eval_position(mesh, q.face, q.u, q.v)  # type: ignore[attr-defined]
            normal[tid] = wp.mesh_eval_face_normal(mesh, q.face)  # type: ignore[attr-defined]
            sign[tid] = q.sign  # type: ignore[attr-defined]
            hit[tid] = 1
        else:
            nearest[tid] = p
            normal[tid] = wp.vec3(0.0, 0.0, 0.0)
            sign[tid] = 1.0
            hit[tid] = 0

    return closest


class SurfaceQuery:
    """Where garment vertices lie against the body, per frame.

    Attributes
    ----------
    signed_distance : (T, n) float64
        Metres, negative inside the body; for a vertex proved outside without its closest
        point (:meth:`BodySurface.query` with ``edges``), a lower bound.
    nearest : (T, n, 3) float64
        Closest body-surface point (NaN where not sought).
    outward : (T, n, 3) float64
        Unit outward direction of the body at that point (NaN where not sought).

    Parameters
    ----------
    signed_distance, nearest, outward
        As above; ``nearest`` and ``outward`` may be left out for ``sought``.
    sought : tuple of ((m,) int, (m, 3) float, (m, 3) float), optional
        The flat indices (into ``T·n``) of the vertex-frames whose closest point was sought,
        with their ``nearest`` and ``outward``: the dense arrays are then built on first use.
        The two-pass test seeks a fraction of the vertex-frames, and a synthesis with nothing
        inside never reads them: filling two (T, n, 3) arrays with NaN cost more than the
        whole rest of the test's bookkeeping (first touch of 480 MB for 1,000 frames of 10k
        vertices).
    """

    def __init__(self, signed_distance: FloatArray, nearest: FloatArray | None = None,
                 outward: FloatArray | None = None, *,
                 sought: tuple[IntArray, FloatArray, FloatArray] | None = None) -> None:
        if (nearest is None or outward is None) and sought is None:
            raise ValueError("SurfaceQuery needs nearest and outward, or sought")
        self.signed_distance = signed_distance
        self._nearest, self._outward, self._sought = nearest, outward, sought

    def _dense(self) -> tuple[FloatArray, FloatArray]:
        if self._nearest is None or self._outward is None:
            assert self._sought is not None
            index, nearest, outward = self._sought
            shape = (*np.shape(self.signed_distance), 3)
            dense = []
            for values in (nearest, outward):
                full = np.full(shape, np.nan)
                full.reshape(-1, 3)[index] = values
                dense.append(full)
            self._nearest, self._outward = dense
        return self._nearest, self._outward

    @property
    def nearest(self) -> FloatArray:
        return self._dense()[0]

    @property
    def outward(self) -> FloatArray:
        return self._dense()[1]

    def reshaped(self, t: int, n: int) -> SurfaceQuery:
        """The same query with its points laid out as ``(t, n)``."""
        if self._nearest is None or self._outward is None:
            return SurfaceQuery(self.signed_distance.reshape(t, n), sought=self._sought)
        return SurfaceQuery(self.signed_distance.reshape(t, n), self._nearest.reshape(t, n, 3),
                            self._outward.reshape(t, n, 3))

    @property
    def depth_mm(self) -> FloatArray:
        """How deep each vertex is inside the body, mm (0 outside), ``(T, n)``."""
        out = np.negative(self.signed_distance)  # one (T, n) array, not three
        np.maximum(out, 0.0, out=out)
        out *= 1000.0
        return out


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
        v = np.asarray(vertices, dtype=np.float64)
        # each frame about its own centroid: a walk carries the body tens of metres from the
        # origin, where float32's spacing is µm (3.8 µm at 60 m) and a vertex that close to
        # the surface could change side; the queries add the origin back in float64
        origin = v.mean(axis=1)  # (T, 3)
        self._setup(np.asarray(v - origin[:, None, :], dtype=np.float32), origin, faces)

    @classmethod
    def from_local(cls, local: FloatArray, origin: FloatArray, faces: IntArray) -> BodySurface:
        """The surface of a body given about a point inside it per frame, as
        :func:`clothlayer.synthesis.posing.pose_rest_local` poses it: no float64 copy of the
        body is made.

        Parameters
        ----------
        local : (T, V, 3) float32
            The posed body minus ``origin``.
        origin : (T, 3) float64
            A point inside the body (or near it) per frame.
        faces : (F, 3) int
        """
        surface = cls.__new__(cls)
        surface._setup(np.asarray(local, dtype=np.float32),
                       np.asarray(origin, dtype=np.float64), faces)
        return surface

    def _setup(self, local: FloatArray, origin: FloatArray, faces: IntArray) -> None:
        configure_warp()
        import warp as wp
        self._origin = origin
        # kept as given (synthesis's body is a transposed view of its sparse product): a frame
        # is made contiguous when the mesh is refitted to it, 165 kB at a time instead of the
        # whole sequence at once
        self._vertices = np.asarray(local, dtype=np.float32)
        f = np.asarray(faces, dtype=np.int32)
        tri = self._vertices[0][f].astype(np.float64)
        if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) < 0:
            f = f[:, ::-1]
        self.n_frames = len(self._vertices)
        self._mesh = wp.Mesh(points=wp.array(np.ascontiguousarray(self._vertices[0]),
                                             dtype=wp.vec3, device="cpu"),
                             indices=wp.array(np.ascontiguousarray(f.ravel()), dtype=wp.int32,
                                              device="cpu"))
        self._frame = 0

    def _at(self, frame: int) -> Any:
        if frame != self._frame:
            self._mesh.points.assign(np.ascontiguousarray(self._vertices[frame]))
            self._mesh.refit()
            self._frame = frame
        return self._mesh.id

    def _closest(self, points: FloatArray, frames: IntArray, max_dist: float | FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """Closest body points within ``max_dist`` of points of several frames.

        Parameters
        ----------
        points : (m, 3) float
        frames : (m,) int
            The body frame of each point, non-decreasing.
        max_dist : float or (m,) float
            Metres; beyond it nothing is found.

        Returns
        -------
        nearest : (m, 3) float64
            Closest body point (the point itself where nothing was found).
        face_normal : (m, 3) float64
            Normal of the face it lies on.
        sign : (m,) float64
            -1 inside the body, +1 outside or nothing found.
        hit : (m,) bool
            Whether the body surface lies within ``max_dist``.
        """
        m = len(points)
        if m == 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=bool)
        origin = self._origin[frames]
        local, normal, sign, hit = self._launch(
            np.asarray(points - origin, dtype=np.float32), frames, max_dist)
        found = local.astype(np.float64)
        found += origin
        # where nothing was found the kernel returns the (rounded) point itself: keep it exact
        found[~hit] = points[~hit]
        return found, normal.astype(np.float64), sign.astype(np.float64), hit

    def _launch(self, local: FloatArray, frames: IntArray, max_dist: float | FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """The kernel on points given about their frame's origin, ``local (m, 3)`` float32;
        returns :meth:`_closest`'s arrays as the kernel leaves them (float32, the nearest
        points about the origin)."""
        import warp as wp

        m = len(local)
        pts: Any = wp.array(np.ascontiguousarray(local, dtype=np.float32), dtype=wp.vec3,
                            device="cpu")
        nearest: Any = wp.empty(m, dtype=wp.vec3, device="cpu")
        normal: Any = wp.empty(m, dtype=wp.vec3, device="cpu")
        sign: Any = wp.empty(m, dtype=float, device="cpu")
        hit: Any = wp.empty(m, dtype=wp.int32, device="cpu")
        reach: Any = wp.array(np.broadcast_to(np.asarray(max_dist, dtype=np.float32), (m,)).copy(),
                              dtype=float, device="cpu")
        kernel = _closest_kernel()
        starts = np.flatnonzero(np.r_[True, frames[1:] != frames[:-1]])
        for start, stop in zip(starts, np.r_[starts[1:], m], strict=True):  # one launch a frame
            wp.launch(kernel, dim=int(stop - start), device="cpu", inputs=[
                self._at(int(frames[start])), pts, int(start), reach, nearest, normal, sign,
                hit])
        return (nearest.numpy(), normal.numpy(), sign.numpy(), hit.numpy().astype(bool))

    def query(self, points: FloatArray, frames: IntArray | None = None,
              edges: IntArray | None = None) -> SurfaceQuery:
        """Closest point, outward direction and signed distance of garment vertices.

        Parameters
        ----------
        points : (m, n, 3) float
            One set of points per body frame queried.
        frames : (m,) int, optional
            The frames (default all, ``m = T``).
        edges : (E, 2) int, optional
            The garment's edges (:func:`clothlayer.simulation.unique_edges`): with them, the
            two-pass test of the module's docstring (the same vertices inside, with the same
            depths and closest points; vertices proved outside get a lower bound of their
            distance and no closest point); without, every vertex is queried unbounded.

        Returns
        -------
        SurfaceQuery
            Of shape ``(m, n)``.
        """
        p = np.asarray(points, dtype=np.float64)
        which = np.arange(self.n_frames) if frames is None else np.asarray(frames)
        t, n = p.shape[:2]
        if t != len(which):
            raise ValueError(f"points have {t} frames, {len(which)} were named")
        if edges is None:
            flat = p.reshape(-1, 3)
            c, face_normal, s, _ = self._closest(flat, np.repeat(which, n), _QUERY_DISTANCE_M)
            return _surface_query(flat, c, face_normal, s).reshaped(t, n)
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        step = max(1, _PRETEST_CHUNK // max(len(e), n))  # frames at a time: bounded memory
        signed = np.empty((t, n))
        sought: list[tuple[IntArray, FloatArray, FloatArray]] = []
        # vertices that were a lone part's (below) in earlier frames, counted: they are probed
        # with pass 1 of the next frames, which spares those frames a second refit each
        lone_counts = np.zeros(n, dtype=np.int64)
        for i in range(0, t, step):
            probes = np.argsort(-lone_counts, kind="stable")[:_MAX_PROBES]
            index, nearest, outward, lone = self._pretested(
                p[i:i + step], which[i:i + step], e, signed[i:i + step],
                probes[lone_counts[probes] > 0])
            sought.append((index + i * n, nearest, outward))
            np.add.at(lone_counts, lone, 1)
        return SurfaceQuery(signed, sought=(np.concatenate([s[0] for s in sought]),
                                            np.concatenate([s[1] for s in sought]),
                                            np.concatenate([s[2] for s in sought])))

    def _pretested(self, p: FloatArray, which: IntArray, edges: IntArray,
                   signed_out: FloatArray, probes: IntArray
                   ) -> tuple[IntArray, FloatArray, FloatArray, IntArray]:
        """:meth:`query` in two passes on a few frames ``p`` ``(t, n, 3)``: the signed
        distances are written to ``signed_out`` ``(t, n)``; ``probes`` (vertex indices) are
        queried unbounded in every frame with pass 1.

        Returns
        -------
        index : (m,) int
            The flat indices (into ``t·n``) of the vertex-frames whose closest point was found.
        nearest, outward : (m, 3) float64
            Theirs.
        lone : (l,) int
            The vertex index of each lone part's vertex queried after pass 1.
        """
        t, n = p.shape[:2]
        # more than half of nearly every edge: two ends both that far share a side
        # (from a few frames: the reach only decides the cost, never the answer)
        sample = edge_lengths(p[::max(1, t // 4)], edges)
        reach = float(np.clip(0.5 * np.quantile(sample, 0.99) + _SIDE_EPS_M, COLLISION_REACH_M,
                              COLLISION_REACH_MAX_M))
        flat, frame_of = p.reshape(-1, 3), np.repeat(which, n)
        # one probe a frame queried unbounded with the rest, the garment's extreme vertex along
        # x (outside on a skirt): the part it is in gets its side without a second refit
        probe = np.arange(t) * n + np.argmax(p[..., 0], axis=1)
        max_dist = np.full(t * n, reach, dtype=np.float32)
        max_dist[probe] = _QUERY_DISTANCE_M
        max_dist.reshape(t, n)[:, probes] = _QUERY_DISTANCE_M
        # pass 1 about each frame's origin in float32; only the vertices found near the body
        # (a fraction) are carried on in float64
        local = np.empty((t, n, 3), dtype=np.float32)
        np.subtract(p, self._origin[which][:, None, :], out=local, casting="same_kind")
        near32, normal32, sign32, hit = self._launch(local.reshape(-1, 3), frame_of, max_dist)
        found = np.flatnonzero(hit)
        c = near32[found].astype(np.float64)
        c += self._origin[frame_of[found]]
        gap = flat[found] - c
        bound = np.full(t * n, reach)
        bound[found] = np.sqrt(np.einsum("ij,ij->i", gap, gap))
        # the parts joined by edges that cannot cross the surface (an edge longer than its
        # ends' distances together may), each labelled by its first vertex
        part = same_side_parts(p, bound.reshape(t, n), edges, _SIDE_EPS_M)
        first = np.flatnonzero(part == np.arange(t * n))
        # a part with no vertex found near the body: one of its vertices queried unbounded
        seen_in = np.zeros(t * n, dtype=bool)
        seen_in[part[found[sign32[found] < 0]]] = True
        seen = np.zeros(t * n, dtype=bool)
        seen[part[found]] = True
        lone = first[~seen[first]]
        c_lone, n_lone, s_lone, _ = self._closest(flat[lone], frame_of[lone], _QUERY_DISTANCE_M)
        hit[lone] = True
        seen_in[lone] = s_lone < 0
        # a frame with anything inside is queried whole: where the body intersects itself the
        # pseudo-normal sign can differ between vertices on one side, and a side handed on
        # would then differ from the unbounded query's
        troubled = seen_in[part].reshape(t, n).any(axis=1)
        again = np.flatnonzero(~hit & np.repeat(troubled, n))
        c_again, n_again, s_again, _ = self._closest(flat[again], frame_of[again],
                                                     _QUERY_DISTANCE_M)
        exact = np.concatenate([found, lone, again])
        q = _surface_query(flat[exact], np.concatenate([c, c_lone, c_again]),
                           np.concatenate([normal32[found].astype(np.float64), n_lone, n_again]),
                           np.concatenate([sign32[found].astype(np.float64), s_lone, s_again]))
        signed = signed_out.reshape(t * n)
        signed[:] = reach
        signed[exact] = q.signed_distance
        return exact, q.nearest, q.outward, lone % n

    def requery(self, previous: SurfaceQuery, points: FloatArray, frames: IntArray,
                edges: IntArray | None = None) -> SurfaceQuery:
        """``previous`` with the given frames of ``points`` ``(T, n, 3)`` queried again
        (``edges`` as in :meth:`query`)."""
        sub = self.query(points[frames], frames, edges)
        merged = []
        for old, new in ((previous.signed_distance, sub.signed_distance),
                         (previous.nearest, sub.nearest), (previous.outward, sub.outward)):
            out = old.copy()
            out[frames] = new
            merged.append(out)
        return SurfaceQuery(*merged)


def _surface_query(p: FloatArray, nearest: FloatArray, face_normal: FloatArray,
                   sign: FloatArray) -> SurfaceQuery:
    """Signed distances and outward directions of points ``(m, 3)`` from their closest body
    points ``(m, 3)``, those points' face normals ``(m, 3)`` and signs ``(m,)``; shape ``(m,)``."""
    gap = p - nearest  # from the surface to the point
    dist = np.linalg.norm(gap, axis=-1)
    # outward: along the gap outside, against it inside, the face normal on the surface
    along = gap * (np.where(sign < 0, -1.0, 1.0) / np.maximum(dist, _DIRECTION_EPS_M))[..., None]
    outward = np.where((dist > _DIRECTION_EPS_M)[..., None], along, face_normal)
    return SurfaceQuery(signed_distance=np.where(sign < 0, -dist, dist), nearest=nearest,
                        outward=outward)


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
             rounds: int = COLLISION_ROUNDS, query: SurfaceQuery | None = None,
             pretest: bool = True, adjacency: sparse.csr_matrix | None = None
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
        ``surface.query(garment, edges=unique_edges(faces))``, when the caller has it.
    pretest : bool
        The first query by the two-pass inside test (:meth:`BodySurface.query` with the
        garment's edges); False queries every vertex unbounded, the reference it is checked
        against. The frames pushed had something inside and are queried again whole either
        way: on a self-intersecting body (an arm on the hip) the bounded pass of a pushed frame
        handed some vertices a side that the unbounded query's pseudo-normal sign did not
        give them, and the push differed by up to 8 mm on one machine's CMU 131_01 frames.
    adjacency : (n, n) sparse, optional
        :func:`garment_adjacency` of ``faces``, when the caller has it.

    Returns
    -------
    garment : (T, n, 3) float64
        Every vertex outside the body (to float32 precision of the queries); ``garment``
        itself (not a copy) when it is float64 and no vertex was inside.
    query : SurfaceQuery
        The final positions against the body.
    """
    if query is None:
        query = surface.query(garment,
                              edges=unique_edges(np.asarray(faces)) if pretest else None)
    inside = query.signed_distance < 0
    if not inside.any():  # nothing to push (every frame of a walk like the training's)
        return np.asarray(garment, dtype=np.float64), query
    out = np.array(garment, dtype=np.float64, copy=True)
    if adjacency is None:
        adjacency = garment_adjacency(faces, out.shape[1])
    for _ in range(rounds):
        inside = query.signed_distance < 0
        if not inside.any():
            return out, query
        active = np.flatnonzero(inside.any(axis=1))  # the frames with something to push
        push = query.nearest[active] + margin * query.outward[active] - out[active]
        out[active] += spread_push(push, inside[active], adjacency, rings)
        # a pushed frame had something inside: queried whole again (see BodySurface._pretested)
        query = surface.requery(query, out, active)
    for _ in range(rounds):  # the stragglers, alone: being outside matters more than smoothness
        inside = query.signed_distance < 0
        if not inside.any():
            break
        out[inside] = query.nearest[inside] + margin * query.outward[inside]
        query = surface.requery(query, out, np.flatnonzero(inside.any(axis=1)))
    return out, query
