"""Sparse and fuzzy clothing-to-body association (paper §3.1, §4.1) on the real Anny body."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.sparse import csgraph

from clothlayer import association as assoc
from clothlayer import geodesic
from clothlayer.constants import FUZZY_RADIUS_M, FUZZY_SIGMA_M, RAY_MAX_DISTANCE_M
from clothlayer.errors import ValidationError

os.environ.setdefault("ANNY_CACHE_DIR", os.path.expanduser("~/.cache/clothlayer/anny"))
os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/clothlayer/warp"))

LEG_SPREAD_DEG = 25.0


# --- fixtures: the body, a tight garment and a skirt ---------------------------------------


def _rotation_about_local_y(model: Any, degrees: float) -> Any:
    import torch

    a = np.radians(degrees)
    rot = np.eye(4)
    rot[2, 2] = rot[0, 0] = np.cos(a)
    rot[2, 0], rot[0, 2] = -np.sin(a), np.sin(a)
    return torch.tensor(rot, dtype=model.dtype)[None]


@pytest.fixture(scope="module")
def body() -> dict[str, Any]:
    """Anny on the 1,229-vertex topology: rest mesh and, for a legs-apart pose, the per-vertex
    blended LBS transforms G (V, 4, 4) and the posed vertices."""
    anny = pytest.importorskip("anny")
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    model = anny.Anny(topology="notoes_collapse10pc")
    rest = model(pose_parameters=None, phenotype_kwargs={})
    vertices = rest["rest_vertices"][0].numpy().astype(np.float64)
    faces = model.get_triangular_faces().numpy().astype(np.int64)
    # Local Y of upperleg01 swings the leg sideways: +angle takes the left leg inward.
    pose = {
        "upperleg01.L": _rotation_about_local_y(model, -LEG_SPREAD_DEG),
        "upperleg01.R": _rotation_about_local_y(model, LEG_SPREAD_DEG),
    }
    transforms, _ = model.get_bone_transforms(pose, rest["rest_bone_poses"])
    transforms = transforms[0].numpy()
    n = len(vertices)
    weights = np.zeros((n, model.bone_count))
    np.add.at(
        weights,
        (np.arange(n)[:, None], model.vertex_bone_indices.numpy()),
        model.vertex_bone_weights.numpy(),
    )
    blended = (weights @ transforms.reshape(-1, 16)).reshape(n, 4, 4)
    posed = model(pose_parameters=pose, phenotype_kwargs={})["vertices"][0].numpy()
    assert_allclose(_apply(blended, vertices), posed, atol=1e-9)  # G is anny's own skinning
    assert posed[:, 0].max() > vertices[:, 0].max() + 0.03  # the legs really spread
    return {"vertices": vertices, "faces": faces, "G": blended, "posed": posed}


def _apply(transforms: np.ndarray, points: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.einsum("kij,kj->ki", transforms[:, :3, :3], points) + transforms[:, :3, 3]
    return out


def tight_garment(vertices: np.ndarray, faces: np.ndarray, offset: float = 0.015) -> tuple:
    """The torso region of the body pushed ``offset`` outward along the normals.

    Returns ``(cloth_vertices, cloth_faces, source)``; ``source[k]`` is the body vertex that
    cloth vertex ``k`` was made from.
    """
    v = vertices
    inside = (v[:, 2] > -0.05) & (v[:, 2] < 0.35) & (np.abs(v[:, 0]) < 0.2)
    keep = inside[faces].all(axis=1)
    source, local = np.unique(faces[keep], return_inverse=True)
    normals = assoc.vertex_normals(vertices, faces)
    cloth = vertices[source] + offset * normals[source]
    return cloth, local.reshape(-1, 3), source


def skirt(
    n_rings: int = 30, n_around: int = 64, z_waist: float = 0.12, z_hem: float = -0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An open, flared elliptic tube from the waist to below the knee, hem far from the legs.

    Returns ``(vertices, faces, ring)``; ``ring[k]`` is 0 at the waist, ``n_rings - 1`` at the hem.
    """
    z = np.linspace(z_waist, z_hem, n_rings)
    depth = z_waist - z
    flare = 0.45 * np.maximum(depth - 0.15, 0.0) ** 1.5
    half_width = 0.18 + 0.12 * depth + flare
    half_depth = 0.13 + 0.12 * depth + flare
    theta = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    verts = np.stack(
        [
            half_width[:, None] * np.cos(theta)[None],
            -0.02 + half_depth[:, None] * np.sin(theta)[None],
            np.repeat(z[:, None], n_around, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    r = np.arange(n_rings - 1)[:, None]
    c = np.arange(n_around)[None]
    v00 = r * n_around + c
    v01 = r * n_around + (c + 1) % n_around
    v10, v11 = v00 + n_around, v01 + n_around
    faces = np.concatenate(
        [np.stack([v00, v10, v11], -1).reshape(-1, 3), np.stack([v00, v11, v01], -1).reshape(-1, 3)]
    )
    return verts, faces, np.repeat(np.arange(n_rings), n_around)


@pytest.fixture(scope="module")
def skirt_pairs(body: dict[str, Any]) -> dict[str, Any]:
    cv, cf, ring = skirt()
    sc, sb = assoc.sparse_association(cv, cf, body["vertices"], body["faces"])
    return {"vertices": cv, "faces": cf, "ring": ring, "sc": sc, "sb": sb}


def _skirt_association(body: dict[str, Any], s: dict[str, Any], n_f: int, **kw: Any) -> Any:
    return assoc.fuzzy_association(
        s["vertices"], s["faces"], body["vertices"], body["faces"], s["sc"], s["sb"], n_f=n_f, **kw
    )


def _check_rows(a: assoc.Association, n_c: int, n_b: int, n_f: int) -> None:
    assert a.indices.shape == (n_c, n_f) and a.weights.shape == (n_c, n_f)
    assert np.issubdtype(a.indices.dtype, np.integer)
    assert a.indices.min() >= 0 and a.indices.max() < n_b
    assert np.all(a.weights >= 0)
    assert_allclose(a.weights.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(a.weights.max(axis=1) > 0)
    # strongest first, and no body vertex twice in a row (padding uses fresh neighbours)
    assert np.all(np.diff(a.weights, axis=1) <= 1e-15)
    sorted_rows = np.sort(a.indices, axis=1)
    assert np.all(np.diff(sorted_rows, axis=1) > 0)


# --- sparse association ------------------------------------------------------------------


def test_sparse_pairs_of_an_offset_garment_are_short_and_one_per_vertex(body: dict) -> None:
    cv, cf, source = tight_garment(body["vertices"], body["faces"])
    sc, sb = assoc.sparse_association(cv, cf, body["vertices"], body["faces"])
    assert len(np.unique(sc)) == len(sc) and len(np.unique(sb)) == len(sb)
    assert np.all(np.diff(sc) > 0)
    pair_distance = np.linalg.norm(cv[sc] - body["vertices"][sb], axis=1)
    # ray length <= 15 cm, plus at most the distance from the hit to its nearest corner
    assert pair_distance.max() < RAY_MAX_DISTANCE_M
    assert np.median(pair_distance) < 0.02  # the garment is a 1.5 cm offset
    # roughly one pair per clothing vertex (rays from the body under the garment's border can
    # miss it), and mostly the body vertex the garment vertex was made from
    pairs = np.sort(np.concatenate([cf[:, [0, 1]], cf[:, [1, 2]], cf[:, [2, 0]]]), axis=1)
    edges, count = np.unique(pairs, axis=0, return_counts=True)
    border = np.zeros(len(cv), dtype=bool)
    border[edges[count == 1].ravel()] = True
    paired = np.isin(np.arange(len(cv)), sc)
    assert paired[~border].mean() > 0.9
    assert paired.mean() > 0.65
    assert np.mean(source[sc] == sb) > 0.9


def test_sparse_rays_respect_max_distance(body: dict) -> None:
    cv, cf, _ = tight_garment(body["vertices"], body["faces"], offset=0.05)
    near = assoc.sparse_association(cv, cf, body["vertices"], body["faces"], max_distance=0.15)
    short = assoc.sparse_association(cv, cf, body["vertices"], body["faces"], max_distance=0.03)
    assert len(near[0]) > 0.6 * len(cv)
    assert len(short[0]) < 0.05 * len(cv)  # a 5 cm offset is out of a 3 cm ray's reach


def _segments_cross_mesh(
    start: np.ndarray, end: np.ndarray, verts: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """Brute-force Möller–Trumbore: does each segment start→end cross a triangle?"""
    a, b, c = (verts[faces[:, i]][None] for i in range(3))
    d = (end - start)[:, None, :]
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("rfi,rfi->rf", e1.repeat(len(start), 0), p)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = start[:, None, :] - a
        u = np.einsum("rfi,rfi->rf", s, p) / det
        q = np.cross(s, e1)
        v = np.einsum("rfi,rfi->rf", d.repeat(len(faces), 1), q) / det
        t = np.einsum("rfi,rfi->rf", e2.repeat(len(start), 0), q) / det
    hit = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1)
    result: np.ndarray = hit.any(axis=1)
    return result


def test_sparse_rays_blocked_by_the_body_are_dropped(body: dict) -> None:
    """A cloth plate beside the left leg (plane x = 0.3): rays from the right leg reach it only
    through the left leg; exactly the rays that cross the body on the way are dropped."""
    v, f = body["vertices"], body["faces"]
    grid_v, plate_f = _grid(0.6, 0.02)
    plate_v = np.stack([np.full(len(grid_v), 0.3), grid_v[:, 0] - 0.3, grid_v[:, 1] - 0.5], 1)
    kw: dict[str, Any] = {"max_distance": 0.5}
    free = assoc.sparse_association(plate_v, plate_f, v, f, occlusion=False, **kw)[1]
    seen = assoc.sparse_association(plate_v, plate_f, v, f, **kw)[1]
    assert np.isin(seen, free).all()
    dropped = np.setdiff1d(free, seen)
    assert len(seen) >= 20 and len(dropped) >= 3
    normals = assoc.vertex_normals(v, f)
    start = v[free] + 1e-3 * normals[free]
    end = v[free] + ((0.3 - v[free, 0]) / normals[free, 0])[:, None] * normals[free]
    crosses = _segments_cross_mesh(start, end, v, f)
    assert_array_equal(crosses, np.isin(free, dropped))
    assert (v[dropped, 0] < 0).mean() > 0.5  # mostly the right leg, seen through the left one


# --- fuzzy association: invariants --------------------------------------------------------


@pytest.mark.parametrize("n_f", range(1, 9))
def test_every_clothing_vertex_gets_n_f_weights_summing_to_one(
    body: dict, skirt_pairs: dict, n_f: int
) -> None:
    a = _skirt_association(body, skirt_pairs, n_f)
    _check_rows(a, len(skirt_pairs["vertices"]), len(body["vertices"]), n_f)
    cv, cf, _ = tight_garment(body["vertices"], body["faces"])
    t = assoc.associate(cv, cf, body["vertices"], body["faces"], n_f=n_f)
    _check_rows(t, len(cv), len(body["vertices"]), n_f)


def test_association_is_deterministic(body: dict, skirt_pairs: dict) -> None:
    s = skirt_pairs
    first = assoc.associate(s["vertices"], s["faces"], body["vertices"], body["faces"], n_f=4)
    second = assoc.associate(s["vertices"], s["faces"], body["vertices"], body["faces"], n_f=4)
    for name in ("indices", "weights", "sparse_clothing", "sparse_body", "reached"):
        assert_array_equal(getattr(first, name), getattr(second, name))
    assert_array_equal(first.sparse_clothing, s["sc"])


def test_tight_garment_associates_to_the_body_under_it(body: dict) -> None:
    cv, cf, source = tight_garment(body["vertices"], body["faces"])
    a = assoc.associate(cv, cf, body["vertices"], body["faces"], n_f=4)
    assert a.reached.mean() > 0.95
    strongest = body["vertices"][a.indices[:, 0]]
    miss = np.linalg.norm(strongest - body["vertices"][source], axis=1)
    assert np.median(miss) == 0.0
    assert np.percentile(miss, 95) < 0.06  # within about one coarse edge


def test_coarse_mesh_kernel_is_widened_dense_mesh_keeps_the_paper_constants(body: dict) -> None:
    r, s = assoc.kernel_scale(body["vertices"], body["faces"], FUZZY_RADIUS_M, FUZZY_SIGMA_M)
    edge = geodesic.median_edge_length(body["vertices"], body["faces"])
    assert edge > 0.02  # Anny's 1,229-vertex topology: a 3 cm ball would hold only its centre
    assert r == pytest.approx(assoc.ADAPTIVE_EDGE_FACTOR * edge)
    assert r / s == pytest.approx(FUZZY_RADIUS_M / FUZZY_SIGMA_M)
    fine_v, fine_f = _grid(0.2, 0.005)
    assert assoc.kernel_scale(fine_v, fine_f, FUZZY_RADIUS_M, FUZZY_SIGMA_M) == (
        FUZZY_RADIUS_M,
        FUZZY_SIGMA_M,
    )
    # on the coarse body, the widened kernel fills rows from the kernel itself, not from padding
    cv, cf, _ = tight_garment(body["vertices"], body["faces"])
    sc, sb = assoc.sparse_association(cv, cf, body["vertices"], body["faces"])
    a = assoc.fuzzy_association(cv, cf, body["vertices"], body["faces"], sc, sb, n_f=4)
    assert np.mean((a.weights > 0).sum(axis=1) == 4) > 0.9


# --- fallbacks ------------------------------------------------------------------------------


def test_skirt_hem_is_unreached_and_blends_the_reached_skirt_above(
    body: dict, skirt_pairs: dict
) -> None:
    s = skirt_pairs
    hem = s["ring"] == s["ring"].max()
    a = _skirt_association(body, s, 4)
    assert not a.reached[hem].any()  # no ray and no kernel gets to the hem
    assert a.reached[s["ring"] <= 5].mean() > 0.5  # the waist band is mostly reached
    # harmonic fill: the hem's body vertices are drawn from the reached rows' body vertices
    support = np.unique(a.indices[a.reached][a.weights[a.reached] > 0])
    assert np.isin(a.indices[hem][a.weights[hem] > 0], support).all()
    # ... and at the front and back middle both thighs carry weight (with n_f = 1 one has none)
    v_b = body["vertices"]
    middle = hem & (np.abs(s["vertices"][:, 0]) < 0.01)
    for k in np.flatnonzero(middle):
        w = a.weights[k]
        left = w[v_b[a.indices[k], 0] > 0.02].sum()
        right = w[v_b[a.indices[k], 0] < -0.02].sum()
        assert min(left, right) > 0.1, (k, left, right)


def test_nearest_fill_copies_the_geodesically_nearest_reached_vertex(
    body: dict, skirt_pairs: dict
) -> None:
    s = skirt_pairs
    a = _skirt_association(body, s, 4, fill_unreached="nearest")
    graph = geodesic.surface_graph(s["vertices"], s["faces"])
    dist = csgraph.dijkstra(graph, indices=np.flatnonzero(a.reached))  # (reached, n_C)
    reached = np.flatnonzero(a.reached)
    unreached = np.flatnonzero(~a.reached)
    assert len(unreached) > 64
    for k in unreached:  # a copy of one of the (possibly tied) nearest reached vertices
        nearest = reached[dist[:, k] <= dist[:, k].min() + 1e-12]
        same = (a.indices[nearest] == a.indices[k]).all(axis=1)
        same &= (a.weights[nearest] == a.weights[k]).all(axis=1)
        assert same.any(), k


def _grid(size: float, step: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    n = round(size / step) + 1
    xs = np.linspace(0.0, size, n)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    verts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    faces = np.concatenate(
        [
            np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3),
            np.stack([idx[:-1, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 3),
        ]
    )
    return verts, faces


def test_harmonic_fill_and_detached_component_fallback() -> None:
    """A strip of cloth over a small body plate, plus a detached patch far away.

    The strip's part beyond the plate is filled harmonically (mean-value property on the clothing
    graph, exactly, since n_f is large enough for nothing to be truncated); the detached patch
    gets Euclidean-nearest body vertices with Gaussian weights.
    """
    body_v, body_f = _grid(0.04, 0.01)  # 25 vertices
    strip_v, strip_f = _grid(0.16, 0.01, z=0.01)
    patch_v, patch_f = _grid(0.02, 0.01, z=0.01)
    patch_v = patch_v + [1.0, 1.0, 0.0]
    cloth_v = np.concatenate([strip_v, patch_v])
    cloth_f = np.concatenate([strip_f, patch_f + len(strip_v)])
    sc, sb = assoc.sparse_association(cloth_v, cloth_f, body_v, body_f, occlusion=False)
    assert len(sc) > 0 and np.all(sc < len(strip_v))
    n_b = len(body_v)
    a = assoc.fuzzy_association(cloth_v, cloth_f, body_v, body_f, sc, sb, n_f=n_b)
    _check_rows(a, len(cloth_v), n_b, n_b)
    dense = np.zeros((len(cloth_v), n_b))
    np.put_along_axis(dense, a.indices, a.weights, axis=1)
    edges = geodesic.unique_edges(cloth_f)
    length = np.linalg.norm(cloth_v[edges[:, 0]] - cloth_v[edges[:, 1]], axis=1)
    adjacency = np.zeros((len(cloth_v), len(cloth_v)))
    adjacency[edges[:, 0], edges[:, 1]] = adjacency[edges[:, 1], edges[:, 0]] = 1 / length
    filled = np.flatnonzero(~a.reached[: len(strip_v)])
    assert len(filled) > 100
    mean_of_neighbours = adjacency[filled] @ dense / adjacency[filled].sum(axis=1, keepdims=True)
    assert_allclose(dense[filled], mean_of_neighbours, atol=1e-10)
    # the detached patch: nearest body vertices, Gaussian in distance, nearest first
    patch = np.arange(len(strip_v), len(cloth_v))
    assert not a.reached[patch].any()
    d = np.linalg.norm(patch_v[:, None, :] - body_v[a.indices[patch]], axis=2)
    assert_allclose(d[:, 0], np.min(np.linalg.norm(patch_v[:, None] - body_v[None], axis=2), 1))
    radius_b, sigma_b = assoc.kernel_scale(body_v, body_f, FUZZY_RADIUS_M, FUZZY_SIGMA_M)
    expected = np.exp(-(d**2 - d[:, :1] ** 2) / sigma_b**2)
    assert_allclose(a.weights[patch], expected / expected.sum(axis=1, keepdims=True))


def test_no_sparse_pair_at_all_falls_back_to_nearest_body_vertices(body: dict) -> None:
    cv, cf, _ = skirt(n_rings=4, n_around=16)
    empty = np.zeros(0, dtype=np.int64)
    a = assoc.fuzzy_association(cv, cf, body["vertices"], body["faces"], empty, empty, n_f=3)
    _check_rows(a, len(cv), len(body["vertices"]), 3)
    assert not a.reached.any()


# --- the seam of §4.1 -------------------------------------------------------------------------


def _skin_with_association(body: dict, cloth: np.ndarray, a: assoc.Association) -> np.ndarray:
    """Repose clothing by the blend of its associated body vertices' LBS transforms (Eq. 3)."""
    blended = np.einsum("kf,kfij->kij", a.weights, body["G"][a.indices])
    return _apply(blended, cloth)


def _worst_stretch(body: dict, s: dict, a: assoc.Association) -> float:
    edges = geodesic.unique_edges(s["faces"])
    rest = np.linalg.norm(s["vertices"][edges[:, 0]] - s["vertices"][edges[:, 1]], axis=1)
    posed = _skin_with_association(body, s["vertices"], a)
    stretched = np.linalg.norm(posed[edges[:, 0]] - posed[edges[:, 1]], axis=1)
    return float((stretched / rest).max())


def test_more_than_one_fuzzy_vertex_removes_the_skirt_seam(body: dict, skirt_pairs: dict) -> None:
    """Legs spread 25° each way: with n_f = 1 neighbouring skirt vertices follow different thighs
    and an edge tears open (paper §4.1); n_f = 4 and 8 blend both legs across the middle."""
    s = skirt_pairs
    worst = {n_f: _worst_stretch(body, s, _skirt_association(body, s, n_f)) for n_f in (1, 4, 8)}
    assert worst[1] > 10.0  # a seam: an edge ten times its rest length
    assert worst[4] < 0.4 * worst[1]
    assert worst[8] <= worst[4] * 1.05
    # copying the nearest reached vertex instead of blending keeps the seam at the hem
    nearest = _worst_stretch(body, s, _skirt_association(body, s, 4, fill_unreached="nearest"))
    assert nearest > 1.5 * worst[4]


# --- geodesic distances -----------------------------------------------------------------------


def test_graph_distances_bound_the_geodesic_and_diagonals_tighten_them() -> None:
    verts, faces = _grid(0.1, 0.01)  # flat: the geodesic distance is the Euclidean one
    centre = np.array([len(verts) // 2])
    exact = np.linalg.norm(verts - verts[centre], axis=1)
    errors = {}
    for unfold in (False, True):
        graph = geodesic.surface_graph(verts, faces, unfold_diagonals=unfold)
        rows, cols, dist = geodesic.limited_distances(graph, centre, 0.04)
        assert np.all(dist <= 0.04 + 1e-12) and np.all(rows == 0)
        assert np.all(dist >= exact[cols] - 1e-12)  # never shorter than the surface allows
        off = exact[cols] > 0
        errors[unfold] = float((dist[off] / exact[cols][off] - 1).max())
        inside = np.flatnonzero(exact <= 0.04 / (1 + errors[unfold]) - 1e-9)
        assert np.isin(inside, cols).all()  # everything certainly in the ball is returned
    assert errors[True] < 0.6 * errors[False]
    assert errors[True] < 0.1


def _sorted_triplets(triplets: tuple) -> tuple:
    rows, cols, dist = triplets
    order = np.lexsort((cols, rows))
    return rows[order], cols[order], dist[order]


def test_limited_distances_in_blocks_and_local_subgraphs_match_one_call(
    body: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    verts, faces = body["vertices"], body["faces"]
    graph = geodesic.surface_graph(verts, faces)
    sources = np.random.default_rng(0).integers(0, len(verts), size=600)
    sources[:2] = sources[2]  # repeats allowed
    limit = 0.08
    whole = _sorted_triplets(geodesic.limited_distances(graph, sources, limit))
    local = _sorted_triplets(geodesic.limited_distances(graph, sources, limit, vertices=verts))
    monkeypatch.setattr(geodesic, "DIJKSTRA_BLOCK_ENTRIES", 7 * len(verts))
    blocked = _sorted_triplets(geodesic.limited_distances(graph, sources, limit, vertices=verts))
    assert len(whole[0]) > 5 * len(sources)
    for result in (local, blocked):
        assert_array_equal(result[0], whole[0])
        assert_array_equal(result[1], whole[1])
        assert_allclose(result[2], whole[2], rtol=1e-12)  # same paths, maybe summed differently


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "change"),
    [
        ("cloth_vertices", {"cloth_vertices": np.zeros((4, 2))}),
        ("body_vertices", {"body_vertices": np.full((25, 3), np.nan)}),
        ("cloth_faces", {"cloth_faces": np.array([[0, 1, 99]])}),
        ("body_faces", {"body_faces": np.zeros((2, 3))}),
        ("n_f", {"n_f": 0}),
        ("n_f", {"n_f": 26}),
        ("n_f", {"n_f": 2.5}),
        ("sigma", {"sigma": -1.0}),
        ("radius", {"radius": float("inf")}),
        ("sparse_body", {"sparse_body": np.array([0, 1])}),
        ("sparse_clothing", {"sparse_clothing": np.array([10_000])}),
        ("fill_unreached", {"fill_unreached": "bogus"}),
    ],
)
def test_invalid_inputs_name_the_field(field: str, change: dict) -> None:
    body_v, body_f = _grid(0.04, 0.01)
    cloth_v, cloth_f = _grid(0.04, 0.01, z=0.01)
    kwargs: dict[str, Any] = {
        "cloth_vertices": cloth_v,
        "cloth_faces": cloth_f,
        "body_vertices": body_v,
        "body_faces": body_f,
        "sparse_clothing": np.array([0]),
        "sparse_body": np.array([0]),
    }
    kwargs.update(change)
    with pytest.raises(ValidationError) as info:
        assoc.fuzzy_association(**kwargs)
    assert info.value.field == field


def test_sparse_association_validates_normals_and_distance() -> None:
    body_v, body_f = _grid(0.04, 0.01)
    cloth_v, cloth_f = _grid(0.04, 0.01, z=0.01)
    with pytest.raises(ValidationError) as info:
        assoc.sparse_association(cloth_v, cloth_f, body_v, body_f, body_normals=np.ones((3, 3)))
    assert info.value.field == "body_normals"
    with pytest.raises(ValidationError) as info:
        assoc.sparse_association(cloth_v, cloth_f, body_v, body_f, max_distance=0)
    assert info.value.field == "max_distance"
