"""Clothing-to-body association: sparse ray pairs and the fuzzy dense association (paper §3.1).

Every clothing vertex ``k`` gets ``n_f`` body vertices ``I[k]`` with weights ``w[k]`` (summing to
1). The offset layer (Eq. 3–4) unposes the clothing vertex with ``Σ_i w_i G_{I[k, i]}(θ)``.

Two steps, on one reference frame pair (C, B):

1. :func:`sparse_association` — one ray per body vertex along its outward normal; a hit on C
   within ``max_distance`` pairs the body vertex with the clothing vertex nearest to the hit;
   one pair per clothing vertex.
2. :func:`fuzzy_association` — the geodesic diffusion of Eq. 2,
   ``P(k, l) = Σ_(i, j) exp(−(r_C(k, i) + r_B(l, j)) / σ²)``, and the ``n_f`` body vertices of
   highest ``P`` per clothing vertex, with fallbacks so that *every* clothing vertex is associated.

:func:`associate` runs both.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.sparse import linalg as splinalg
from scipy.spatial import cKDTree

from clothlayer import geodesic
from clothlayer.constants import (
    DEFAULT_N_FUZZY,
    FUZZY_RADIUS_M,
    FUZZY_SIGMA_M,
    RAY_MAX_DISTANCE_M,
)
from clothlayer.errors import ValidationError
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: A kernel radius below this multiple of a mesh's median edge length is widened to it (and σ with
#: it, keeping radius / σ = 3 as in the paper): on a coarse mesh a 3 cm ball holds only its centre,
#: so the kernel would reach no neighbour. Dense meshes (median edge ≤ 2 cm) keep the paper's
#: 1 cm / 3 cm exactly.
ADAPTIVE_EDGE_FACTOR = 1.5

#: The body ray starts this far along its normal, so that the faces around its own vertex do not
#: count as the body blocking the way to the clothing (0.1 mm: far below any edge length, far above
#: float32 round-off at metre scale).
_RAY_START_OFFSET_M = 1e-4

#: How clothing vertices that no kernel reaches are filled (see :func:`fuzzy_association`).
FILL_RULES = ("harmonic", "nearest")


@dataclass(frozen=True)
class Association:
    """The fuzzy dense association of clothing vertices to body vertices.

    Attributes
    ----------
    indices : (n_C, n_f) int
        Body vertex indices ``I`` of each clothing vertex, strongest first; padding entries
        (zero weight) are the Euclidean-nearest body vertices not already in the row.
    weights : (n_C, n_f) float
        Non-negative association weights ``w``; each row sums to 1 and has a positive entry.
    sparse_clothing : (m,) int
        Clothing vertex of each sparse pair.
    sparse_body : (m,) int
        Body vertex of each sparse pair.
    reached : (n_C,) bool
        True where a fuzzy kernel reached the clothing vertex; False where a fallback filled it.
    """

    indices: IntArray
    weights: FloatArray
    sparse_clothing: IntArray
    sparse_body: IntArray
    reached: BoolArray

    @property
    def n_fuzzy(self) -> int:
        """The number ``n_f`` of body vertices per clothing vertex."""
        return int(self.indices.shape[1])


# --- validation ----------------------------------------------------------------------------


def _vertices(value: Any, field: str) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise ValidationError(
            "expected a non-empty (n, 3) array of vertex positions",
            field=field,
            value=tuple(array.shape),
        )
    if not np.all(np.isfinite(array)):
        bad = int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])
        raise ValidationError(
            f"vertex positions must be finite; vertex {bad} is not", field=field, value=bad
        )
    return array


def _faces(value: Any, n_vertices: int, field: str) -> IntArray:
    array = np.asarray(value)
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise ValidationError(
            "expected a non-empty (F, 3) array of triangle vertex indices",
            field=field,
            value=tuple(array.shape),
        )
    if not np.issubdtype(array.dtype, np.integer):
        raise ValidationError("face indices must be integers", field=field, value=str(array.dtype))
    if array.min() < 0 or array.max() >= n_vertices:
        raise ValidationError(
            f"face indices must lie in [0, {n_vertices})",
            field=field,
            value=int(array.min() if array.min() < 0 else array.max()),
        )
    result: IntArray = array.astype(np.int64)
    return result


def _positive(value: Any, field: str) -> float:
    number = float(value)
    if not np.isfinite(number) or number <= 0:
        raise ValidationError("must be a positive finite number", field=field, value=value)
    return number


def _index_list(value: Any, n: int, field: str) -> IntArray:
    array = np.asarray(value)
    if array.ndim != 1 or (len(array) and not np.issubdtype(array.dtype, np.integer)):
        raise ValidationError(
            "expected a 1-D integer array",
            field=field,
            value=(tuple(array.shape), str(array.dtype)),
        )
    array = array.astype(np.int64)
    if len(array) and (array.min() < 0 or array.max() >= n):
        raise ValidationError(
            f"indices must lie in [0, {n})",
            field=field,
            value=int(array.min() if array.min() < 0 else array.max()),
        )
    result: IntArray = array
    return result


# --- sparse association --------------------------------------------------------------------


def vertex_normals(vertices: FloatArray, faces: IntArray) -> FloatArray:
    """Area-weighted vertex normals, oriented outward.

    Each vertex sums the (area-scaled) normals of its faces. "Outward" is the side that gives the
    mesh a positive signed volume (divergence theorem): if the faces wind inward, all normals are
    flipped. That is the right test for a closed body; an open body mesh is oriented by the same
    rule about its centroid.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions.
    faces : (F, 3) int
        Triangle vertex indices.

    Returns
    -------
    normals : (n, 3) float
        Unit normals; a vertex in no face gets ``(0, 0, 0)``.
    """
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centred = tri - vertices.mean(axis=0)
    signed_volume = float(
        np.einsum("ij,ij->", centred[:, 0], np.cross(centred[:, 1], centred[:, 2]))
    )
    corner_of = faces.reshape(-1)
    per_corner = np.repeat(cross, 3, axis=0)  # each face's normal once per corner
    normals = np.stack(
        [
            np.bincount(corner_of, weights=per_corner[:, d], minlength=len(vertices))
            for d in range(3)
        ],
        axis=1,
    )
    if signed_volume < 0:
        normals = -normals
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    result: FloatArray = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    return result


@functools.cache
def _ray_kernel() -> Any:
    """Compile (once) the warp kernel that casts the body rays against the clothing."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING

    @wp.kernel
    def cast(
        cloth: wp.uint64,
        body: wp.uint64,
        origins: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        directions: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        max_t: float,
        start_offset: float,
        check_body: int,
        out_face: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
        out_t: wp.array(dtype=float),  # type: ignore[valid-type]
    ) -> None:
        tid = wp.tid()
        origin = origins[tid]
        direction = directions[tid]
        out_face[tid] = -1
        out_t[tid] = -1.0
        hit = wp.mesh_query_ray(cloth, origin, direction, max_t)
        if hit.result:  # type: ignore[attr-defined]
            blocked = False
            if check_body != 0 and hit.t > start_offset:  # type: ignore[attr-defined]
                shield = wp.mesh_query_ray(
                    body,
                    origin + direction * start_offset,
                    direction,
                    hit.t - start_offset,  # type: ignore[attr-defined]
                )
                blocked = shield.result  # type: ignore[attr-defined]
            if not blocked:
                out_face[tid] = hit.face  # type: ignore[attr-defined]
                out_t[tid] = hit.t  # type: ignore[attr-defined]

    return wp, cast


