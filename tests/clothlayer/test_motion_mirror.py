"""Left-right mirroring of a motion: an involution that reflects every joint's position."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from clothlayer.bvh import read_bvh
from clothlayer.motion import mirror, mirror_joint_order

from .test_bvh import _joint_heads, make_bvh

_REFLECT = np.array([-1.0, 1.0, 1.0])


def test_mirror_twice_is_the_identity(small_body) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(2)
    pose = rng.normal(scale=0.8, size=(5, small_body.n_joints, 3))
    translation = rng.normal(size=(5, 3))
    once = mirror(small_body.joint_names, pose, translation)
    assert np.abs(once[0] - pose).max() > 0.1  # it does change the motion
    back = mirror(small_body.joint_names, *once)
    assert_allclose(back[0], pose, atol=1e-12)
    assert_allclose(back[1], translation, atol=1e-12)
    order = mirror_joint_order(small_body.joint_names)
    names = small_body.joint_names
    assert names[order[names.index("upperarm01.L")]] == "upperarm01.R"
    assert order[names.index("spine03")] == names.index("spine03")


def test_mirrored_joints_are_the_reflected_joints(small_body) -> None:  # type: ignore[no-untyped-def]
    motion = read_bvh(make_bvh(30).encode(), body=small_body)
    flipped = type(motion)(*mirror(small_body.joint_names, motion.pose, motion.translation),
                           motion.fps)
    heads = _joint_heads(small_body, motion)
    mirrored = _joint_heads(small_body, flipped)
    order = mirror_joint_order(small_body.joint_names)
    reflected = heads[:, order] * _REFLECT
    # Anny's own rest skeleton is symmetric to this (its joints, not its mesh: 1.2 mm)
    rest = _joint_heads(small_body, type(motion)(np.zeros((1, small_body.n_joints, 3)),
                                                 np.zeros((1, 3)), 30.0))[0]
    asymmetry = np.abs(rest[order] * _REFLECT - rest).max()
    assert asymmetry < 2e-3
    err = np.abs(mirrored - reflected).max()
    assert err <= asymmetry + 1e-4, (err, asymmetry)
    # the walk itself moved: the test would see a wrong reflection
    assert np.abs(heads[:, order] - heads).max() > 0.1
