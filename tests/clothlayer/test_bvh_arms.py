"""Retargeted arms kept out of the trunk: corrected where inside, untouched where clear, smooth."""

from __future__ import annotations

import numpy as np

from clothlayer.body.skinning import skin
from clothlayer.bvh import ARM_CLEARANCE_M, clear_arms, parse_bvh, retarget
from clothlayer.motion import walk
from clothlayer.typed import FloatArray
from tests.clothlayer.test_bvh import make_bvh

FPS = 30.0


def _forearm_depth(body, pose: FloatArray) -> FloatArray:  # type: ignore[no-untyped-def]
    """Deepest forearm or hand vertex (every one, not the correction's sample) inside the rest
    of the posed body, per frame, metres: measured independently of :func:`clear_arms` (the
    body skinned again from the returned pose, warp's winding-number inside test)."""
    import warp as wp

    from clothlayer.simulation import _depth_kernel

    names = body.joint_names
    dominant = body.dominant_joints()
    arm = np.array([n.startswith(("clavicle", "shoulder", "upperarm", "lowerarm", "wrist",
                                  "finger", "metacarpal")) for n in names])[dominant]
    fore = np.flatnonzero(np.array([n.startswith(("lowerarm", "wrist", "finger",
                                                  "metacarpal")) for n in names])[dominant])
    faces = body.faces[~arm[body.faces].any(axis=1)]
    frames = skin(body.skinning_weights, body.joint_transforms({}, pose, np.zeros((len(pose), 3))),
                  body.rest_vertices({})).astype(np.float32)
    mesh = wp.Mesh(points=wp.array(frames[0], dtype=wp.vec3, device="cpu"),
                   indices=wp.array(faces.ravel().astype(np.int32), dtype=wp.int32, device="cpu"))
    depth = wp.zeros(fore.size, dtype=float, device="cpu")
    out = np.zeros(len(frames))
    for t, frame in enumerate(frames):
        mesh.points.assign(frame)
        mesh.refit()
        wp.launch(_depth_kernel(), dim=fore.size, device="cpu",
                  inputs=[mesh.id, wp.array(frame[fore], dtype=wp.vec3, device="cpu"), 0.5, depth])
        out[t] = depth.numpy().max()
    return out


def _arm_into_hip(body, n_frames: int = 60) -> FloatArray:  # type: ignore[no-untyped-def]
    """The left arm swung smoothly from clear of the body into the hip (1.2 rad about the
    upper arm's Y axis puts the hand 70-80 mm inside) and back out."""
    pose = np.zeros((n_frames, body.n_joints, 3))
    s = np.sin(np.pi * np.arange(n_frames) / (n_frames - 1)) ** 2
    pose[:, body.joint_names.index("upperarm01.L"), 1] = 0.2 + 1.0 * s
    return pose


def test_an_arm_inside_the_hip_is_turned_out(small_body) -> None:  # type: ignore[no-untyped-def]
    pose = _arm_into_hip(small_body)
    before = _forearm_depth(small_body, pose)
    assert before.max() > 0.05  # the clip really goes 5 cm into the hip
    fixed = clear_arms(small_body, pose, fps=FPS)
    after = _forearm_depth(small_body, fixed.pose)
    assert after.max() < 0.5e-3, after.max()  # out, with every vertex, not only the sample
    # only the left upper arm's own rotation changed: the elbow and hand keep theirs
    changed = np.flatnonzero(np.abs(fixed.pose - pose).max(axis=(0, 2)) > 0)
    assert changed.tolist() == [small_body.joint_names.index("upperarm01.L")]
    # the smallest turn: well under the 60-80 degrees that would swing the arm away
    assert np.degrees(fixed.angle.max()) < 35.0


def test_the_full_body_is_cleared_on_the_small_topology(small_body) -> None:  # type: ignore[no-untyped-def]
    """A larger Anny topology gets the small one's correction (one skeleton and shape space:
    the same pose parameters), and its own forearms and hands, every vertex, end outside."""
    from clothlayer.body import load_body_model

    full = load_body_model("anny:anny")
    pose = _arm_into_hip(full, 30)
    assert _forearm_depth(full, pose).max() > 0.05
    fixed = clear_arms(full, pose, fps=FPS)
    np.testing.assert_array_equal(fixed.pose, clear_arms(small_body, pose, fps=FPS).pose)
    assert _forearm_depth(full, fixed.pose).max() < 0.5e-3


def test_frames_where_the_arm_clears_are_untouched(small_body) -> None:  # type: ignore[no-untyped-def]
    pose = _arm_into_hip(small_body)
    fixed = clear_arms(small_body, pose, fps=FPS)
    clear = fixed.angle[:, 0] == 0
    assert 10 < clear.sum() < len(pose) - 10  # both kinds of frame are in the clip
    assert np.array_equal(fixed.pose[clear], pose[clear])
    # clear means more than the clearance away: the first frames are
    assert clear[:5].all() and clear[-5:].all()
    walk_pose, _ = walk(small_body.joint_names, 60, FPS)
    assert np.array_equal(clear_arms(small_body, walk_pose, fps=FPS).pose, walk_pose)


def test_the_correction_is_smooth_in_time(small_body) -> None:  # type: ignore[no-untyped-def]
    pose = _arm_into_hip(small_body, 90)
    fixed = clear_arms(small_body, pose, fps=FPS)
    angle = fixed.angle[:, 0]
    assert angle.max() > np.radians(10)
    # no pop: a correction switched on or off between two frames would make its second
    # difference as large as the correction itself; the swing that drives it has 2.2e-3 rad
    jerk = np.abs(np.diff(angle, 2)).max()
    assert jerk < 0.05 * angle.max(), (jerk, angle.max())
    upper = fixed.pose[:, small_body.joint_names.index("upperarm01.L")]
    assert np.abs(np.diff(upper, 2, axis=0)).max() < 0.05


def test_retarget_keeps_the_arms_clear_and_leaves_clear_arms_alone(small_body) -> None:  # type: ignore[no-untyped-def]
    clip = parse_bvh(make_bvh(n_frames=40).encode())
    raw = retarget(clip, small_body, keep_arms_clear=False)
    cleared = retarget(clip, small_body)
    expected = clear_arms(small_body, raw.pose, fps=clip.fps)
    assert np.array_equal(cleared.pose, expected.pose)
    assert np.array_equal(cleared.translation, raw.translation)
    assert ARM_CLEARANCE_M > 0.0