def sparse_association(
    cloth_vertices: FloatArray,
    cloth_faces: IntArray,
    body_vertices: FloatArray,
    body_faces: IntArray,
    *,
    max_distance: float = RAY_MAX_DISTANCE_M,
    body_normals: FloatArray | None = None,
    occlusion: bool = True,
) -> tuple[IntArray, IntArray]:
    """Sparse association by ray shooting from the body (paper §3.1, "Sparse association").

    From every body vertex a ray is cast along its outward normal (area-weighted, see
    :func:`vertex_normals`). Where it hits the clothing within ``max_distance``, the body vertex
    is paired with the corner of the hit triangle nearest to the hit point. A ray that re-enters
    the body before reaching the clothing is dropped (``occlusion``; the paper does not say, but
    otherwise an inner-thigh ray would pair with the other trouser leg). Of the body vertices that
    picked the same clothing vertex only the Euclidean-closest is kept (ties: lowest body index),
    so each sparsely associated clothing vertex carries the same weight.

    All rays are one batched warp launch (``wp.mesh_query_ray`` on a BVH of the clothing, and of
    the body for the occlusion test); nothing loops over vertices in Python.

    Parameters
    ----------
    cloth_vertices : (n_C, 3) float
        Clothing vertex positions (metres).
    cloth_faces : (F_C, 3) int
        Clothing triangles.
    body_vertices : (n_B, 3) float
        Body vertex positions, same frame as the clothing.
    body_faces : (F_B, 3) int
        Body triangles.
    max_distance : float
        Longest ray (paper: 15 cm).
    body_normals : (n_B, 3) float, optional
        Outward body normals to use instead of the computed ones (normalised here).
    occlusion : bool
        Drop rays that pass through the body before hitting the clothing.

    Returns
    -------
    sparse_clothing : (m,) int
        Clothing vertex of each pair, strictly increasing.
    sparse_body : (m,) int
        Body vertex of each pair (each body vertex at most once).

    Raises
    ------
    ValidationError
        On malformed or non-finite inputs.
    """
    cv = _vertices(cloth_vertices, "cloth_vertices")
    cf = _faces(cloth_faces, len(cv), "cloth_faces")
    bv = _vertices(body_vertices, "body_vertices")
    bf = _faces(body_faces, len(bv), "body_faces")
    max_distance = _positive(max_distance, "max_distance")
    if body_normals is None:
        normals = vertex_normals(bv, bf)
    else:
        normals = np.asarray(body_normals, dtype=np.float64)
        if normals.shape != bv.shape or not np.all(np.isfinite(normals)):
            raise ValidationError(
                "body normals must be a finite array shaped like body_vertices",
                field="body_normals",
                value=tuple(normals.shape),
            )
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)

    wp, kernel = _ray_kernel()
    device = "cpu"
    cloth_mesh = wp.Mesh(
        points=wp.array(cv.astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(cf.reshape(-1).astype(np.int32), dtype=wp.int32, device=device),
    )
    body_mesh = wp.Mesh(
        points=wp.array(bv.astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(bf.reshape(-1).astype(np.int32), dtype=wp.int32, device=device),
    )
    n_b = len(bv)
    out_face = wp.empty(n_b, dtype=wp.int32, device=device)
    out_t = wp.empty(n_b, dtype=float, device=device)
    wp.launch(
        kernel,
        dim=n_b,
        inputs=[
            cloth_mesh.id,
            body_mesh.id,
            wp.array(bv.astype(np.float32), dtype=wp.vec3, device=device),
            wp.array(normals.astype(np.float32), dtype=wp.vec3, device=device),
            float(max_distance),
            _RAY_START_OFFSET_M,
            int(bool(occlusion)),
        ],
        outputs=[out_face, out_t],
        device=device,
    )
    face = out_face.numpy().astype(np.int64)
    t = out_t.numpy().astype(np.float64)
    # A zero normal (isolated vertex) gives a degenerate ray: never a pair.
    hit = (face >= 0) & (np.linalg.norm(normals, axis=1) > 0)
    body_idx = np.flatnonzero(hit)
    if len(body_idx) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    points = bv[body_idx] + t[body_idx, None] * normals[body_idx]
    corners = cf[face[body_idx]]  # (h, 3)
    corner_dist = np.linalg.norm(cv[corners] - points[:, None, :], axis=2)
    cloth_idx = corners[np.arange(len(corners)), np.argmin(corner_dist, axis=1)]
    pair_dist = np.linalg.norm(cv[cloth_idx] - bv[body_idx], axis=1)
    order = np.lexsort((body_idx, pair_dist, cloth_idx))
    cloth_sorted = cloth_idx[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = cloth_sorted[1:] != cloth_sorted[:-1]
    keep = order[first]
    return cloth_idx[keep].astype(np.int64), body_idx[keep].astype(np.int64)


# --- fuzzy dense association ---------------------------------------------------------------


def kernel_scale(
    vertices: FloatArray, faces: IntArray, radius: float, sigma: float
) -> tuple[float, float]:
    """The kernel radius and σ used on one mesh (the coarse-mesh rule).

    ``factor = max(1, ADAPTIVE_EDGE_FACTOR · median_edge / radius)``; both ``radius`` and ``sigma``
    are multiplied by it. On a dense mesh (median edge ≤ radius / 1.5, i.e. ≤ 2 cm for the paper's
    3 cm) the factor is 1 and the paper's constants are used unchanged. On a coarse mesh the ball
    reaches every neighbour joined by an edge up to 1.5× the median length (most of the 1-ring),
    and the kernel keeps its shape: ``radius / σ`` is fixed, so the weight at the ball's edge
    stays ``exp(−(radius / σ)²)``. On Anny's 1,229-vertex topology (median edge 3.4 cm) this
    gives a 5.0 cm radius and σ = 1.7 cm; on the default 13,718-vertex one (6 mm) the paper's.

    Parameters
    ----------
    vertices : (n, 3) float
        Mesh vertex positions.
    faces : (F, 3) int
        Mesh triangles.
    radius : float
        Requested kernel radius (paper: 3 cm).
    sigma : float
        Requested kernel width (paper: 1 cm).

    Returns
    -------
    radius, sigma : float
        The values used on this mesh.
    """
    edge = geodesic.median_edge_length(np.asarray(vertices, dtype=np.float64), faces)
    factor = max(1.0, ADAPTIVE_EDGE_FACTOR * edge / radius)
    return radius * factor, sigma * factor


def _kernel_matrix(
    graph: Any, vertices: FloatArray, sources: IntArray, radius: float, sigma: float
) -> sparse.csr_matrix:
    """A (m, n) sparse matrix, ``A[p, k] = exp(−d(k, sources[p])² / σ²)`` for ``d <= radius``."""
    n = len(vertices)
    rows, cols, dist = geodesic.limited_distances(graph, sources, radius, vertices=vertices)
    values = np.exp(-(dist**2) / sigma**2)
    result: sparse.csr_matrix = sparse.csr_matrix((values, (rows, cols)), shape=(len(sources), n))
    return result


def _row_top_k(matrix: sparse.csr_matrix, k: int) -> tuple[IntArray, FloatArray, IntArray]:
    """Row-wise top-k of a CSR matrix, vectorised (ties: lower column first).

    Returns ``(indices, values, counts)``: ``(n_rows, k)`` arrays (unused slots ``-1`` / 0) and
    the number of filled slots of each row.
    """
    matrix = matrix.tocsr()
    matrix.sum_duplicates()
    n_rows = matrix.shape[0]
    row_nnz = np.diff(matrix.indptr)
    rows = np.repeat(np.arange(n_rows), row_nnz)
    order = np.lexsort((matrix.indices, -matrix.data, rows))
    rank = np.arange(matrix.nnz) - matrix.indptr[rows]  # rows stay grouped: rows[order] == rows
    keep = rank < k
    sel = order[keep]
    indices = np.full((n_rows, k), -1, dtype=np.int64)
    values = np.zeros((n_rows, k), dtype=np.float64)
    indices[rows[keep], rank[keep]] = matrix.indices[sel]
    values[rows[keep], rank[keep]] = matrix.data[sel]
    return indices, values, np.minimum(row_nnz, k)


def _pad_with_nearest(
    indices: IntArray, counts: IntArray, rows: IntArray, query: FloatArray, tree: cKDTree, n_b: int
) -> None:
    """Fill the empty slots of ``rows`` in place with the nearest body vertices not in the row."""
    if len(rows) == 0:
        return
    n_f = indices.shape[1]
    k = min(n_b, 2 * n_f)
    _, nearest = tree.query(query, k=k)
    nearest = np.asarray(nearest, dtype=np.int64).reshape(len(rows), k)
    # Membership of each candidate in its own row, as keys row * n_b + vertex (no (r, k, n_f) cube).
    local = np.arange(len(rows))[:, None]
    present = indices[rows]  # (r, n_f), -1 in empty slots
    present_keys = (local * n_b + present)[present >= 0]
    duplicate = np.isin(local * n_b + nearest, present_keys)
    rank = np.cumsum(~duplicate, axis=1) - 1  # rank among the non-duplicates
    missing = n_f - counts[rows]
    take = ~duplicate & (rank < missing[:, None])
    r, c = np.nonzero(take)
    indices[rows[r], counts[rows[r]] + rank[r, c]] = nearest[r, c]


def _harmonic_fill(
    cloth_vertices: FloatArray,
    cloth_faces: IntArray,
    targets: IntArray,
    known: IntArray,
    indices: IntArray,
    weights: FloatArray,
    n_b: int,
) -> None:
    """Fill ``targets`` rows in place with the harmonic extension of the ``known`` rows.

    Each row is a distribution over body vertices (an ``n_B``-vector). The unknown rows solve the
    discrete Dirichlet problem ``L_UU X_U = W_UK X_K`` on the clothing graph (edge weights
    1 / length, free boundaries get the natural Neumann condition), so every target row is a
    convex combination of known rows — rows sum to 1, entries are non-negative — blending the
    legs' associations where the known regions of both legs meet. The top ``n_f`` entries per row
    are kept (ties: lower body index), strongest first; slots left without a positive entry get
    weight 0 and index ``-1`` (the caller pads them). Memory is bounded by solving over blocks of
    body-vertex columns and merging a running top-``n_f``.
    """
    n_f = indices.shape[1]
    n_c = len(cloth_vertices)
    edges = geodesic.unique_edges(cloth_faces)
    length = np.linalg.norm(cloth_vertices[edges[:, 0]] - cloth_vertices[edges[:, 1]], axis=1)
    conductance = 1.0 / np.maximum(length, 1e-12)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adjacency = sparse.csr_matrix(
        (np.concatenate([conductance, conductance]), (rows, cols)), shape=(n_c, n_c)
    )
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    laplacian_uu = (sparse.diags(degree[targets]) - adjacency[targets][:, targets]).tocsc()
    known_rows = sparse.csr_matrix(
        (
            weights[known].ravel(),
            (np.repeat(np.arange(len(known)), n_f), np.maximum(indices[known].ravel(), 0)),
        ),
        shape=(len(known), n_b),
    )
    known_rows.eliminate_zeros()
    rhs = (adjacency[targets][:, known] @ known_rows).tocsc()
    columns = np.flatnonzero(np.diff(rhs.indptr))
    solver = splinalg.splu(laplacian_uu)
    n_u = len(targets)
    best_index = np.full((n_u, n_f), -1, dtype=np.int64)
    best_value = np.full((n_u, n_f), -1.0)
    block = max(1, geodesic.DIJKSTRA_BLOCK_ENTRIES // max(n_u, 1))
    for start in range(0, len(columns), block):
        chunk = columns[start : start + block]
        solution = solver.solve(rhs[:, chunk].toarray())
        value = np.concatenate([best_value, np.atleast_2d(solution).reshape(n_u, -1)], axis=1)
        index = np.concatenate([best_index, np.broadcast_to(chunk, (n_u, len(chunk)))], axis=1)
        order = np.lexsort((index, -value), axis=-1)[:, :n_f]
        best_value = np.take_along_axis(value, order, axis=1)
        best_index = np.take_along_axis(index, order, axis=1)
    positive = best_value > 0
    best_value = np.where(positive, best_value, 0.0)
    best_index = np.where(positive, best_index, -1)
    total = best_value.sum(axis=1, keepdims=True)
    weights[targets] = np.divide(best_value, total, out=np.zeros_like(best_value), where=total > 0)
    indices[targets] = best_index


def fuzzy_association(
    cloth_vertices: FloatArray,
    cloth_faces: IntArray,
    body_vertices: FloatArray,
    body_faces: IntArray,
    sparse_clothing: IntArray,
    sparse_body: IntArray,
    *,
    n_f: int = DEFAULT_N_FUZZY,
    sigma: float = FUZZY_SIGMA_M,
    radius: float = FUZZY_RADIUS_M,
    fill_unreached: str = "harmonic",
) -> Association:
    """Fuzzy dense association by geodesic diffusion (paper §3.1, Eq. 2).

    ``P(k, l) = Σ_p exp(−r_C(k, i_p) / σ_C²) · exp(−r_B(l, j_p) / σ_B²)`` over the sparse pairs
    ``p = (i_p, j_p)``, ``r`` squared geodesic distances, each factor only within the kernel
    radius. The paper's kernel is the case σ_C = σ_B = σ. The sum separates, so
    ``P = A_Cᵀ A_B`` with sparse ``A_C[p, k]`` (m × n_C) and ``A_B[p, l]`` (m × n_B): one sparse
    matrix product, no loop over pairs. Each clothing vertex keeps the ``n_f`` body vertices of
    highest ``P`` (vectorised row-wise top-k), normalised to weights summing to 1.

    Geodesic distances are shortest paths on the edge graph plus unfolded diagonals
    (:mod:`clothlayer.geodesic`): an upper bound, tighter than edges alone. On a coarse mesh the
    radius and σ are widened per mesh (:func:`kernel_scale`); dense meshes use the paper's values.

    Fallbacks, so that every clothing vertex ends with ``n_f`` body vertices and a row of positive
    weights summing to 1:

    1. *Fewer than ``n_f`` candidates* (a small kernel overlap): the row is padded with the
       Euclidean-nearest body vertices not already in it, at weight 0 — arrays stay rectangular,
       and a consumer that drops zero weights sees the same skinning.
    2. *Not reached by any kernel* (``reached`` False, e.g. a skirt hem far from the legs), with
       ``fill_unreached="harmonic"`` (default): the rows of the reached vertices, read as
       distributions over body vertices, are extended harmonically over the clothing graph
       (a discrete Dirichlet problem, one sparse LU solve; see :func:`_harmonic_fill`), and the
       ``n_f`` strongest body vertices are kept. The hem thus moves with the skirt above it
       rather than with whichever leg is nearest in space, and where the parts that follow the
       left and the right thigh meet (front and back middle) it blends both: with ``n_f > 1``
       no seam opens there (§4.1). ``fill_unreached="nearest"`` instead copies the row of the
       geodesically nearest reached vertex (multi-source Dijkstra); it is simpler but keeps a
       seam where the nearest vertex switches legs (the tests measure both).
    3. *A clothing component no kernel reaches at all* (a detached part, or no sparse pair): the
       ``n_f`` Euclidean-nearest body vertices, weighted ``exp(−(d² − d_min²) / σ_B²)`` so the
       nearest has the largest weight and the row never underflows to zero.

    Parameters
    ----------
    cloth_vertices : (n_C, 3) float
        Clothing vertex positions (metres), the frame used for the sparse pairs.
    cloth_faces : (F_C, 3) int
        Clothing triangles.
    body_vertices : (n_B, 3) float
        Body vertex positions, same frame.
    body_faces : (F_B, 3) int
        Body triangles.
    sparse_clothing : (m,) int
        Clothing vertex of each sparse pair (:func:`sparse_association`).
    sparse_body : (m,) int
        Body vertex of each sparse pair.
    n_f : int
        Body vertices per clothing vertex, ``1 <= n_f <= n_B`` (``n_f > 1`` avoids the seams of
        §4.1).
    sigma : float
        Kernel width σ (paper: 1 cm) on dense meshes.
    radius : float
        Geodesic kernel radius (paper: 3 cm) on dense meshes.
    fill_unreached : {"harmonic", "nearest"}
        How vertices that no kernel reaches are filled (fallback 2).

    Returns
    -------
    Association
        Indices and weights ``(n_C, n_f)``, the sparse pairs and the ``reached`` mask.

    Raises
    ------
    ValidationError
        On malformed inputs, ``n_f`` outside ``[1, n_B]``, or non-positive ``sigma``/``radius``.
    """
    cv = _vertices(cloth_vertices, "cloth_vertices")
    cf = _faces(cloth_faces, len(cv), "cloth_faces")
    bv = _vertices(body_vertices, "body_vertices")
    bf = _faces(body_faces, len(bv), "body_faces")
    sc = _index_list(sparse_clothing, len(cv), "sparse_clothing")
    sb = _index_list(sparse_body, len(bv), "sparse_body")
    if len(sc) != len(sb):
        raise ValidationError(
            "sparse_clothing and sparse_body must have the same length",
            field="sparse_body",
            value=(len(sc), len(sb)),
        )
    if isinstance(n_f, bool) or not isinstance(n_f, int | np.integer) or not 1 <= n_f <= len(bv):
        raise ValidationError(
            f"n_f must be an integer in [1, {len(bv)}] (the number of body vertices)",
            field="n_f",
            value=n_f,
        )
    n_f = int(n_f)
    if fill_unreached not in FILL_RULES:
        raise ValidationError(
            f"fill_unreached must be one of {FILL_RULES}",
            field="fill_unreached",
            value=fill_unreached,
        )
    sigma = _positive(sigma, "sigma")
    radius = _positive(radius, "radius")
    n_c, n_b = len(cv), len(bv)

    cloth_graph = geodesic.surface_graph(cv, cf)
    body_graph = geodesic.surface_graph(bv, bf)
    radius_c, sigma_c = kernel_scale(cv, cf, radius, sigma)
    radius_b, sigma_b = kernel_scale(bv, bf, radius, sigma)

    a_c = _kernel_matrix(cloth_graph, cv, sc, radius_c, sigma_c)
    a_b = _kernel_matrix(body_graph, bv, sb, radius_b, sigma_b)
    probability = (a_c.T @ a_b).tocsr()  # (n_C, n_B), Eq. 2
    probability.eliminate_zeros()
    indices, weights, counts = _row_top_k(probability, n_f)
    reached = counts > 0

    tree = cKDTree(bv)
    short = np.flatnonzero(reached & (counts < n_f))
    _pad_with_nearest(indices, counts, short, cv[short], tree, n_b)
    if reached.any():
        weights[reached] /= weights[reached].sum(axis=1, keepdims=True)

    unreached = np.flatnonzero(~reached)
    if len(unreached) and reached.any():
        n_parts, part = csgraph.connected_components(cloth_graph, directed=False)
        part_reached = np.bincount(part[reached], minlength=n_parts) > 0
        fill = unreached[part_reached[part[unreached]]]
        if fill_unreached == "harmonic":
            _harmonic_fill(cv, cf, fill, np.flatnonzero(reached), indices, weights, n_b)
            fill_counts = np.full(n_c, n_f)
            fill_counts[fill] = (weights[fill] > 0).sum(axis=1)
            short = fill[fill_counts[fill] < n_f]
            _pad_with_nearest(indices, fill_counts, short, cv[short], tree, n_b)
        else:
            nearest, _ = geodesic.nearest_source(cloth_graph, np.flatnonzero(reached))
            indices[fill] = indices[nearest[fill]]
            weights[fill] = weights[nearest[fill]]
        unreached = unreached[~part_reached[part[unreached]]]
    # Safety net: any row still without positive weight takes the Euclidean fallback too.
    unreached = np.union1d(unreached, np.flatnonzero(~(weights.sum(axis=1) > 0)))
    if len(unreached):
        dist, near = tree.query(cv[unreached], k=n_f)
        dist = np.asarray(dist, dtype=np.float64).reshape(len(unreached), n_f)
        near = np.asarray(near, dtype=np.int64).reshape(len(unreached), n_f)
        gauss = np.exp(-(dist**2 - dist[:, :1] ** 2) / sigma_b**2)
        indices[unreached] = near
        weights[unreached] = gauss / gauss.sum(axis=1, keepdims=True)

    return Association(
        indices=indices,
        weights=weights,
        sparse_clothing=sc,
        sparse_body=sb,
        reached=reached,
    )


def associate(
    cloth_vertices: FloatArray,
    cloth_faces: IntArray,
    body_vertices: FloatArray,
    body_faces: IntArray,
    *,
    n_f: int = DEFAULT_N_FUZZY,
    sigma: float = FUZZY_SIGMA_M,
    radius: float = FUZZY_RADIUS_M,
    max_distance: float = RAY_MAX_DISTANCE_M,
    body_normals: FloatArray | None = None,
    occlusion: bool = True,
    fill_unreached: str = "harmonic",
) -> Association:
    """Sparse then fuzzy dense association of one frame pair (paper §3.1).

    Parameters
    ----------
    cloth_vertices : (n_C, 3) float
        Clothing vertex positions (metres).
    cloth_faces : (F_C, 3) int
        Clothing triangles.
    body_vertices : (n_B, 3) float
        Body vertex positions, same frame.
    body_faces : (F_B, 3) int
        Body triangles.
    n_f : int
        Body vertices per clothing vertex.
    sigma : float
        Kernel width σ (paper: 1 cm).
    radius : float
        Geodesic kernel radius (paper: 3 cm).
    max_distance : float
        Longest body ray (paper: 15 cm).
    body_normals : (n_B, 3) float, optional
        Outward body normals, computed if omitted.
    occlusion : bool
        Drop body rays that pass through the body before the clothing.
    fill_unreached : {"harmonic", "nearest"}
        How vertices that no kernel reaches are filled.

    Returns
    -------
    Association
        See :func:`fuzzy_association` for the fallbacks.
    """
    sparse_clothing, sparse_body = sparse_association(
        cloth_vertices,
        cloth_faces,
        body_vertices,
        body_faces,
        max_distance=max_distance,
        body_normals=body_normals,
        occlusion=occlusion,
    )
    return fuzzy_association(
        cloth_vertices,
        cloth_faces,
        body_vertices,
        body_faces,
        sparse_clothing,
        sparse_body,
        n_f=n_f,
        sigma=sigma,
        radius=radius,
        fill_unreached=fill_unreached,
    )


# --- consistency over several frames -------------------------------------------------------


def most_consistent(
    candidates: Sequence[Association],
    spread: FloatArray,
    *,
    cloth_faces: IntArray | None = None,
    smoothing: int = 0,
) -> Association:
    """Per clothing vertex, the candidate association whose body region explains its motion.

    One frame pair decides the paper's association; a skirt vertex that a hand happens to touch
    on that frame is then tied to the hand and follows it under every new motion. Given the
    associations made on several frames (``candidates``) and, for each, how much the offset of
    every clothing vertex varies over training frames (``spread``: a region whose local frame
    carries the vertex keeps its offset nearly constant, one it only passes by does not), each
    clothing vertex takes the row of the candidate with the smallest spread. A sleeve is near
    the arm on every frame, so all its candidates are the arm; a skirt vertex near a hand on
    one frame is near the thigh on the others, and the thigh keeps its offset steadier.

    Chosen vertex by vertex, neighbours may take different frames' rows where the spreads are
    close, which leaves seams in the offsets (the PCA then needs more components for the same
    error). With ``smoothing > 0`` the spreads are first averaged that many times over each
    vertex and its edge neighbours on ``cloth_faces`` (one sparse product per step): a vertex
    then takes the candidate that is steadiest over its neighbourhood, so a lone vertex that
    prefers another frame by a little follows its neighbours, at the price of a vertex whose
    own best differs from its whole neighbourhood's.

    Ties go to the earliest candidate (the caller puts its reference frame first), so identical
    candidates give the first one back unchanged. The sparse pairs of the result are the first
    candidate's; ``reached`` is the chosen candidate's.

    Parameters
    ----------
    candidates : sequence of Association, length K >= 1
        Associations of the same clothing to the same body (one ``n_f``), e.g. one per frame.
    spread : (K, n_C) float
        Spread of each clothing vertex's offset under each candidate (any non-negative measure:
        lower is steadier); non-finite entries never win.
    cloth_faces : (F_C, 3) int, optional
        The clothing's triangles; required when ``smoothing > 0``.
    smoothing : int
        Neighbour-averaging steps applied to ``spread`` before the choice (0: none).

    Returns
    -------
    Association
        Indices and weights ``(n_C, n_f)`` taken row by row from the candidates.

    Raises
    ------
    ValidationError
        On no candidates, candidates of different shapes, a mis-shaped ``spread``, a negative
        ``smoothing`` or smoothing without valid ``cloth_faces``.
    """
    if len(candidates) == 0:
        raise ValidationError("need at least one candidate association", field="candidates",
                              value=0)
    shape = candidates[0].indices.shape
    if any(c.indices.shape != shape or c.weights.shape != shape for c in candidates):
        raise ValidationError("candidate associations must all be (n_C, n_f) alike",
                              field="candidates",
                              value=sorted({tuple(c.indices.shape) for c in candidates}))
    score = np.asarray(spread, dtype=np.float64)
    if score.shape != (len(candidates), shape[0]):
        raise ValidationError(f"spread must be ({len(candidates)}, {shape[0]})",
                              field="spread", value=tuple(score.shape))
    if isinstance(smoothing, bool) or not isinstance(smoothing, int | np.integer) \
            or smoothing < 0:
        raise ValidationError("smoothing must be a non-negative integer", field="smoothing",
                              value=smoothing)
    if smoothing:
        if cloth_faces is None:
            raise ValidationError("smoothing needs the clothing's faces", field="cloth_faces",
                                  value=None)
        faces = _faces(cloth_faces, shape[0], "cloth_faces")
        edges = geodesic.unique_edges(faces)
        n_c = shape[0]
        ring = sparse.csr_matrix(
            (np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                       np.r_[edges[:, 1], edges[:, 0]])), shape=(n_c, n_c)
        ) + sparse.eye(n_c, format="csr")
        average = sparse.diags(1.0 / np.asarray(ring.sum(axis=1)).ravel()) @ ring
        finite = np.isfinite(score)
        # a non-finite spread (a candidate that cannot carry the vertex) stays out, and its
        # neighbours are averaged over the finite ones
        values = np.where(finite, score, 0.0).T
        counts = finite.T.astype(np.float64)
        for _ in range(int(smoothing)):
            values, counts = average @ values, average @ counts
        smoothed = np.divide(values, counts, out=np.full_like(values, np.inf),
                             where=counts > 0).T
        score = np.where(finite, smoothed, np.inf)
    score = np.where(np.isfinite(score), score, np.inf)
    choice = np.argmin(score, axis=0)  # first minimum: ties keep the earliest candidate
    rows = np.arange(shape[0])
    indices = np.stack([c.indices for c in candidates])[choice, rows]
    weights = np.stack([c.weights for c in candidates])[choice, rows]
    reached = np.stack([c.reached for c in candidates])[choice, rows]
    first = candidates[0]
    return Association(indices=indices, weights=weights, sparse_clothing=first.sparse_clothing,
                       sparse_body=first.sparse_body, reached=reached)
