"""Per-frame measures of a garment sequence as fused warp kernels (float64, one pass each).

The numpy forms (:func:`clothlayer.simulation.edge_lengths`, ``stretch_stats``,
:func:`clothlayer.metrics.temporal_jitter_mm`, :func:`clothlayer.envelope.max_vertex_speed`)
build ``(T, E, 3)`` or ``(T, n, 3)`` temporaries and pass over them several times; on a
10k-vertex garment over 1,000 frames they took 6.6 s of a synthesis's 21 s. Each kernel here
reads the positions once and keeps a frame's running sum, minimum or maximum in registers; the
results equal the numpy forms to float64 rounding
(``tests/clothlayer/test_synthesis_precision.py``).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from clothlayer.body.anny_model import configure_warp
from clothlayer.typed import FloatArray, IntArray


@functools.lru_cache(maxsize=1)
def _kernels() -> dict[str, Any]:
    configure_warp()
    import warp as wp

    @wp.kernel
    def edge_lengths(  # type: ignore[no-untyped-def]
        points: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        edges: wp.array2d(dtype=wp.int64),  # type: ignore[valid-type]
        out: wp.array2d(dtype=wp.float64),  # type: ignore[valid-type]
    ):
        t = wp.tid()  # a thread a frame: warp's CPU launch costs ~20 ns a thread
        for e in range(edges.shape[0]):
            out[t, e] = wp.length(points[t, edges[e, 0]] - points[t, edges[e, 1]])

    @wp.kernel
    def stretch(  # type: ignore[no-untyped-def]
        points: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        edges: wp.array2d(dtype=wp.int64),  # type: ignore[valid-type]
        rest: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
        out: wp.array2d(dtype=wp.float64),  # type: ignore[valid-type]
    ):
        t = wp.tid()
        lo = wp.float64(1.0e300)
        hi = wp.float64(-1.0e300)
        total = wp.float64(0.0)
        for e in range(edges.shape[0]):
            r = wp.length(points[t, edges[e, 0]] - points[t, edges[e, 1]]) / rest[e]
            lo = wp.min(lo, r)
            hi = wp.max(hi, r)
            total += r
        out[t, 0] = lo
        out[t, 1] = total / wp.float64(edges.shape[0])
        out[t, 2] = hi

    @wp.kernel
    def jitter(  # type: ignore[no-untyped-def]
        points: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        out: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
    ):
        t = wp.tid()
        total = wp.float64(0.0)
        for i in range(points.shape[1]):
            a = points[t + 2, i] - wp.float64(2.0) * points[t + 1, i] + points[t, i]  # type: ignore[operator]
            total += wp.length(a)
        out[t] = total

    @wp.kernel
    def speed(  # type: ignore[no-untyped-def]
        points: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        out: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
    ):
        t = wp.tid()
        hi = wp.float64(0.0)
        for i in range(points.shape[1]):
            hi = wp.max(hi, wp.length(points[t + 1, i] - points[t, i]))  # type: ignore[operator]
        out[t] = hi

    @wp.func
    def find(parent: wp.array(dtype=wp.int32), i: int) -> int:  # type: ignore[valid-type]
        r = wp.int32(i)  # (wp named in the body: the string annotations are evaluated in it)
        while parent[r] != r:
            parent[r] = parent[parent[r]]  # path halving
            r = parent[r]
        return r  # type: ignore[return-value]

    @wp.kernel
    def sides(  # type: ignore[no-untyped-def]
        points: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        bound: wp.array2d(dtype=wp.float64),  # type: ignore[valid-type]
        edges: wp.array2d(dtype=wp.int64),  # type: ignore[valid-type]
        eps: wp.float64,
        parent: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
    ):
        t = wp.tid()
        n = points.shape[1]
        base = t * n
        for i in range(n):
            parent[base + i] = base + i
        for e in range(edges.shape[0]):
            a = int(edges[e, 0])
            b = int(edges[e, 1])
            if bound[t, a] + bound[t, b] > wp.length(points[t, a] - points[t, b]) + eps:
                ra = find(parent, base + a)
                rb = find(parent, base + b)
                if ra < rb:  # the smaller index is the root: a part's root is its first vertex
                    parent[rb] = ra
                elif rb < ra:
                    parent[ra] = rb
        for i in range(n):
            parent[base + i] = find(parent, base + i)

    @wp.kernel
    def posed_error(  # type: ignore[no-untyped-def]
        transforms: wp.array2d(dtype=wp.mat44d),  # type: ignore[valid-type]
        indptr: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
        joints: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
        weights: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
        rest: wp.array(dtype=wp.vec3d),  # type: ignore[valid-type]
        offsets: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        truth: wp.array2d(dtype=wp.vec3d),  # type: ignore[valid-type]
        frames: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
        out: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
    ):
        r = wp.tid()
        f = frames[r]
        total = wp.float64(0.0)
        for i in range(offsets.shape[1]):
            p = rest[i] + offsets[r, i]
            x = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
            for k in range(indptr[i], indptr[i + 1]):
                x += weights[k] * wp.transform_point(transforms[f, joints[k]], p)
            total += wp.length(x - truth[f, i])
        out[r] = total

    return {"edge_lengths": edge_lengths, "stretch": stretch, "jitter": jitter,
            "speed": speed, "sides": sides, "posed_error": posed_error}


def _points(vertices: FloatArray) -> Any:
    import warp as wp

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    if v.ndim != 3 or v.shape[2] != 3:
        raise ValueError(f"vertices must have shape (T, n, 3), not {v.shape}")
    return wp.array(v, dtype=wp.vec3d, device="cpu", copy=False)


def _edges(edges: IntArray) -> Any:
    import warp as wp

    return wp.array(np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2), dtype=wp.int64,
                    device="cpu")


def _run(name: str, dim: Any, inputs: list[Any], shape: tuple[int, ...]) -> FloatArray:
    import warp as wp

    out = wp.zeros(shape, dtype=wp.float64, device="cpu")
    if np.prod(dim) > 0:
        wp.launch(_kernels()[name], dim=dim, inputs=[*inputs, out], device="cpu")
    return np.asarray(out.numpy())


def edge_lengths(vertices: FloatArray, edges: IntArray) -> FloatArray:
    """Length of every edge in every frame (:func:`clothlayer.simulation.edge_lengths`).

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int

    Returns
    -------
    (T, E) float64
    """
    t, e = len(vertices), len(edges)
    return _run("edge_lengths", t, [_points(vertices), _edges(edges)], (t, e))


def stretch_stats(vertices: FloatArray, edges: IntArray, rest_lengths: FloatArray) -> FloatArray:
    """Edge length ratios per frame: min, mean, max (:func:`clothlayer.simulation.stretch_stats`).

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int
    rest_lengths : (E,) float

    Returns
    -------
    (T, 3) float64
    """
    import warp as wp

    t = len(vertices)
    rest: Any = wp.array(np.ascontiguousarray(rest_lengths, dtype=np.float64), dtype=wp.float64,
                    device="cpu")
    return _run("stretch", t, [_points(vertices), _edges(edges), rest], (t, 3))


def temporal_jitter_mm(vertices: FloatArray) -> float:
    """Mean norm of the second time difference, mm (:func:`clothlayer.metrics.temporal_jitter_mm`).

    Parameters
    ----------
    vertices : (T, n, 3) float
    """
    t, n = np.shape(vertices)[:2]
    if t < 3:
        return 0.0
    per_frame = _run("jitter", t - 2, [_points(vertices)], (t - 2,))
    return float(per_frame.sum() / ((t - 2) * n) * 1000.0)


def max_vertex_speed(vertices: FloatArray, fps: float) -> float:
    """The fastest vertex between consecutive frames, m/s
    (:func:`clothlayer.envelope.max_vertex_speed`).

    Parameters
    ----------
    vertices : (T, n, 3) float
    fps : float
    """
    t = len(vertices)
    if t < 2:
        return 0.0
    return float(_run("speed", t - 1, [_points(vertices)], (t - 1,)).max() * fps)


def same_side_parts(vertices: FloatArray, bound: FloatArray, edges: IntArray,
                    eps: float) -> IntArray:
    """The parts of a garment proved on one side of a surface, per frame.

    An edge whose ends' distances to the surface (lower bounds) add up to more than its
    length plus ``eps`` cannot cross the surface (distance is 1-Lipschitz); the parts are the
    connected components of the vertices joined by such edges, every frame its own graph
    (union-find, a frame a thread).

    Parameters
    ----------
    vertices : (T, n, 3) float
    bound : (T, n) float
        Lower bounds of each vertex's distance to the surface.
    edges : (E, 2) int
    eps : float

    Returns
    -------
    (T·n,) int64
        Per vertex (frame-major) the index of its part's first vertex, which labels the part:
        a vertex is its part's first exactly where ``label == arange(T·n)``.
    """
    import warp as wp

    t, n = np.shape(vertices)[:2]
    if t * n >= 2**31:
        raise ValueError("same_side_parts holds at most 2**31 vertex-frames at a time")
    parent = wp.zeros(t * n, dtype=wp.int32, device="cpu")
    if t * n:
        b: Any = wp.array(np.ascontiguousarray(bound, dtype=np.float64).reshape(t, n),
                     dtype=wp.float64, device="cpu")
        wp.launch(_kernels()["sides"], dim=t, device="cpu",
                  inputs=[_points(vertices), b, _edges(edges), float(eps), parent])
    return parent.numpy().astype(np.int64)


def posed_error_sum(weights: Any, joint_transforms: FloatArray, rest: FloatArray,
                    offsets: FloatArray, truth: FloatArray, frames: IntArray) -> float:
    """Sum over frames and points of ``‖LBS(rest + d_t) − truth_t‖``, metres, without forming
    the posed points (float64 LBS, :func:`clothlayer.body.skinning.skin`'s to rounding).

    Parameters
    ----------
    weights : (n, J) scipy.sparse matrix
        Skinning weights of the points.
    joint_transforms : (T, J, 4, 4) float
        Every frame's transforms.
    rest : (n, 3) float
        The points' rest positions (a garment's anchors).
    offsets : (t, n, 3) float
        Displacements of the frames measured.
    truth : (T, n, 3) float
        The points to compare with, every frame.
    frames : (t,) int
        Which frame of ``joint_transforms`` and ``truth`` each row of ``offsets`` is.

    Returns
    -------
    float
    """
    import warp as wp

    t = len(offsets)
    if t == 0:
        return 0.0
    arrays: list[Any] = [
        *_skinning_arrays(weights, joint_transforms),
        wp.array(np.ascontiguousarray(rest, dtype=np.float64), dtype=wp.vec3d, device="cpu"),
        _points(offsets), _points(truth),
        wp.array(np.asarray(frames, dtype=np.int32), dtype=wp.int32, device="cpu"),
    ]
    return float(_run("posed_error", t, arrays, (t,)).sum())


def _skinning_arrays(weights: Any, joint_transforms: FloatArray) -> list[Any]:
    import warp as wp
    from scipy import sparse

    w = sparse.csr_matrix(weights)
    return [
        wp.array(np.ascontiguousarray(joint_transforms, dtype=np.float64), dtype=wp.mat44d,
                 device="cpu"),
        wp.array(w.indptr.astype(np.int32), dtype=wp.int32, device="cpu"),
        wp.array(w.indices.astype(np.int32), dtype=wp.int32, device="cpu"),
        wp.array(np.ascontiguousarray(w.data, dtype=np.float64), dtype=wp.float64,
                 device="cpu"),
    ]

