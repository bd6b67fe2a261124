"""BVH import: parsing, retargeting onto Anny, no joint flips, clear errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from clothlayer.bvh import Y_UP_TO_Z_UP, motion_from_arrays, parse_bvh, read_bvh
from clothlayer.errors import FormatError, ValidationError

#: A CMU-named skeleton (Y-up, facing +Z, metres): name, parent, offset, channel order.
_JOINTS = [
    ("Hips", None, (0.0, 0.0, 0.0), "ZYX"),
    ("LeftHip", "Hips", (0.09, -0.06, 0.0), "ZYX"),
    ("LeftKnee", "LeftHip", (0.0, -0.42, 0.0), "ZYX"),
    ("LeftAnkle", "LeftKnee", (0.0, -0.40, 0.0), "ZYX"),
    ("RightHip", "Hips", (-0.09, -0.06, 0.0), "ZYX"),
    ("RightKnee", "RightHip", (0.0, -0.42, 0.0), "ZYX"),
    ("RightAnkle", "RightKnee", (0.0, -0.40, 0.0), "ZYX"),
    ("lowerback", "Hips", (0.0, 0.0, 0.0), "ZYX"),
    ("Chest", "lowerback", (0.0, 0.2, 0.0), "ZYX"),
    ("Neck", "Chest", (0.0, 0.3, 0.0), "ZYX"),
    ("Head", "Neck", (0.0, 0.1, 0.0), "ZYX"),
    ("LeftShoulder", "Chest", (0.18, 0.25, 0.0), "ZXY"),
    ("LeftElbow", "LeftShoulder", (0.0, -0.28, 0.0), "ZXY"),
    ("RightShoulder", "Chest", (-0.18, 0.25, 0.0), "ZXY"),
    ("RightElbow", "RightShoulder", (0.0, -0.28, 0.0), "ZXY"),
]
_ENDS = {"LeftAnkle": (0.0, -0.05, 0.14), "RightAnkle": (0.0, -0.05, 0.14),
         "Head": (0.0, 0.2, 0.0), "LeftElbow": (0.0, -0.25, 0.0),
         "RightElbow": (0.0, -0.25, 0.0)}


def _walk_rotations(n_frames: int, fps: float) -> dict[str, Rotation]:
    """A walk as local rotations (about X = the sagittal axis of a Y-up, +Z-facing actor)."""
    w = 2 * np.pi * 0.9 * np.arange(n_frames) / fps
    x = {name: np.zeros(n_frames) for name, *_ in _JOINTS}
    x["LeftHip"] = -0.45 * np.sin(w)  # negative X swings the leg forward (+Z)
    x["RightHip"] = 0.45 * np.sin(w)
    x["LeftKnee"] = 0.7 * np.clip(np.sin(w + np.pi / 2), 0, None)
    x["RightKnee"] = 0.7 * np.clip(np.sin(w - np.pi / 2), 0, None)
    x["LeftShoulder"] = 0.3 * np.sin(w)
    x["RightShoulder"] = -0.3 * np.sin(w)
    return {name: Rotation.from_rotvec(np.stack([x[name], 0 * w, 0 * w], 1))
            for name, *_ in _JOINTS}


def make_bvh(n_frames: int = 60, fps: float = 60.0, *, scale: float = 1.0,
             orders: dict[str, str] | None = None,
             rotations: dict[str, Rotation] | None = None) -> str:
    """Write a small walking BVH; ``scale`` = units per metre, ``orders`` overrides channels."""
    orders = orders or {}
    rotations = rotations or _walk_rotations(n_frames, fps)
    children: dict[str | None, list[int]] = {}
    for i, (_, parent, *_rest) in enumerate(_JOINTS):
        children.setdefault(parent, []).append(i)
    lines = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        name, parent, off, order = _JOINTS[i]
        order = orders.get(name, order)
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {' '.join(f'{v * scale:.6f}' for v in off)}")
        rot = " ".join(f"{a}rotation" for a in order)
        if parent is None:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}")
        else:
            lines.append(f"{pad}\tCHANNELS 3 {rot}")
        for c in children.get(name, []):
            emit(c, depth + 1)
        if name in _ENDS:
            lines.extend([f"{pad}\tEnd Site", pad + "\t{",
                      f"{pad}\t\tOFFSET {' '.join(f'{v * scale:.6f}' for v in _ENDS[name])}",
                      pad + "\t}"])
        lines.append(pad + "}")

    emit(0, 0)
    t = np.arange(n_frames) / fps
    root = np.stack([0.0 * t, 0.9 + 0.01 * np.sin(4 * np.pi * 0.9 * t), 1.0 * t], 1) * scale
    cols = [root]
    for name, _parent, _off, order in _JOINTS:
        order = orders.get(name, order)
        cols.append(rotations[name].as_euler(order, degrees=True))
    table = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {1 / fps:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in table]
    return "\n".join(lines) + "\n"


def _step_angles(pose: np.ndarray) -> np.ndarray:
    """Angle between consecutive frames' joint rotations, (T-1, J) radians."""
    mats = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(*pose.shape[:2], 3, 3)
    rel = np.einsum("tjab,tjac->tjbc", mats[:-1], mats[1:])
    return np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1))


