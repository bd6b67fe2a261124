"""The Anny body model and skinning: unpose/repose round trips against anny's own output."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from clothlayer.body import skinning
from clothlayer.errors import ValidationError


def _random_pose(body, n_frames: int, seed: int, scale: float = 0.4):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    pose = rng.normal(scale=scale, size=(n_frames, body.n_joints, 3))
    translation = rng.normal(scale=0.3, size=(n_frames, 3))
    return pose, translation


def test_posed_vertices_match_anny(small_body) -> None:  # type: ignore[no-untyped-def]
    import torch

    pose, translation = _random_pose(small_body, 3, seed=1)
    shape = {"height": 0.8, "weight": 0.3}
    ours = small_body.posed_vertices(shape, pose, translation)
    m = small_body.torch_model()
    with torch.no_grad():
        ref = m(pose_parameters=small_body.pose_matrices(pose, translation),
                phenotype_kwargs=shape)["vertices"].numpy()
    assert_allclose(ours, ref, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unpose_then_repose_returns_every_vertex(small_body, seed: int) -> None:  # type: ignore[no-untyped-def]
    pose, translation = _random_pose(small_body, 5, seed=seed, scale=0.6)
    shape = {"muscle": 0.9}
    transforms = small_body.joint_transforms(shape, pose, translation)
    posed = small_body.posed_vertices(shape, pose, translation)
    unposed = skinning.unskin(small_body.skinning_weights, transforms, posed)
    assert_allclose(unposed, np.broadcast_to(small_body.rest_vertices(shape), unposed.shape),
                    atol=1e-5)
    reposed = skinning.skin(small_body.skinning_weights, transforms, unposed)
    assert np.abs(reposed - posed).max() < 1e-5


def test_blended_transforms_of_an_association_equal_transferred_weights(small_body) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    pose, translation = _random_pose(small_body, 2, seed=4)
    transforms = small_body.joint_transforms({}, pose, translation)
    g_body = skinning.blend_transforms(small_body.skinning_weights, transforms)
    indices = rng.integers(0, small_body.n_vertices, size=(50, 4))
    weights = rng.random((50, 4))
    weights /= weights.sum(1, keepdims=True)
    direct = np.einsum("nk,tnkij->tnij", weights, g_body[:, indices])
    transferred = skinning.blend_transforms(
        skinning.transfer_weights(small_body.skinning_weights, indices, weights), transforms)
    assert_allclose(transferred, direct, atol=1e-12)


def test_bad_shape_and_pose_are_refused(small_body) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValidationError, match="shape.height"):
        small_body.rest_vertices({"height": 1.5})
    with pytest.raises(ValidationError, match="unknown body shape parameter"):
        small_body.rest_vertices({"bmi": 0.5})
    with pytest.raises(ValidationError, match="pose must have shape"):
        small_body.joint_transforms({}, np.zeros((2, 3, 3)), np.zeros((2, 3)))


def test_dominant_joints_name_the_body_part_of_each_vertex(small_body) -> None:  # type: ignore[no-untyped-def]
    dominant = small_body.dominant_joints()
    assert dominant.shape == (small_body.n_vertices,) and dominant.dtype == np.int64
    w = small_body.skinning_weights.toarray()
    assert np.array_equal(w[np.arange(len(w)), dominant], w.max(axis=1))
    # at rest the body faces -y with its left arm at +x: the outermost vertex on each side
    # is a left and a right hand's, the lowest a foot's, the highest the head's
    rest = small_body.posed_vertices({}, *small_body.zero_pose(1))[0]
    names = [small_body.joint_names[j] for j in dominant]
    assert names[int(rest[:, 0].argmax())].endswith(".L")
    assert names[int(rest[:, 0].argmin())].endswith(".R")
    assert names[int(rest[:, 2].argmin())].startswith(("foot", "toe"))
    assert names[int(rest[:, 2].argmax())].startswith("head")


def test_posed_body_mesh_poses_a_pose_and_keeps_stored_vertices(small_body) -> None:  # type: ignore[no-untyped-def]
    """The dashboard's body preview: a pose is posed with the body model's triangles, stored
    vertices are kept as they are, and vertices of another topology are refused by name."""
    from clothlayer.body import posed_body_mesh
    from clothlayer.sequence import BodySequence

    pose, translation = _random_pose(small_body, 3, seed=2)
    shape = {"height": 0.7}
    posed = BodySequence(shape=shape, pose=pose, translation=translation, model=small_body.name)
    mesh = posed_body_mesh(posed, 24.0)
    assert_allclose(mesh.vertices, small_body.posed_vertices(shape, pose, translation))
    np.testing.assert_array_equal(mesh.faces, small_body.faces)
    assert mesh.fps == 24.0
    stored = BodySequence(shape={}, pose=None, translation=None, vertices=mesh.vertices + 1.0,
                          model=small_body.name)
    assert_allclose(posed_body_mesh(stored, 24.0).vertices, mesh.vertices + 1.0)
    wrong = BodySequence(shape={}, pose=None, translation=None,
                         vertices=mesh.vertices[:, :10], model=small_body.name)
    with pytest.raises(ValidationError, match="10 vertices"):
        posed_body_mesh(wrong, 24.0)
