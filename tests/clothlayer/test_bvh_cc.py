"""Character Creator (``CC_Base_*``) BVH files: retargeted like CMU's, rest pose detected."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from clothlayer.bvh import _ANNY_BONE_END, Y_UP_TO_Z_UP, parse_bvh, read_bvh

from .test_bvh import _ENDS, _JOINTS, _joint_heads, _walk_rotations, make_bvh

#: The CMU-named test skeleton's joints under Character Creator's names.
_CC_NAME = {
    "Hips": "CC_Base_Hip", "LeftHip": "CC_Base_L_Thigh", "LeftKnee": "CC_Base_L_Calf",
    "LeftAnkle": "CC_Base_L_Foot", "RightHip": "CC_Base_R_Thigh",
    "RightKnee": "CC_Base_R_Calf", "RightAnkle": "CC_Base_R_Foot",
    "lowerback": "CC_Base_Waist", "Chest": "CC_Base_Spine02", "Neck": "CC_Base_NeckTwist01",
    "Head": "CC_Base_Head", "LeftShoulder": "CC_Base_L_Upperarm",
    "LeftElbow": "CC_Base_L_Forearm", "RightShoulder": "CC_Base_R_Upperarm",
    "RightElbow": "CC_Base_R_Forearm",
}
#: Bones CC adds that must drive nothing: (name, parent, offset in the parent's frame, cm).
_CC_EXTRA = [("CC_Base_L_ThighTwist01", "CC_Base_L_Thigh", (0.0, 0.0, 0.0)),
             ("CC_Base_R_ThighTwist01", "CC_Base_R_Thigh", (0.0, 0.0, 0.0)),
             ("CC_Base_L_Breast", "CC_Base_Spine02", (8.0, 5.0, 10.0)),
             ("CC_Base_L_Eye", "CC_Base_Head", (3.0, 8.0, 8.0))]
_RZ180 = Rotation.from_euler("z", 180, degrees=True)


def _cc_rest(name: str) -> Rotation:
    """CC's local frames point every bone along +Y: the rotation from a CC joint's frame to
    the CMU-named skeleton's (whose legs and arms hang down, -Y), about the facing axis."""
    return _RZ180 if name in ("LeftHip", "LeftKnee", "LeftAnkle", "RightHip", "RightKnee",
                              "RightAnkle", "LeftShoulder", "LeftElbow", "RightShoulder",
                              "RightElbow") else Rotation.identity()