def _joint_heads(body, motion) -> np.ndarray:  # type: ignore[no-untyped-def]
    import torch

    with torch.no_grad():
        out = body.torch_model()(pose_parameters=body.pose_matrices(motion.pose,
                                                                    motion.translation),
                                 phenotype_kwargs={})
    return out["bone_poses"][:, :, :3, 3].numpy()


def _feet_alternate(body, motion, forward: np.ndarray) -> int:  # type: ignore[no-untyped-def]
    """How often the leading foot changes along ``forward``."""
    heads = _joint_heads(body, motion)
    i = body.joint_names.index
    lead = (heads[:, i("foot.L")] - heads[:, i("foot.R")]) @ forward
    s = np.sign(lead[np.abs(lead) > 0.05])
    return int((s[1:] != s[:-1]).sum())


def test_parse_small_file() -> None:
    clip = parse_bvh(make_bvh(n_frames=12).encode())
    assert clip.skeleton.names[:3] == ["Hips", "LeftHip", "LeftKnee"]
    assert clip.frames.shape == (12, 6 + 3 * (len(_JOINTS) - 1))
    assert clip.fps == pytest.approx(60.0, rel=1e-6)
    assert_allclose(clip.skeleton.end_offsets[clip.skeleton.names.index("Head")], [0, 0.2, 0])
    rot, pos = clip.world_transforms()
    assert rot.shape == (12, len(_JOINTS), 3, 3) and pos.shape == (12, len(_JOINTS), 3)
    assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)


@pytest.mark.parametrize("order", ["XYZ", "YZX", "ZXY", "XZY"])
def test_channel_order_does_not_change_the_pose(order: str) -> None:
    rng = np.random.default_rng(3)
    rots = {name: Rotation.from_rotvec(rng.normal(scale=0.5, size=(5, 3)))
            for name, *_ in _JOINTS}
    ref = parse_bvh(make_bvh(5, rotations=rots).encode()).world_transforms()
    other = parse_bvh(make_bvh(5, rotations=rots, orders={n: order for n, *_ in _JOINTS})
                      .encode()).world_transforms()
    assert_allclose(other[0], ref[0], atol=1e-6)
    assert_allclose(other[1], ref[1], atol=1e-6)


def test_retarget_matches_bone_directions(small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=40)
    clip = parse_bvh(text.encode())
    # the retarget itself, before clear_arms turns a shoulder off it (test_bvh_arms.py)
    motion = read_bvh(text.encode(), body=small_body, keep_arms_clear=False)
    _, pos = clip.world_transforms()
    pos = pos @ Y_UP_TO_Z_UP.T
    heads = _joint_heads(small_body, motion)
    b, a = clip.skeleton.names.index, small_body.joint_names.index
    for start, end, bone, bone_end in [("LeftHip", "LeftKnee", "upperleg01.L", "lowerleg01.L"),
                                       ("RightKnee", "RightAnkle", "lowerleg01.R", "foot.R"),
                                       ("LeftShoulder", "LeftElbow", "upperarm01.L",
                                        "lowerarm01.L")]:
        u = pos[:, b(end)] - pos[:, b(start)]
        v = heads[:, a(bone_end)] - heads[:, a(bone)]
        cos = np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        assert cos.min() > np.cos(np.radians(1.0)), (bone, np.degrees(np.arccos(cos.min())))


def test_small_walk_drives_anny(small_body) -> None:  # type: ignore[no-untyped-def]
    motion = read_bvh(make_bvh(n_frames=120).encode(), body=small_body)
    assert motion.pose.shape == (120, small_body.n_joints, 3)
    assert motion.joint_map["LeftKnee"] == "lowerleg01.L"
    v = small_body.posed_vertices({}, motion.pose, motion.translation)
    assert np.isfinite(v).all()
    height = v[:, :, 2].max(1) - v[:, :, 2].min(1)
    assert 1.4 < height.min() and height.max() < 1.8
    # the actor walks along BVH +Z = Anny -Y (its facing): 2 m, scaled to Anny's legs
    assert -2.1 < motion.translation[-1, 1] < -1.5
    assert _feet_alternate(small_body, motion, np.array([0.0, -1.0, 0.0])) >= 2
    assert _step_angles(motion.pose).max() < 0.5


