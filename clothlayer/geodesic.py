"""Short-range geodesic distances on triangle meshes, for the association kernels (paper §3.1).

The fuzzy association (Eq. 2) needs squared geodesic distances only within a few centimetres of
each sparse pair. We approximate them by shortest paths on a graph over the mesh vertices:

* every mesh edge, weighted by its length, and
* for every interior edge ``(a, b)`` shared by two triangles ``(a, b, c)`` and ``(a, b, d)``
  whose unfolded quad ``a c b d`` is convex, the "diagonal" ``(c, d)`` weighted by the length of
  the straight segment across the two unfolded triangles.

Each graph edge is the length of a real path on the surface, so graph distances never
underestimate the geodesic distance. The plain edge graph overestimates it by up to ~15 % on a
regular triangulation (a path zig-zags along edges); the unfolded diagonals roughly halve that
error on the same mesh (``tests/clothlayer/test_association.py`` measures both on a flat grid, where
the exact geodesic distance is the Euclidean one), at the cost of about 1.5× more graph edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from clothlayer.typed import FloatArray, IntArray

#: Upper bound on the entries of one dense (sources × vertices) Dijkstra block (32 MB of float64):
#: bounds memory whatever the number of sources.
DIJKSTRA_BLOCK_ENTRIES = 4_000_000

#: Sources per block when Dijkstra runs on local subgraphs, and the grid cell (in multiples of the
#: distance limit) that orders sources into spatially compact blocks.
_LOCAL_BLOCK_SOURCES = 256
_LOCAL_CELL_FACTOR = 4.0

#: Graph weight given to zero-length edges (coincident vertices) so that csgraph keeps them.
_MIN_EDGE_LENGTH_M = 1e-12


def unique_edges(faces: IntArray) -> IntArray:
    """Return the undirected edges of a triangle mesh.

    Parameters
    ----------
    faces : (F, 3) int
        Triangle vertex indices.

    Returns
    -------
    edges : (E, 2) int
        Each edge once, ``edges[:, 0] < edges[:, 1]``, sorted lexicographically.
    """
    faces = np.asarray(faces, dtype=np.int64)
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    # One int64 key per edge: a 1-D unique is ~10x faster than np.unique(axis=0).
    base = int(pairs.max()) + 1
    keys = np.unique(pairs[:, 0] * base + pairs[:, 1])
    result: IntArray = np.stack([keys // base, keys % base], axis=1)
    return result


def median_edge_length(vertices: FloatArray, faces: IntArray) -> float:
    """Return the median length of the mesh's unique edges (0.0 for a mesh without edges).

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions.
    faces : (F, 3) int
        Triangle vertex indices.
    """
    edges = unique_edges(faces)
    if len(edges) == 0:
        return 0.0
    lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    return float(np.median(lengths))


def _unfolded_diagonals(vertices: FloatArray, faces: IntArray) -> tuple[IntArray, FloatArray]:
    """Diagonals across pairs of triangles whose unfolded quad is convex, with their lengths.

    For the interior edge ``(a, b)`` with opposite vertices ``c`` and ``d``, the two triangles are
    unfolded into the plane around ``(a, b)``; the segment ``c d`` lies inside the quad when the
    angles at ``a`` and at ``b`` (each summed over both triangles) are below π, and its length
    follows from the law of cosines: ``|cd|² = |ac|² + |ad|² − 2 |ac| |ad| cos(α_c + α_d)``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    n_faces = len(faces)
    # Directed half-edges (u, v) with the opposite corner w of their face.
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    w = faces[:, [2, 0, 1]].reshape(-1)
    lo = np.minimum(u, v)
    hi = np.maximum(u, v)
    order = np.lexsort((hi, lo))
    lo, hi, w = lo[order], hi[order], w[order]
    # Manifold interior edges appear exactly twice in a row of the sorted list.
    same_next = (lo[:-1] == lo[1:]) & (hi[:-1] == hi[1:])
    group_start = np.ones(3 * n_faces, dtype=bool)
    group_start[1:] = ~same_next
    group_id = np.cumsum(group_start) - 1
    group_size = np.bincount(group_id)
    first = np.flatnonzero(group_start)
    pair_first = first[group_size == 2]
    a, b = lo[pair_first], hi[pair_first]
    c, d = w[pair_first], w[pair_first + 1]
    keep = c != d
    a, b, c, d = a[keep], b[keep], c[keep], d[keep]

    def angle(at: IntArray, p: IntArray, q: IntArray) -> FloatArray:
        e1 = vertices[p] - vertices[at]
        e2 = vertices[q] - vertices[at]
        n1 = np.linalg.norm(e1, axis=1)
        n2 = np.linalg.norm(e2, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("ij,ij->i", e1, e2) / (n1 * n2)
        result: FloatArray = np.arccos(np.clip(cos, -1.0, 1.0))
        return result

    angle_a = angle(a, b, c) + angle(a, b, d)
    angle_b = angle(b, a, c) + angle(b, a, d)
    ac = np.linalg.norm(vertices[c] - vertices[a], axis=1)
    ad = np.linalg.norm(vertices[d] - vertices[a], axis=1)
    squared = ac**2 + ad**2 - 2.0 * ac * ad * np.cos(angle_a)
    convex = (angle_a < np.pi) & (angle_b < np.pi) & np.isfinite(squared)
    lengths: FloatArray = np.sqrt(np.maximum(squared[convex], 0.0))
    pairs: IntArray = np.stack([c[convex], d[convex]], axis=1)
    return pairs, lengths


def surface_graph(
    vertices: FloatArray, faces: IntArray, *, unfold_diagonals: bool = True
) -> sparse.csr_matrix:
    """Build the weighted vertex graph whose shortest paths approximate geodesic distances.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions.
    faces : (F, 3) int
        Triangle vertex indices.
    unfold_diagonals : bool
        Also connect the far corners of adjacent triangles (see the module docstring); ``False``
        gives the plain edge graph.

    Returns
    -------
    graph : (n, n) scipy.sparse.csr_matrix
        Symmetric, entries are path lengths in the units of ``vertices``.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    n = len(vertices)
    edges = unique_edges(faces)
    lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    if unfold_diagonals and len(faces):
        diagonals, diagonal_lengths = _unfolded_diagonals(vertices, faces)
        edges = np.concatenate([edges, diagonals])
        lengths = np.concatenate([lengths, diagonal_lengths])
    lengths = np.maximum(lengths, _MIN_EDGE_LENGTH_M)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    data = np.concatenate([lengths, lengths])
    # A pair joined both by an edge and by a diagonal (tiny meshes) keeps the shorter path.
    key = rows * n + cols
    order = np.lexsort((data, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    keep = order[first]
    graph = sparse.csr_matrix((data[keep], (rows[keep], cols[keep])), shape=(n, n))
    result: sparse.csr_matrix = graph
    return result


def limited_distances(
    graph: Any, sources: IntArray, limit: float, *, vertices: FloatArray | None = None
) -> tuple[IntArray, IntArray, FloatArray]:
    """Shortest-path distances from each source to every vertex within ``limit``.

    Runs ``scipy.sparse.csgraph.dijkstra(..., limit=limit)`` over blocks of sources and keeps only
    the finite entries. scipy fills a dense (block × vertices) array per call, so the cost would
    grow as sources × vertices; with ``vertices`` given, sources are taken in spatial order and
    each block runs on the subgraph of vertices inside its sources' bounding box grown by
    ``limit``. That is exact: every graph edge is at least as long as the straight segment between
    its ends (true of :func:`surface_graph`), so no path of length ``<= limit`` leaves the box.
    Either way a block holds at most :data:`DIJKSTRA_BLOCK_ENTRIES` dense entries.

    Parameters
    ----------
    graph : (n, n) scipy.sparse matrix
        Symmetric weighted graph, e.g. from :func:`surface_graph`.
    sources : (m,) int
        Source vertices (repeats allowed).
    limit : float
        Largest distance returned.
    vertices : (n, 3) float, optional
        Vertex positions of the graph, enabling the local subgraphs.

    Returns
    -------
    source_rows : (nnz,) int
        Position in ``sources`` of each entry.
    targets : (nnz,) int
        Vertex reached.
    distances : (nnz,) float
        Graph distance, ``0 <= distance <= limit`` (the source itself is included at 0).
    """
    sources = np.asarray(sources, dtype=np.int64)
    n = graph.shape[0]
    graph = sparse.csr_matrix(graph)
    block = max(1, DIJKSTRA_BLOCK_ENTRIES // max(n, 1))
    if vertices is not None:
        block = min(block, _LOCAL_BLOCK_SOURCES)
        # Spatially coherent blocks: sources sorted by the cell of a coarse grid.
        cell = np.floor(vertices[sources] / (_LOCAL_CELL_FACTOR * max(limit, 1e-12)))
        order = np.lexsort(cell.T[::-1])
    else:
        order = np.arange(len(sources))
    rows_out: list[IntArray] = []
    cols_out: list[IntArray] = []
    dist_out: list[FloatArray] = []
    for start in range(0, len(sources), block):
        positions = order[start : start + block]
        chunk = sources[positions]
        local: IntArray
        indices: IntArray
        if vertices is not None:
            lo = vertices[chunk].min(axis=0) - limit
            hi = vertices[chunk].max(axis=0) + limit
            local = np.flatnonzero(np.all((vertices >= lo) & (vertices <= hi), axis=1))
            sub = graph[local][:, local]
            indices = np.searchsorted(local, chunk)
        else:
            local = np.arange(n)
            sub = graph
            indices = chunk
        dist = np.atleast_2d(csgraph.dijkstra(sub, directed=True, indices=indices, limit=limit))
        r, c = np.nonzero(np.isfinite(dist))
        rows_out.append(positions[r])
        cols_out.append(local[c])
        dist_out.append(dist[r, c])
    if not rows_out:
        empty_i = np.zeros(0, dtype=np.int64)
        return empty_i, empty_i.copy(), np.zeros(0, dtype=np.float64)
    return (
        np.concatenate(rows_out).astype(np.int64),
        np.concatenate(cols_out).astype(np.int64),
        np.concatenate(dist_out),
    )


def nearest_source(graph: Any, sources: IntArray) -> tuple[IntArray, FloatArray]:
    """For every vertex, the graph-nearest of ``sources`` (one multi-source Dijkstra).

    Parameters
    ----------
    graph : (n, n) scipy.sparse matrix
        Symmetric weighted graph.
    sources : (s,) int
        Source vertices, ``s >= 1``.

    Returns
    -------
    nearest : (n,) int
        The nearest source vertex, ``-1`` where no source is connected.
    distance : (n,) float
        Graph distance to it, ``inf`` where no source is connected.
    """
    distance, _, nearest = csgraph.dijkstra(
        graph,
        directed=True,
        indices=np.asarray(sources, dtype=np.int64),
        min_only=True,
        return_predecessors=True,
    )
    nearest = np.where(np.isfinite(distance), nearest, -1).astype(np.int64)
    return nearest, distance