def make_cc_bvh(n_frames: int = 40, fps: float = 60.0, *, tpose: bool = True,
                first: str = "tpose") -> str:
    """The walk of :func:`make_bvh` on a CC-named rig: bones along +Y in their own frames,
    Z-up, centimetres, twist/breast/eye bones moving on their own, and (``tpose``) a frame 0
    prepended far from the walk: ``first="tpose"`` the CC T-pose, ``"other"`` a random pose.
    """
    names = [n for n, *_ in _JOINTS]
    parents = {n: p for n, p, *_ in _JOINTS}
    rots = _walk_rotations(n_frames, fps)
    # world rotations of the CMU-named skeleton (Y-up), then of CC's frames in Z-up
    world: dict[str, Rotation] = {}
    for n in names:
        p = parents[n]
        world[n] = rots[n] if p is None else world[p] * rots[n]
    up = Rotation.from_matrix(Y_UP_TO_Z_UP)
    cc_world = {n: up * world[n] * _cc_rest(n) for n in names}
    local = {n: cc_world[n] if parents[n] is None else cc_world[parents[n]].inv() * cc_world[n]
             for n in names}
    rng = np.random.default_rng(5)
    extra_rot = {n: Rotation.from_rotvec(rng.normal(scale=0.3, size=(n_frames, 3)))
                 for n, *_ in _CC_EXTRA}
    t = np.arange(n_frames) / fps
    root = np.stack([0.0 * t, 0.9 + 0.01 * np.sin(4 * np.pi * 0.9 * t), 1.0 * t], 1)
    root = root @ Y_UP_TO_Z_UP.T * 100.0
    if tpose:
        # CC's T-pose: legs turned over about the facing axis, arms out sideways
        pose0: dict[str, Rotation] = {}
        arm = {"Left": Rotation.from_euler("z", -90, degrees=True),
               "Right": Rotation.from_euler("z", 90, degrees=True)}
        for n in names:
            side = "Left" if n.startswith("Left") else "Right"
            if first == "other":
                w0 = Rotation.from_rotvec(rng.normal(scale=1.0, size=3))
            elif n in ("LeftShoulder", "LeftElbow", "RightShoulder", "RightElbow"):
                w0 = arm[side]
            else:
                w0 = _cc_rest(n)
            pose0[n] = up * w0
        for n in names:
            p = parents[n]
            l0 = pose0[n] if p is None else pose0[p].inv() * pose0[n]
            local[n] = Rotation.concatenate([l0, local[n]])
        for n in extra_rot:
            extra_rot[n] = Rotation.concatenate([Rotation.identity(), extra_rot[n]])
        root = np.concatenate([[[60.0, -200.0, 0.0]], root])
    cmu = {v: k for k, v in _CC_NAME.items()}
    joints: list[tuple[str, str | None, np.ndarray]] = []  # CC name, parent, offset (cm)
    for n, p, off, _ in _JOINTS:
        cc_off = np.asarray(off) * 100.0
        joints.append((_CC_NAME[n], None if p is None else _CC_NAME[p],
                       cc_off if p is None else _cc_rest(p).inv().apply(cc_off)))
    joints += [(n, p, np.asarray(off)) for n, p, off in _CC_EXTRA]
    kids: dict[str | None, list[tuple[str, np.ndarray]]] = {}
    for n, p, off in joints:
        kids.setdefault(p, []).append((n, off))
    lines = ["HIERARCHY"]
    order: list[str] = []

    def emit(n: str, off: np.ndarray, depth: int) -> None:
        pad = "\t" * depth
        order.append(n)
        is_root = depth == 0
        lines.append(f"{pad}{'ROOT' if is_root else 'JOINT'} {n}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {' '.join(f'{v:.6f}' for v in off)}")
        pos = "Xposition Yposition Zposition " if is_root else ""
        lines.append(f"{pad}\tCHANNELS {6 if is_root else 3} {pos}Zrotation Yrotation Xrotation")
        for c, c_off in kids.get(n, []):
            emit(c, c_off, depth + 1)
        src = cmu.get(n)
        if src in _ENDS:
            end = _cc_rest(src).inv().apply(np.asarray(_ENDS[src]) * 100.0)
            lines.extend([f"{pad}\tEnd Site", pad + "\t{",
                          f"{pad}\t\tOFFSET {' '.join(f'{v:.6f}' for v in end)}", pad + "\t}"])
        lines.append(pad + "}")

    emit(*kids[None][0], 0)
    cols = []
    for n in order:
        if n == "CC_Base_Hip":
            cols.append(root)
        r = extra_rot[n] if n in extra_rot else local[cmu[n]]
        cols.append(r.as_euler("ZYX", degrees=True))
    table = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {len(table)}", f"Frame Time: {1 / fps:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in table]
    return "\n".join(lines) + "\n"


_LIMBS = ("upperleg01.L", "lowerleg01.L", "upperleg01.R", "lowerleg01.R", "upperarm01.L",
          "lowerarm01.L", "upperarm01.R", "lowerarm01.R")


def test_cc_rig_retargets_like_the_cmu_rig(small_body) -> None:  # type: ignore[no-untyped-def]
    cc = read_bvh(make_cc_bvh(40).encode(), body=small_body)
    ref = read_bvh(make_bvh(40).encode(), body=small_body)
    assert cc.joint_map["CC_Base_L_Thigh"] == "upperleg01.L"
    assert cc.joint_map["CC_Base_Hip"] == "root"
    assert not {n for n, *_ in _CC_EXTRA} & set(cc.joint_map)  # twist, breast, eye bones
    # detected, not declared: the CC file is Z-up centimetres, the CMU one Y-up metres
    assert (cc.source_units, cc.source_up_axis, cc.dropped_frames) == ("cm", "z", 1)
    assert (ref.source_units, ref.source_up_axis, ref.dropped_frames) == ("m", "y", 0)
    assert cc.n_frames == 40 and cc.fps == pytest.approx(60.0, rel=1e-6)
    # the same world motion on both rigs: the same Anny motion, twist included (the rest
    # poses differ by a half turn of every leg and a quarter turn of every arm)
    idx = [small_body.joint_names.index(b) for b in ("root", *_LIMBS)]
    assert_allclose(cc.pose[:, idx], ref.pose[:, idx], atol=1e-5)
    assert_allclose(cc.translation, ref.translation, atol=1e-5)
    # the declared path still works and gives the same motion
    declared = read_bvh(make_cc_bvh(40).encode(), body=small_body, units="cm", up_axis="z")
    assert_allclose(declared.pose, cc.pose, atol=1e-12)