def test_units_scale_translation_not_pose(small_body) -> None:  # type: ignore[no-untyped-def]
    m = read_bvh(make_bvh(20).encode(), body=small_body)
    cm = read_bvh(make_bvh(20, scale=100.0).encode(), body=small_body, units="cm")
    assert_allclose(cm.pose, m.pose, atol=1e-5)
    assert_allclose(cm.translation, m.translation, atol=1e-5)


def test_motion_module_reexports_without_torch() -> None:
    code = ("import sys, clothlayer.motion as m; assert callable(m.read_bvh); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_pose_arrays_are_validated(small_body) -> None:  # type: ignore[no-untyped-def]
    pose, trans = small_body.zero_pose(4)
    motion = motion_from_arrays(pose, trans, fps=24, body=small_body)
    assert motion.n_frames == 4 and motion.fps == 24
    with pytest.raises(ValidationError, match="pose must have shape"):
        motion_from_arrays(pose[:, :5], trans, body=small_body)
    bad = pose.copy()
    bad[2, 3, 0] = np.nan
    with pytest.raises(ValidationError) as err:
        motion_from_arrays(bad, trans, body=small_body)
    assert err.value.frame == 2


def _corrupt(text: str, old: str, new: str, count: int = 1) -> bytes:
    assert old in text
    return text.replace(old, new, count).encode()


@pytest.mark.parametrize(("old", "new", "message"), [
    ("MOTION", "MOTIONLESS", "unexpected keyword"),
    ("CHANNELS 3 Zrotation", "CHANNELS 2 Zrotation", "CHANNELS says 2"),
    ("Yrotation Xrotation", "Yrotation Qrotation", "unknown channel"),
    ("OFFSET 0.090000", "OFFSET abc", "non-number"),
    ("Frames: 6", "Frames: 7", "Frames says 7"),
    ("Frame Time: ", "Frame Time: -", "Frame Time"),
    ("HIERARCHY", "HIERARCHX", "starts with HIERARCHY"),
    ("}\nMOTION", "MOTION", "not closed"),
    ("Frames: 6\n", "", "expected 'Frames:'"),
])
def test_bad_files_raise_format_errors(old: str, new: str, message: str,
                                       small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=6)
    assert old in text
    with pytest.raises(FormatError, match=message):
        read_bvh(text.replace(old, new, 1).encode(), body=small_body)


def test_bad_motion_rows_name_the_problem(small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=6)
    with pytest.raises(FormatError, match="values but the hierarchy declares"):
        read_bvh((text.rstrip("\n") + " 1.0\n").encode(), body=small_body)
    with pytest.raises(FormatError, match="no MOTION"):
        read_bvh(text.split("MOTION")[0].encode(), body=small_body)


def test_nan_value_names_frame_and_channel(small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=6)
    lines = text.splitlines()
    row = lines[-3].split()
    row[9] = "nan"
    lines[-3] = " ".join(row)
    with pytest.raises(FormatError) as err:
        read_bvh("\n".join(lines).encode(), body=small_body)
    assert err.value.frame == 3
    assert err.value.field == "LeftKnee.Zrotation"
    assert f"line {len(lines) - 2}" in err.value.message


def test_unknown_skeleton_needs_a_joint_map(small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=6).replace("LeftHip", "thigh_l").replace("LeftKnee", "calf_l")
    with pytest.raises(FormatError, match="no joint for Anny"):
        read_bvh(text.encode(), body=small_body)
    motion = read_bvh(text.encode(), body=small_body,
                      joint_map={"Hips": "root", "thigh_l": "upperleg01.L",
                                 "calf_l": "lowerleg01.L", "RightHip": "upperleg01.R",
                                 "RightKnee": "lowerleg01.R"})
    assert motion.joint_map["thigh_l"] == "upperleg01.L"
    with pytest.raises(FormatError, match="bone Anny does not have"):
        read_bvh(text.encode(), body=small_body, joint_map={"thigh_l": "femur"})


def test_missing_file() -> None:
    with pytest.raises(FormatError, match="cannot read"):
        parse_bvh("/nonexistent/clip.bvh")


@pytest.mark.parametrize("clip", ["scaled_131_01", "scaled_131_02"])
def test_cmu_clip(shared_dir, small_body, clip: str) -> None:  # type: ignore[no-untyped-def]
    path = shared_dir / "data" / "motion" / "cmu" / f"{clip}.bvh"
    motion = read_bvh(path, body=small_body)
    assert motion.fps == pytest.approx(120.0, rel=1e-3)
    assert len(motion.joint_map) >= 19
    sel = slice(None, None, 4)
    v = small_body.posed_vertices({}, motion.pose[sel], motion.translation[sel])
    assert np.isfinite(v).all()
    height = v[:, :, 2].max(1) - v[:, :, 2].min(1)
    assert np.median(height) > 1.45 and height.max() < 1.8
    steps = _step_angles(motion.pose)
    wrists = [small_body.joint_names.index(n) for n in ("wrist.L", "wrist.R")]
    body_steps = np.delete(steps, wrists, axis=1)
    # a 0.96 rad wrist jump at frame 236 of take 01 is in the capture itself (RightWrist's
    # own channels); every other bone stays well below half a radian per 1/120 s
    assert body_steps.max() < 0.5
    assert steps.max() < 1.0
    forward = -motion.translation[-1, :2] + motion.translation[0, :2]
    forward = -np.append(forward / np.linalg.norm(forward), 0.0)
    assert _feet_alternate(small_body, motion, forward) >= 4


def test_motionbuilder_names_retarget_like_cmu_names(small_body) -> None:  # type: ignore[no-untyped-def]
    text = make_bvh(n_frames=10)
    mb = text
    for cmu, name in [("LeftHip", "LeftUpLeg"), ("LeftKnee", "LeftLeg"),
                      ("LeftAnkle", "LeftFoot"), ("RightHip", "RightUpLeg"),
                      ("RightKnee", "RightLeg"), ("RightAnkle", "RightFoot"),
                      ("LeftShoulder", "LeftArm"), ("LeftElbow", "LeftForeArm"),
                      ("RightShoulder", "RightArm"), ("RightElbow", "RightForeArm"),
                      ("Chest", "Spine"), ("lowerback", "mixamorig:LowerBack")]:
        mb = mb.replace(f" {cmu}\n", f" {name}\n")
    ref = read_bvh(text.encode(), body=small_body)
    other = read_bvh(mb.encode(), body=small_body)
    assert other.joint_map["LeftUpLeg"] == "upperleg01.L"
    assert other.joint_map["LeftArm"] == "upperarm01.L"
    legs_arms = [small_body.joint_names.index(n) for n in
                 ("upperleg01.L", "lowerleg01.R", "upperarm01.L", "lowerarm01.R")]
    assert_allclose(other.pose[:, legs_arms], ref.pose[:, legs_arms], atol=1e-9)


def test_resample_keeps_the_motion_and_its_duration(small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.bvh import resample_motion, resampled_length

    motion = read_bvh(make_bvh(n_frames=61, fps=120.0).encode(), body=small_body)
    # 120 -> 30 fps lands on every 4th source frame exactly
    quarter = resample_motion(motion, 30.0)
    assert quarter.n_frames == 16 and quarter.fps == 30.0
    assert_allclose(quarter.pose, motion.pose[::4], atol=1e-9)
    assert_allclose(quarter.translation, motion.translation[::4], atol=1e-12)
    # 120 -> 240 fps: every other output frame lies halfway, on the rotation group
    double = resample_motion(motion, 240.0)
    assert double.n_frames == 121
    assert_allclose(double.pose[::2], motion.pose, atol=1e-9)
    r0 = Rotation.from_rotvec(motion.pose[:-1].reshape(-1, 3))
    r1 = Rotation.from_rotvec(motion.pose[1:].reshape(-1, 3))
    mid = Rotation.from_rotvec(double.pose[1::2].reshape(-1, 3))
    to_start = (r0.inv() * mid).magnitude()
    to_end = (mid.inv() * r1).magnitude()
    assert_allclose(to_start, to_end, atol=1e-9)
    assert_allclose(to_start * 2, (r0.inv() * r1).magnitude(), atol=1e-9)
    assert_allclose(double.translation[1::2],
                    (motion.translation[:-1] + motion.translation[1:]) / 2, atol=1e-12)
    # a rate that does not divide: the duration is kept, never extrapolated
    odd = resample_motion(motion, 50.0)
    assert odd.n_frames == 26 and (odd.n_frames - 1) / 50.0 <= (motion.n_frames - 1) / 120.0
    # the count alone (what the service checks a requested window against) is the same one
    for fps, out in ((30.0, quarter), (240.0, double), (50.0, odd), (120.0, motion)):
        assert resampled_length(motion.n_frames, motion.fps, fps) == out.n_frames
    with pytest.raises(ValidationError, match="fps"):
        resample_motion(motion, 0.0)
