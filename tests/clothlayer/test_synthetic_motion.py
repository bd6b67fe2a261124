"""Generated sequences under an explicit motion (BVH-driven), not only the procedural walk."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from clothlayer.bvh import read_bvh
from clothlayer.errors import ValidationError
from clothlayer.motion import WalkParameters, walk
from clothlayer.synthetic import generate_sequence, make_garment
from tests.clothlayer.test_bvh import make_bvh


def _garment_to_body_mm(clothing: np.ndarray, body: np.ndarray) -> np.ndarray:
    """Per frame, the mean distance of garment vertices to the nearest body vertex (mm)."""
    return np.array([cKDTree(b).query(c)[0].mean() * 1000 for c, b in zip(clothing, body,
                                                                          strict=True)])


@pytest.mark.parametrize("garment", ["shirt", "skirt"])
def test_bvh_motion_drives_the_garment(small_body, garment: str) -> None:  # type: ignore[no-untyped-def]
    motion = read_bvh(make_bvh(n_frames=48, fps=60.0).encode(), body=small_body)
    pose, trans = motion.pose[::4], motion.translation[::4]  # 12 frames at 15 fps
    binding = make_garment(small_body, garment)
    gen = generate_sequence(small_body, binding, name="bvh", fps=15.0, pose=pose,
                            translation=trans)
    seq = gen.sequence
    assert gen.motion is None
    assert seq.clothing.n_frames == 12 and seq.clothing.vertices.shape[1] == binding.n_vertices
    assert seq.body.pose is not None and seq.body.translation is not None
    np.testing.assert_array_equal(seq.body.pose, pose)
    np.testing.assert_array_equal(seq.body.translation, trans)
    body_v = small_body.posed_vertices({}, pose, trans)
    # the body really moves (walks forward, legs swing) ...
    assert np.linalg.norm(body_v[-1] - body_v[0], axis=-1).mean() > 0.05
    # ... and the garment stays on it: as close to the body on every frame as in the first
    near = _garment_to_body_mm(seq.clothing.vertices, body_v)
    assert near.max() < near[0] + 15.0, near
    shift = seq.clothing.vertices.mean(1) - seq.clothing.vertices[0].mean(0)
    body_shift = trans - trans[0]
    np.testing.assert_allclose(shift[:, :2], body_shift[:, :2], atol=0.03)
    # the motion-dependent dynamics apply to any pose: the skirt's free hem trails the walk
    # (this BVH has no spine bend, so the shirt's wrinkles stay flat)
    plain = generate_sequence(small_body, binding, name="bvh", fps=15.0, pose=pose,
                              translation=trans, dynamic=False).sequence
    moved = np.linalg.norm(seq.clothing.vertices - plain.clothing.vertices, axis=-1)
    assert np.isfinite(moved).all()
    if garment == "skirt":
        assert moved.max() > 0.005, moved.max()


def test_explicit_arrays_reproduce_the_walk(small_body) -> None:  # type: ignore[no-untyped-def]
    binding = make_garment(small_body, "skirt")
    motion = WalkParameters(speed=1.2, turn_rate=0.2)
    by_walk = generate_sequence(small_body, binding, name="w", n_frames=10, motion=motion)
    pose, trans = walk(small_body.joint_names, 10, 30.0, motion)
    by_arrays = generate_sequence(small_body, binding, name="w", pose=pose, translation=trans,
                                  n_frames=10)
    assert by_walk.motion == motion
    np.testing.assert_array_equal(by_arrays.sequence.clothing.vertices,
                                  by_walk.sequence.clothing.vertices)


def test_explicit_motion_is_validated(small_body) -> None:  # type: ignore[no-untyped-def]
    binding = make_garment(small_body, "shirt")
    pose, trans = walk(small_body.joint_names, 5, 30.0, WalkParameters())
    with pytest.raises(ValidationError, match="not both"):
        generate_sequence(small_body, binding, name="x", pose=pose, translation=trans,
                          motion=WalkParameters())
    with pytest.raises(ValidationError, match="go together"):
        generate_sequence(small_body, binding, name="x", pose=pose)
    with pytest.raises(ValidationError, match="differs"):
        generate_sequence(small_body, binding, name="x", pose=pose, translation=trans,
                          n_frames=6)
    with pytest.raises(ValidationError, match="pose must have shape"):
        generate_sequence(small_body, binding, name="x", pose=pose[:, :10],
                          translation=trans)
    with pytest.raises(ValidationError, match="translation must have shape"):
        generate_sequence(small_body, binding, name="x", pose=pose, translation=trans[:4])
    with pytest.raises(ValidationError, match="n_frames is required"):
        generate_sequence(small_body, binding, name="x")