@pytest.mark.parametrize(("first", "dropped"), [("tpose", 1), ("other", 0)])
def test_only_a_prepended_tpose_is_dropped(small_body, first: str,
                                           dropped: int) -> None:  # type: ignore[no-untyped-def]
    motion = read_bvh(make_cc_bvh(30, first=first).encode(), body=small_body)
    assert motion.dropped_frames == dropped and motion.n_frames == 31 - dropped
    kept = read_bvh(make_cc_bvh(30, first=first).encode(), body=small_body,
                    drop_rest_frame=False)
    assert kept.n_frames == 31 and kept.dropped_frames == 0
    # a walk that starts with no prepended frame keeps all its frames
    assert read_bvh(make_cc_bvh(30, tpose=False).encode(), body=small_body).n_frames == 30


def test_a_tpose_the_motion_starts_from_is_kept(small_body) -> None:  # type: ignore[no-untyped-def]
    # a CMU-named clip whose first frames hold the rest pose (a calibration start): frame 0
    # is a rest pose but frame 1 is the same pose, so nothing was prepended
    zero = {n: Rotation.identity(12) for n, *_ in _JOINTS}
    motion = read_bvh(make_bvh(12, rotations=zero).encode(), body=small_body)
    assert motion.dropped_frames == 0 and motion.n_frames == 12


