"""Synthesis poses in float32 (clothlayer.synthesis.posing); its sequences must equal the
float64 reference (PCA decode, ``OffsetLayer.repose`` and ``skin``, all float64) within 0.1 mm,
including far from the origin, where float32's spacing is largest."""

from __future__ import annotations

import numpy as np
import pytest

from clothlayer.body import load_body_model
from clothlayer.body.skinning import skin
from clothlayer.model import ClothingModel
from clothlayer.motion import WalkParameters, walk
from clothlayer.simulation import unique_edges
from clothlayer.synthesis import posing, synthesize
from clothlayer.synthesis.collision import BodySurface, push_out

#: The issue's budget: synthesized sequences equal the float64 reference within 0.1 mm.
BUDGET_M = 1.0e-4
SHAPE = {"gender": 0.2, "weight": 0.8}


@pytest.fixture(scope="module")
def motion(walk_model: ClothingModel) -> tuple[np.ndarray, np.ndarray]:
    """A 120-frame walk that starts 60 m from the origin."""
    body = load_body_model(walk_model.body_model)
    pose, translation = walk(body.joint_names, 120, 30.0, WalkParameters(speed=1.4))
    return pose, translation + np.array([60.0, -35.0, 0.0])


def _reference(model: ClothingModel, coefficients: np.ndarray, pose: np.ndarray,
               translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    body = load_body_model(model.body_model)
    transforms = body.joint_transforms(SHAPE, pose, translation)
    rest = body.rest_vertices(SHAPE)
    offsets = model.pca.inverse_transform(coefficients).reshape(len(pose), model.n_vertices, 3)
    clothing = model.offset_layer().repose(offsets, transforms, rest,
                                           cloth_weights=model.cloth_weights())
    return clothing, skin(body.skinning_weights, transforms, rest)


def test_synthesis_equals_the_float64_reference_within_a_tenth_of_a_mm(
    walk_model: ClothingModel, motion: tuple[np.ndarray, np.ndarray]
) -> None:
    pose, translation = motion
    result = synthesize(walk_model, pose=pose, translation=translation, shape=SHAPE,
                        include_body=True, resolve_collisions=False)
    assert result.coefficients is not None and result.body is not None
    clothing, body = _reference(walk_model, result.coefficients, pose, translation)
    assert np.abs(result.clothing.vertices - clothing).max() < BUDGET_M
    assert np.abs(result.body.vertices - body).max() < BUDGET_M
    # not equal by accident of a motion that stands still: the garment moves metres
    assert np.linalg.norm(clothing[-1].mean(axis=0) - clothing[0].mean(axis=0)) > 1.0


def test_resolved_synthesis_equals_the_float64_reference_pushed_out(
    walk_model: ClothingModel, motion: tuple[np.ndarray, np.ndarray]
) -> None:
    pose, translation = motion
    result = synthesize(walk_model, pose=pose, translation=translation, shape=SHAPE)
    assert result.coefficients is not None
    clothing, body = _reference(walk_model, result.coefficients, pose, translation)
    surface = BodySurface(body, load_body_model(walk_model.body_model).faces)
    pushed, _ = push_out(clothing, walk_model.faces, surface,
                         query=surface.query(clothing, edges=unique_edges(walk_model.faces)))
    assert np.abs(result.clothing.vertices - pushed).max() < BUDGET_M


def test_posing_equals_skin_for_fixed_and_displaced_points() -> None:
    """Both of posing's products (dense for few joints, sparse for the body's many) and the
    rotated displacements against the float64 ``skin``."""
    body = load_body_model("anny:notoes_collapse10pc")
    rng = np.random.default_rng(3)
    pose = rng.normal(scale=0.3, size=(7, body.n_joints, 3))
    translation = rng.normal(scale=20.0, size=(7, 3))
    transforms = body.joint_transforms({}, pose, translation)
    rest = body.rest_vertices({})
    weights = body.skinning_weights
    few = weights[:, :3].tocsr()  # a few joints: the dense product
    few.data[:] = 1.0
    few = (few.multiply(1.0 / np.maximum(few.sum(axis=1), 1.0))).tocsr()
    keep = np.asarray(few.sum(axis=1)).ravel() > 0
    for w, points in ((weights, rest), (few[keep], rest[keep])):
        d = rng.normal(scale=0.05, size=(7, len(points), 3))
        posed, carried = posing.repose(w, transforms, points, d)
        assert np.abs(carried - skin(w, transforms, points)).max() < 1e-6
        assert np.abs(posed - skin(w, transforms, points[None] + d)).max() < 1e-6


def test_the_quality_kernels_equal_the_numpy_measures() -> None:
    """Edge lengths, stretch, jitter and speed of clothlayer.synthesis.kernels against the numpy
    forms they replace in synthesis, to float64 rounding."""
    from clothlayer.envelope import max_vertex_speed
    from clothlayer.metrics import temporal_jitter_mm
    from clothlayer.simulation import edge_lengths, stretch_stats
    from clothlayer.synthesis import kernels

    rng = np.random.default_rng(5)
    faces = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [4, 5, 0]])
    edges = unique_edges(faces)
    v = rng.normal(size=(9, 6, 3)) + 40.0
    rest = rng.uniform(0.5, 2.0, size=len(edges))
    np.testing.assert_allclose(kernels.edge_lengths(v, edges), edge_lengths(v, edges),
                               rtol=1e-12)
    np.testing.assert_allclose(kernels.stretch_stats(v, edges, rest),
                               stretch_stats(v, edges, rest), rtol=1e-12)
    assert kernels.temporal_jitter_mm(v) == pytest.approx(temporal_jitter_mm(v), rel=1e-12)
    assert kernels.max_vertex_speed(v, 24.0) == pytest.approx(max_vertex_speed(v, 24.0),
                                                              rel=1e-12)
    assert kernels.temporal_jitter_mm(v[:2]) == 0.0 and kernels.max_vertex_speed(v[:1], 24.0) == 0


def test_same_side_parts_are_the_components_of_the_edges_that_cannot_cross() -> None:
    """The union-find parts against scipy's connected components of the same graph."""
    from scipy import sparse
    from scipy.sparse import csgraph

    from clothlayer.synthesis import kernels

    rng = np.random.default_rng(11)
    n_side = 12
    grid = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = (grid[:-1, :-1].ravel(), grid[1:, :-1].ravel(), grid[:-1, 1:].ravel(),
                  grid[1:, 1:].ravel())
    edges = unique_edges(np.r_[np.c_[a, b, c], np.c_[b, d, c]])
    v = rng.normal(scale=0.3, size=(3, n_side * n_side, 3))
    bound = rng.uniform(0.0, 0.6, size=(3, n_side * n_side))
    part = kernels.same_side_parts(v, bound, edges, 1e-5)
    t, n = bound.shape
    length = np.linalg.norm(v[:, edges[:, 0]] - v[:, edges[:, 1]], axis=-1)
    frame, edge = np.nonzero(bound[:, edges[:, 0]] + bound[:, edges[:, 1]] > length + 1e-5)
    graph = sparse.coo_matrix((np.ones(len(edge)), (frame * n + edges[edge, 0],
                                                    frame * n + edges[edge, 1])),
                              shape=(t * n, t * n))
    n_parts, labels = csgraph.connected_components(graph, directed=False)
    assert 1 < n_parts < t * n  # neither everything joined nor nothing
    _, first = np.unique(labels, return_index=True)
    np.testing.assert_array_equal(part, first[labels])  # same parts, labelled by first vertex


def test_posed_error_sum_equals_the_reposed_garment_against_the_truth() -> None:
    """Training's fused error (no reposed copy) against ``skin`` and the norms it replaces."""
    from clothlayer.synthesis import kernels

    body = load_body_model("anny:notoes_collapse10pc")
    rng = np.random.default_rng(0)
    pose = rng.normal(scale=0.3, size=(6, body.n_joints, 3))
    transforms = body.joint_transforms({}, pose, rng.normal(scale=5.0, size=(6, 3)))
    rest = body.rest_vertices({})
    d = rng.normal(scale=0.01, size=(3, len(rest), 3))
    frames = np.array([1, 4, 5])
    truth = skin(body.skinning_weights, transforms, rest)
    truth += rng.normal(scale=0.003, size=truth.shape)
    ref = np.linalg.norm(skin(body.skinning_weights, transforms[frames], rest[None] + d)
                         - truth[frames], axis=-1).sum()
    got = kernels.posed_error_sum(body.skinning_weights, transforms, rest, d, truth, frames)
    assert got == pytest.approx(ref, rel=1e-12)


def test_float32_kinematics_equal_the_float64_far_from_the_origin() -> None:
    """Synthesis's forward kinematics (float32 without the root translation, which is added in
    float64) against Anny's float64 ones, on a random pose 60 m from the origin."""
    body = load_body_model("anny:notoes_collapse10pc")
    rng = np.random.default_rng(7)
    pose = rng.normal(scale=0.4, size=(5, body.n_joints, 3))
    translation = rng.normal(scale=1.0, size=(5, 3)) + np.array([60.0, -35.0, 1.0])
    reference = body.joint_transforms(SHAPE, pose, translation)
    fast = body.joint_transforms(SHAPE, pose, translation, float32=True)
    assert fast.dtype == np.float64 and fast.shape == reference.shape
    assert np.abs(fast[..., :3, :3] - reference[..., :3, :3]).max() < 1e-5
    assert np.abs(fast[..., :3, 3] - reference[..., :3, 3]).max() < 1e-5  # metres
    np.testing.assert_array_equal(fast[..., 3, :], reference[..., 3, :])


def test_a_surface_from_local_vertices_answers_like_one_from_float64_vertices() -> None:
    """``BodySurface.from_local`` (the body about its root, float32, as synthesis poses it)
    against ``BodySurface`` of the same body in float64, on points around it."""
    body = load_body_model("anny:notoes_collapse10pc")
    pose, translation = walk(body.joint_names, 4, 30.0, WalkParameters(speed=1.4))
    translation = translation + np.array([60.0, -35.0, 0.0])
    transforms = body.joint_transforms({}, pose, translation)
    rest = body.rest_vertices({})
    local, origin = posing.pose_rest_local(body.skinning_weights, transforms, rest)
    vertices = posing.pose_rest(body.skinning_weights, transforms, rest)
    rng = np.random.default_rng(2)
    points = vertices[:, ::7] + rng.normal(scale=0.02, size=vertices[:, ::7].shape)
    a = BodySurface.from_local(local, origin, body.faces).query(points)
    b = BodySurface(vertices, body.faces).query(points)
    assert (a.signed_distance < 0).any() and (a.signed_distance > 0).any()
    np.testing.assert_array_equal(a.signed_distance < 0, b.signed_distance < 0)
    assert np.abs(a.signed_distance - b.signed_distance).max() < 1e-5
    # the closest point itself can move along the surface where two faces are nearly as
    # close (0.02 mm seen): within the budget everywhere, at rounding almost everywhere
    gap = np.abs(a.nearest - b.nearest).max(axis=-1)
    assert gap.max() < BUDGET_M and np.median(gap) < 1e-6