def test_units_and_up_axis_that_cannot_be_told_are_refused(small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.errors import FormatError

    with pytest.raises(FormatError, match="declare units"):
        read_bvh(make_bvh(6, scale=10.0).encode(), body=small_body)  # decimetres
    # declaring them still works
    read_bvh(make_bvh(6, scale=10.0).encode(), body=small_body, units="cm")


def _position_bound(motion, clip, body, heads, positions, scale):  # type: ignore[no-untyped-def]
    """Per-frame bound on each mapped Anny joint's distance from the scaled BVH joint, both
    relative to the root, ``(T, K)``, and the joints ``K``.

    Every segment between a mapped joint and its nearest mapped ancestor either follows the
    BVH bone's direction (a limb: error |l_anny - s l_bvh|) or turns rigidly with the
    ancestor's BVH frame (the torso and the limbs' roots: error |r_anny - s r_bvh| in that
    frame, r_anny from Anny's rest pose); the error at a joint is a sum of these rotated
    vectors, so it is at most the sum of their lengths down the chain.
    """
    names = body.joint_names
    inv = {v: k for k, v in motion.joint_map.items()}
    bi = clip.skeleton.names.index
    rot, _ = clip.world_transforms()
    rot = rot[motion.dropped_frames:]
    if motion.source_up_axis == "y":
        rot = Y_UP_TO_Z_UP @ rot @ Y_UP_TO_Z_UP.T
    rest = _joint_heads(body, type(motion)(np.zeros((1, body.n_joints, 3)), np.zeros((1, 3)),
                                           30.0))[0]
    bound: dict[str, np.ndarray] = {"root": np.zeros(len(positions))}
    for bone in names:
        if bone not in inv or bone == "root":
            continue
        a = body.joint_parents[names.index(bone)]
        while names[a] not in inv:
            a = body.joint_parents[a]
        anc = names[a]
        j, k = bi(inv[bone]), bi(inv[anc])
        seg = positions[:, j] - positions[:, k]
        if _ANNY_BONE_END.get(anc) == bone:
            length = np.linalg.norm(rest[names.index(bone)] - rest[a])
            err = np.abs(length - scale * np.linalg.norm(seg, axis=1))
        else:
            in_frame = np.einsum("tba,tb->ta", rot[:, k], seg)
            err = np.linalg.norm(rest[names.index(bone)] - rest[a] - scale * in_frame, axis=1)
        bound[bone] = bound[anc] + err
    joints = [b for b in names if b in bound and b != "root"]
    return np.stack([bound[b] for b in joints], 1), joints


_CC_CLIPS = ["002_01", "002_03", "002_04", "002_06", "005_01", "005_02", "006_02", "006_10",
             "007_04", "007_12"]
#: Clips whose frame 0 is the converter's T-pose (measured: the others start in motion).
_WITH_TPOSE = {"007_04", "007_12"}


@pytest.mark.parametrize("name", _CC_CLIPS)
def test_cc_clip(shared_dir, small_body, name: str) -> None:  # type: ignore[no-untyped-def]
    path = shared_dir / "data" / "motion" / "cmu-cc" / f"{name}.bvh"
    clip = parse_bvh(path)
    # the retarget itself: clear_arms then turns the shoulders off the BVH's bone directions
    # where a hand would lie in Anny's hips (test_bvh_arms.py)
    motion = read_bvh(path, body=small_body, keep_arms_clear=False)
    assert motion.dropped_frames == (1 if name in _WITH_TPOSE else 0)
    assert motion.n_frames == clip.frames.shape[0] - motion.dropped_frames
    assert motion.fps == pytest.approx(60.0, rel=1e-4)
    # the files are Y-up in their world (their root turns the Z-up hierarchy upright)
    assert (motion.source_units, motion.source_up_axis) == ("cm", "y")
    assert len(motion.joint_map) == 21  # 7 torso joints, 7 a side
    sel = slice(None, None, 3)
    v = small_body.posed_vertices({}, motion.pose[sel], motion.translation[sel])
    assert np.isfinite(v).all()
    _, pos = clip.world_transforms()
    pos = pos[motion.dropped_frames:] @ Y_UP_TO_Z_UP.T
    heads = _joint_heads(small_body, motion)
    inv = {b: n for n, b in motion.joint_map.items()}
    bi, ai = clip.skeleton.names.index, small_body.joint_names.index
    # every limb bone of Anny points where the BVH bone points
    for bone, end in _ANNY_BONE_END.items():
        if bone in inv and end in inv:
            u = pos[:, bi(inv[end])] - pos[:, bi(inv[bone])]
            w = heads[:, ai(end)] - heads[:, ai(bone)]
            cos = np.sum(u * w, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1)
            assert cos.min() > np.cos(np.radians(0.5)), (bone, np.degrees(np.arccos(cos.min())))
    # joint positions, root-relative, the BVH scaled to Anny (least squares): within the
    # bound that the two skeletons' proportions alone allow (see _position_bound)
    bones = [b for b in inv if b != "root"]
    pb = np.stack([pos[:, bi(inv[b])] - pos[:, bi(inv["root"])] for b in bones], 1)
    pa = np.stack([heads[:, ai(b)] - heads[:, ai("root")] for b in bones], 1)
    scale = float(np.sum(pa * pb) / np.sum(pb * pb))
    bound, joints = _position_bound(motion, clip, small_body, heads, pos, scale)
    order = [bones.index(b) for b in joints]
    err = np.linalg.norm(pa - scale * pb, axis=-1)[:, order]
    assert (err <= bound + 1e-4).all(), (joints[int(np.argmax((err - bound).max(0)))],
                                         float((err - bound).max()))
    # measured on the ten clips: mean 33-44 mm, worst joint 60-88 mm (a head or a foot: CC's
    # neck and feet are longer than Anny's for the same legs)
    assert err.mean() < 0.05 and err.max() < 0.1
    # knees stay hinges: their local rotation keeps one axis (mean spread of the axis of
    # frames bent over 20 degrees)
    for bone in ("lowerleg01.L", "lowerleg01.R"):
        rv = motion.pose[:, ai(bone)]
        ang = np.linalg.norm(rv, axis=1)
        ax = rv[ang > np.radians(20)] / ang[ang > np.radians(20), None]
        h = np.linalg.eigh(ax.T @ ax)[1][:, -1]
        assert np.degrees(np.arccos(np.clip(np.abs(ax @ h), 0, 1))).mean() < 2.0
