"""Body estimation under clothing against a known Anny body (small topology, CI-fast)."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

from clothlayer.bvh import read_bvh
from clothlayer.estimation import (
    FITTED_BONES,
    JOINT_LIMITS,
    EstimationOptions,
    carry_targets,
    estimate_body,
    facing_candidates,
    outside_report,
    root_start,
    vertex_normals,
    winding_inside,
)
from clothlayer.known_truth import dressed_capture, joint_positions
from clothlayer.sequence import MeshSequence
from clothlayer.synthetic import generate_dataset
from clothlayer.typed import FloatArray

#: Issue targets: mean body vertex error under tight clothing and under a wide skirt (mm).
TARGET_MM = {"shirt": 20.0, "skirt": 35.0}


def _turned(yaw_deg: float) -> FloatArray:
    a = np.radians(yaw_deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])


# The capture turned about the vertical: the facing is found from the data, whichever way the
# actor faces (the known-truth report found every sequence fitted facing backwards before).
@pytest.mark.parametrize(("garment", "yaw_deg"),
                         [("shirt", 0.0), ("skirt", 0.0), ("shirt", 35.0), ("skirt", -125.0)])
def test_estimate_meets_targets(small_body, garment: str,  # type: ignore[no-untyped-def]
                                yaw_deg: float) -> None:
    ds = generate_dataset(n_sequences=1, n_frames=8, topology="notoes_collapse10pc",
                          garment=garment)
    capture = dressed_capture(ds.sequences[0], small_body)
    rot = _turned(yaw_deg)
    c = capture.clothing
    clothing = MeshSequence(c.vertices @ rot.T, c.faces, c.fps, source=c.source)
    truth_vertices = capture.truth_vertices @ rot.T
    lines: list[str] = []
    est = estimate_body(clothing, small_body,
                        EstimationOptions(init_iterations=80, track_iterations=30,
                                          refine_iterations=80), progress=lines.append)
    err = np.linalg.norm(est.vertices - truth_vertices, axis=-1) * 1000
    truth = capture.truth
    joints = np.linalg.norm(
        joint_positions(small_body, truth.shape, truth.pose, truth.translation) @ rot.T
        - joint_positions(small_body, est.body.shape, est.body.pose, est.body.translation),
        axis=-1) * 1000
    print(f"{garment} at {yaw_deg} deg: vertex {err.mean():.1f} mm, joints "
          f"{joints.mean():.1f} mm, outside "
          f"{100 * est.outside_fraction.max():.2f} % (max), {est.seconds:.1f} s")
    assert err.mean() < TARGET_MM[garment]
    assert est.body.pose is not None and est.body.pose.shape == (8, small_body.n_joints, 3)
    assert any(line.startswith("done") for line in lines)
    assert any(line.startswith("low-pass: pose and translation averaged over 5") for line in lines)
    # both facings upright (along the chest's axis too where it differs), then the tilted
    # candidates of each facing (axis and direction)
    facing = [re.match(r"init: facing (\S+) deg, pitch (\S+) deg -> loss (\S+)", line)
              for line in lines if line.startswith("init: facing")]
    yaw_, pitch_, loss_ = (np.array([float(m[g]) for m in facing if m]) for g in (1, 2, 3))
    from clothlayer.estimation.start import _LEG_STARTS, INIT_PITCHES, INIT_YAW_OFFSETS

    n_off, pitches = len(INIT_YAW_OFFSETS), INIT_PITCHES
    upright_count = len(facing_candidates(clothing.vertices[0], INIT_YAW_OFFSETS))
    assert upright_count in (2 * n_off, 4 * n_off)
    n_facings = upright_count // n_off
    assert len(yaw_) == 2 * upright_count
    upright = pitch_ == pitches[0]
    assert upright.sum() == upright_count
    assert sorted(np.round(yaw_[~upright], 1)) == sorted(np.round(yaw_[upright], 1))
    # each facing's whole start: every leg start refits it, frame 0's fit runs from one that
    # scores lower too, and the lowest frame-0 loss of all wins
    legs = [re.match(r"init: legs (.+) -> loss (\S+)", line)
            for line in lines if line.startswith("init: legs")]
    assert [m[1] for m in legs if m] == n_facings * list(_LEG_STARTS)
    sides = [re.match(r"init: frame 0 from facing (\S+) deg -> loss (\S+)", line)
             for line in lines if line.startswith("init: frame 0 from facing")]
    side_loss = [float(m[2]) for m in sides if m]
    assert len(side_loss) == n_facings
    # a bent start that scored lower is fitted with the straight fit's arms and with its own
    bent_fits = [line for line in lines if line.startswith("init: frame 0 from the bent legs")]
    assert sum("arms placed on them" in line for line in bent_fits) * 2 == len(bent_fits)
    chosen = next(line for line in lines if line.startswith("init: frame 0 fitted from"))
    assert float(chosen.rsplit("loss", 1)[1]) == pytest.approx(min(side_loss), abs=1e-4)
    # The bound: never more than 5 mm outside on more than 2 % of the body's vertices.
    assert est.outside_fraction.mean() <= 0.02, est.outside_fraction
    # ... on every frame: the containment pass pulls the frames the tracker let drift back in
    # (under the skirt the last frames reached 2.3-2.8 % before it: head and feet)
    assert (est.outside_fraction <= 0.02).all(), est.outside_fraction
    from clothlayer.estimation.containment import CONTAIN_TARGET

    assert any(line.startswith("containment") for line in lines) or \
        est.outside_fraction.max() <= CONTAIN_TARGET
    # the initialisation's stages are kept for diagnosis, and the stage clock covers the fit
    assert list(est.frame0_stages) == ["facing", "arms placed", "frame 0 fitted"]
    assert all(v.shape == est.vertices[0].shape for v in est.frame0_stages.values())
    # an arm the placement fitted (its log gives the cover) has moved
    moved = any("cover" in line for line in lines)
    assert moved != np.allclose(est.frame0_stages["facing"], est.frame0_stages["arms placed"])
    assert set(est.stage_seconds) == {"init", "arms", "frame 0", "tracking", "shape",
                                      "smoothing", "containment"}
    assert sum(est.stage_seconds.values()) == pytest.approx(est.seconds, rel=0.01)


def test_normals_point_outward_on_open_and_closed_meshes(small_body) -> None:  # type: ignore[no-untyped-def]
    rest = small_body.posed_vertices({}, *small_body.zero_pose(1))
    n = vertex_normals(rest, small_body.faces)
    centre = rest[0].mean(0)
    assert (np.einsum("vk,vk->v", rest[0] - centre, n[0]) > 0).mean() > 0.6
    flipped = vertex_normals(rest, small_body.faces[:, ::-1])
    np.testing.assert_allclose(flipped, n, atol=1e-12)


def test_winding_keeps_a_point_inside_an_open_skirt_beside_a_hand() -> None:
    """A point under a skirt whose nearest clothing vertex is on a hand held inside the bell
    is outside the hand by that vertex's normal, but the skirt encloses it."""
    import trimesh

    tube = trimesh.creation.cylinder(radius=0.25, height=0.6, sections=32)
    walls = np.abs(tube.face_normals[:, 2]) < 0.5  # open at both ends, as a skirt
    hand = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    hand.apply_translation([0.12, 0.0, 0.0])
    vertices = np.concatenate([tube.vertices, hand.vertices])
    faces = np.concatenate([tube.faces[walls], hand.faces + len(tube.vertices)])
    normals = vertex_normals(vertices[None], faces)[0]
    under = np.array([0.12, 0.0, -0.1])  # 7 cm below the hand, 13 cm inside the wall
    away = np.array([0.4, 0.0, 0.0])  # outside the skirt
    points = np.stack([under, away])
    nearest = np.linalg.norm(vertices[:, None] - points[None], axis=-1).argmin(0)
    assert nearest[0] >= len(tube.vertices)  # the hand is nearest ...
    np.testing.assert_array_equal(winding_inside(vertices, faces, points), [True, False])
    frac, _ = outside_report(points[None], vertices[None], normals[None])
    assert frac[0] == 1.0  # ... and by its normal both points are outside
    frac, worst = outside_report(points[None], vertices[None], normals[None], faces=faces)
    assert frac[0] == 0.5 and worst[0] > 100  # the one outside the skirt still is


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 60.0, 90.0, 150.0, -120.0, 180.0])
def test_facing_candidates_include_the_true_facing(small_body, yaw_deg: float) -> None:  # type: ignore[no-untyped-def]
    pose, trans = small_body.zero_pose(1)
    pose = pose.copy()
    pose[0, 0, 2] = np.radians(yaw_deg)
    points = small_body.posed_vertices({}, pose, trans)[0]
    yaws = facing_candidates(points, (-20.0, 0.0, 20.0))
    assert yaws.shape == (6,)
    assert np.all((yaws > -np.pi) & (yaws <= np.pi))  # inside the root's principal range
    # the unturned pair: one of them is the truth (the rest pose's widest axis is X exactly)
    off = np.degrees(np.angle(np.exp(1j * (yaws[2:4] - np.radians(yaw_deg)))))
    assert np.abs(off).min() < 2.0, (yaw_deg, np.degrees(yaws))
    assert np.abs(np.abs(off).max() - 180.0) < 2.0


@pytest.mark.parametrize("yaw_deg", [0.0, 40.0, 150.0, -100.0])
def test_root_start_tilts_the_body_forward_along_its_facing(small_body, yaw_deg: float,  # type: ignore[no-untyped-def]
                                                           ) -> None:
    """A pitched facing candidate leans the body towards where it faces (Anny faces -Y at
    yaw 0), and an upright one is the plain yaw."""
    yaw = np.radians(yaw_deg)
    np.testing.assert_allclose(root_start(yaw, 0.0), [0.0, 0.0, yaw], atol=1e-12)
    pose, trans = small_body.zero_pose(2)
    pose = pose.copy()
    pose[0, 0] = root_start(yaw, 0.0)
    pose[1, 0] = root_start(yaw, 10.0)
    v = small_body.posed_vertices({}, pose, trans)
    top = int(np.argmax(v[0, :, 2]))
    move = v[1, top] - v[0, top]
    facing = np.array([np.sin(yaw), -np.cos(yaw)])  # -Y turned by the yaw
    assert move[:2] @ facing / np.linalg.norm(move[:2]) > 0.99
    assert move[2] < 0  # the top comes down as it leans


def test_joint_limits_admit_the_motion_library(small_body, shared_dir) -> None:  # type: ignore[no-untyped-def]
    """Real motion, retargeted onto Anny, lies inside the bounds the estimation imposes: the
    whole motion library, both rigs (walks, run, jump, bend and lift, dance, dribbles)."""
    names = small_body.joint_names
    # left and right mirror each other: (x, y, z) -> (x, -y, -z) swaps the bounds of y and z
    for bone, (low, high) in JOINT_LIMITS.items():
        if bone.endswith(".L"):
            m_low, m_high = JOINT_LIMITS[bone[:-1] + "R"]
            assert m_low == (low[0], -high[1], -high[2]), bone
            assert m_high == (high[0], -low[1], -low[2]), bone
    clips = sorted((shared_dir / "data/motion").glob("*/*.bvh"))
    assert {p.parent.name for p in clips} >= {"cmu", "cmu-cc"}
    for path in clips:
        pose = read_bvh(path, body=small_body).pose
        for bone in FITTED_BONES:
            if bone not in JOINT_LIMITS:
                continue
            low, high = (np.asarray(b) for b in JOINT_LIMITS[bone])
            p = pose[:, names.index(bone)]
            excess = np.maximum(p - high, 0) + np.maximum(low - p, 0)
            assert excess.max() < 1e-9, (path.name, bone, p.min(0), p.max(0))


def test_the_arms_prior_centre_is_the_motion_librarys_median(small_body, shared_dir) -> None:  # type: ignore[no-untyped-def]
    """``RELAXED_ARMS`` is what :func:`arm_medians` measures on its clips (the figure comes
    from the data, not by hand); the centre is zero but on the arms, mirrored left to right,
    and inside the joint limits, so the limits never fight the prior."""
    from clothlayer.estimation.prior import (
        PRIOR_CLIPS,
        RELAXED_ARMS,
        arm_medians,
        prior_centre,
    )

    measured = arm_medians([shared_dir / "data/motion/cmu-cc" / f"{c}.bvh" for c in PRIOR_CLIPS],
                           small_body)
    assert set(measured) == set(RELAXED_ARMS)
    for bone, value in measured.items():
        np.testing.assert_allclose(RELAXED_ARMS[bone], value, atol=1e-4, err_msg=bone)
    centre = prior_centre(FITTED_BONES)
    for k, bone in enumerate(FITTED_BONES):
        name, _, side = bone.partition(".")
        if name not in RELAXED_ARMS:
            assert not centre[k].any(), bone
            continue
        assert np.abs(centre[k]).max() > 0.05, bone
        if side == "L":
            mirrored = centre[FITTED_BONES.index(f"{name}.R")]
            np.testing.assert_array_equal(mirrored, centre[k] * [1.0, -1.0, -1.0])
        low, high = JOINT_LIMITS[bone]
        assert np.all(centre[k] > low) and np.all(centre[k] < high), bone


def test_a_leg_twist_costs_more_than_a_bend(small_body) -> None:  # type: ignore[no-untyped-def]
    """The pose prior weighs the legs' twist ``LEG_TWIST_PRIOR`` times a bend of the same
    angle (a leg's silhouette does not show its twist); an arm's twist it weighs alike."""
    import torch

    from clothlayer.estimation.objective import LEG_TWIST_PRIOR, _hand_weight, _Objective

    rest_v = small_body.posed_vertices({}, *small_body.zero_pose(1))
    normals = vertex_normals(rest_v, small_body.faces)
    trans = torch.zeros((1, 3), dtype=torch.float64)

    def prior(obj: _Objective, bone: str, axis: int) -> float:
        """The prior term of its centre with one bone turned 0.3 rad about one axis."""
        rest = obj.rest(torch.zeros(len(small_body.shape_names), dtype=torch.float64))
        fitted = [small_body.joint_names[j] for j in obj.bones]
        pose = obj.prior_centre[None].clone()
        pose[0, fitted.index(bone), axis] += 0.3
        return float(obj._frame_terms(np.array([0]), pose, trans, rest)["prior"][0])

    assert LEG_TWIST_PRIOR > 1
    options = EstimationOptions()
    obj = _Objective(small_body, rest_v, normals, options,
                     _hand_weight(small_body, options.hand_weight))
    for leg in ("upperleg01.L", "lowerleg01.R", "foot.L"):
        assert prior(obj, leg, 0) > 0
        assert prior(obj, leg, 2) == pytest.approx(LEG_TWIST_PRIOR * prior(obj, leg, 0))
    assert prior(obj, "upperarm01.L", 2) == pytest.approx(prior(obj, "upperarm01.L", 0))


def test_adam_never_ends_above_its_start(small_body) -> None:  # type: ignore[no-untyped-def]
    """Started at the true body, a fitting stage keeps it (it used to climb out: the
    objective is piecewise in its nearest neighbours)."""
    from clothlayer.estimation.objective import _adam, _hand_weight, _Objective

    ds = generate_dataset(n_sequences=1, n_frames=1, topology="notoes_collapse10pc",
                          garment="shirt")
    capture = dressed_capture(ds.sequences[0], small_body)
    cloth = capture.clothing.vertices
    options = EstimationOptions()
    obj = _Objective(small_body, cloth, vertex_normals(cloth, capture.clothing.faces), options,
                     _hand_weight(small_body, options.hand_weight))
    pose = capture.truth.pose[:1, obj.bones]
    trans = capture.truth.translation[:1]
    logits = np.zeros(len(small_body.shape_names))
    _, _, _, start = _adam(obj, np.array([0]), pose, trans, logits, 0, fit_shape=False,
                           lr=0.03)
    p, t, _, end = _adam(obj, np.array([0]), pose, trans, logits, 40, fit_shape=False,
                         lr=0.1)
    assert end <= start
    assert np.isfinite(p).all() and np.isfinite(t).all()


def test_arm_starts_point_the_arms_as_asked(small_body) -> None:  # type: ignore[no-untyped-def]
    """Every start of the arm placement turns each upper arm and forearm to its direction in
    the chest's frame, whichever way the body faces, and leaves the rest of the body alone;
    with a shrug the clavicles first lift the shoulder joints by that angle."""
    import torch

    from clothlayer.estimation.arms import _ARM_BONES, _ARM_STARTS, _arm_start
    from clothlayer.estimation.objective import _hand_weight, _Objective

    rest_v = small_body.posed_vertices({}, *small_body.zero_pose(1))
    options = EstimationOptions()
    obj = _Objective(small_body, rest_v, vertex_normals(rest_v, small_body.faces), options,
                     _hand_weight(small_body, options.hand_weight))
    pose = np.zeros((1, len(obj.bones), 3))
    pose[0, 0, 2] = 0.7  # facing 40 degrees off the rest pose's
    trans = np.array([[0.2, -0.1, 0.9]])
    rest = obj.rest(torch.zeros(len(small_body.shape_names), dtype=torch.float64))
    names = small_body.joint_names
    arm_bones = [j for j, n in enumerate(names) if n.startswith(_ARM_BONES)]
    not_arm = np.asarray(small_body.skinning_weights[:, arm_bones].sum(axis=1)).ravel() == 0
    with torch.no_grad():
        before = obj.vertices(torch.from_numpy(pose), torch.from_numpy(trans), rest)[0].numpy()
    checked = 0
    for start, shrug in itertools.product(_ARM_STARTS.values(), (None, 25.0)):
        if start is None and shrug is None:
            continue
        turned = _arm_start(obj, pose, trans, rest, start, shrug)
        with torch.no_grad():
            skin, frames = obj.bone_transforms(torch.from_numpy(turned), torch.from_numpy(trans),
                                               rest)
            after = obj.vertices(torch.from_numpy(turned), torch.from_numpy(trans), rest)[0]
        chest = skin[0, names.index("spine01"), :3, :3].numpy()
        heads = frames[0, :, :3, 3].numpy()
        up = np.radians(shrug or 0.0)
        for letter, outward in (("L", 1.0), ("R", -1.0)):
            turns = [] if shrug is None else [(("clavicle", "upperarm01"),
                                               (np.cos(up), 0.0, np.sin(up)))]
            if start is not None:
                turns += list(zip((("upperarm01", "lowerarm01"), ("lowerarm01", "wrist")), start,
                                  strict=True))
            for (bone, end), (o, f, u) in turns:
                got = heads[names.index(f"{end}.{letter}")] - heads[names.index(f"{bone}.{letter}")]
                want = chest @ np.array([outward * o, -f, u])  # the rest pose faces -y
                cos = got @ want / np.linalg.norm(got) / np.linalg.norm(want)
                assert cos > np.cos(np.radians(1.0)), (start, letter, bone)
                checked += 1
        np.testing.assert_allclose(after.numpy()[not_arm], before[not_arm], atol=1e-9)
    n = len(_ARM_STARTS) - 1  # the starts that turn the arms
    assert checked == 4 * n + 6 * n + 2  # without a shrug, with one, the shrug alone


def test_leg_starts_swing_and_bend_the_legs_as_named(small_body) -> None:  # type: ignore[no-untyped-def]
    """Each leg start of the facing fit puts a knee ahead of its hip where its thigh is bent
    forward and behind where it swings back, along the body's facing, with the shin turned
    back from the thigh (a knee bends backwards), whichever way the body faces."""
    import torch

    from clothlayer.estimation.objective import _hand_weight, _Objective
    from clothlayer.estimation.start import _LEG_STARTS, _bend_legs

    rest_v = small_body.posed_vertices({}, *small_body.zero_pose(1))
    options = EstimationOptions()
    obj = _Objective(small_body, rest_v, vertex_normals(rest_v, small_body.faces), options,
                     _hand_weight(small_body, options.hand_weight))
    yaw = 0.7
    pose = np.zeros((1, len(obj.bones), 3))
    pose[0, 0, 2] = yaw
    facing = np.array([np.sin(yaw), -np.cos(yaw), 0.0])  # the rest pose faces -y
    trans = torch.tensor([[0.2, -0.1, 0.9]], dtype=torch.float64)
    rest = obj.rest(torch.zeros(len(small_body.shape_names), dtype=torch.float64))
    names = small_body.joint_names
    for label, legs in _LEG_STARTS.items():
        bent = _bend_legs(obj, pose, legs)
        assert np.array_equal(bent[0, 0], pose[0, 0])  # the root is untouched
        with torch.no_grad():
            heads = obj.bone_transforms(torch.from_numpy(bent), trans, rest)[1][0, :, :3, 3]
        heads = heads.numpy()
        for k, letter in enumerate("LR"):
            hip, knee, ankle = (heads[names.index(f"{b}.{letter}")]
                                for b in ("upperleg01", "lowerleg01", "foot"))
            thigh = (knee - hip) / np.linalg.norm(knee - hip)
            shin = (ankle - knee) / np.linalg.norm(ankle - knee)
            swing = legs["upperleg01"][k]
            assert np.sign(thigh @ facing) == -np.sign(swing), (label, letter)
            assert abs(thigh @ facing) > 0.5 * abs(swing), (label, letter)
            assert shin @ facing < thigh @ facing - 0.1, (label, letter)


def test_carry_targets_follow_rigid_motion_and_drop_folding_fabric() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    cloth0 = rng.normal(size=(400, 3)) * 0.2
    body0 = cloth0[:60] * 0.9  # inside, near the clothing
    rot = Rotation.from_rotvec([[0.0, 0.0, 0.0], [0.3, -0.2, 1.0], [2.5, 0.1, 0.4]]).as_matrix()
    shift = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [-1.0, 0.0, 2.0]])
    cloth = np.einsum("tij,nj->tni", rot, cloth0) + shift[:, None]
    # a fourth frame whose fabric is scrambled: no rigid motion explains it
    cloth = np.concatenate([cloth, (cloth0 + rng.normal(size=cloth0.shape) * 0.05)[None]])
    targets, weight = carry_targets(body0, cloth, neighbours=8, sigma=0.5, rigid=0.01, block=2)
    want = np.einsum("tij,nj->tni", rot, body0) + shift[:, None]
    assert targets.shape == (4, 60, 3) and weight.shape == (4, 60)
    np.testing.assert_allclose(targets[:3], want, atol=1e-9)  # blocks of 2 frames agree
    assert weight[:3].min() > 0.5 and weight[3].max() < 0.01
    # a body vertex far from the clothing at frame 0 is not carried by it
    far = carry_targets(body0 + 2.0, cloth[:2], neighbours=8, sigma=0.05, rigid=0.01)[1]
    assert far.max() < 1e-6


class _Stop(Exception):
    """Raised by the test's cancellation check."""


def _small_capture(small_body, garment: str = "shirt", frames: int = 4):  # type: ignore[no-untyped-def]
    ds = generate_dataset(n_sequences=1, n_frames=frames, topology="notoes_collapse10pc",
                          garment=garment)
    return dressed_capture(ds.sequences[0], small_body)


#: A short schedule: the tests below check wiring, not accuracy (the stages' own iterations,
#: the arm placement's and the containment's, are constants and run in full).
_SHORT = EstimationOptions(init_iterations=8, track_iterations=4, refine_iterations=4)


def test_fits_on_the_small_topology_and_poses_the_result_on_the_callers(small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.body import load_body_model
    from clothlayer.estimation.pipeline import FIT_TOPOLOGY, fitting_body

    full = load_body_model("anny:anny")
    assert fitting_body(full).name == f"anny:{FIT_TOPOLOGY}"
    assert fitting_body(small_body) is small_body
    capture = _small_capture(small_body)
    lines: list[str] = []
    est = estimate_body(capture.clothing, full, _SHORT, progress=lines.append)
    b = est.body
    assert b.model == "anny:anny"
    assert est.vertices.shape == (capture.clothing.n_frames, full.n_vertices, 3)
    np.testing.assert_allclose(est.vertices, full.posed_vertices(b.shape, b.pose, b.translation),
                               atol=1e-9)
    assert all(v.shape == (full.n_vertices, 3) for v in est.frame0_stages.values())
    assert any(line.startswith("result: posed on anny:anny") for line in lines)
    # the same parameters on the small body: the full body's vertices lie near its surface
    small_v = small_body.posed_vertices(b.shape, b.pose, b.translation)
    from scipy.spatial import cKDTree

    d = cKDTree(small_v[0]).query(est.vertices[0])[0]
    assert np.median(d) < 0.01


def test_cancellation_stops_inside_a_stage(small_body) -> None:  # type: ignore[no-untyped-def]
    capture = _small_capture(small_body)
    lines: list[str] = []
    calls = []

    def check() -> None:
        calls.append(1)
        raise _Stop

    with pytest.raises(_Stop):
        estimate_body(capture.clothing, small_body,
                      EstimationOptions(init_iterations=4000), progress=lines.append,
                      check=check)
    # the check stopped the first facing candidate's 4,000 iterations inside the stage,
    # before any candidate was scored (each logs its loss when it ends)
    assert len(calls) == 1
    assert not any(line.startswith("init: facing") for line in lines)


def test_collapsed_skinning_poses_the_body_as_anny_does(small_body) -> None:  # type: ignore[no-untyped-def]
    """The objective's posing (the blend collapsed onto the fitted bones) against Anny's own
    forward kinematics and skinning, on random poses, translations and a random shape."""
    import torch

    from clothlayer.estimation.objective import _hand_weight, _Objective

    rng = np.random.default_rng(3)
    cloth = rng.normal(size=(1, 40, 3))
    obj = _Objective(small_body, cloth, cloth, EstimationOptions(), _hand_weight(small_body),
                     None)
    logits = rng.normal(size=len(small_body.shape_names))
    pose = rng.normal(scale=0.5, size=(4, len(obj.bones), 3))
    trans = rng.normal(size=(4, 3))
    with torch.no_grad():
        rest = obj.rest(torch.from_numpy(logits))
        got = obj.vertices(torch.from_numpy(pose), torch.from_numpy(trans), rest).numpy()
        some = obj.vertices(torch.from_numpy(pose), torch.from_numpy(trans), rest,
                            torch.tensor([0, 7, 500])).numpy()
    full = np.zeros((4, small_body.n_joints, 3))
    full[:, obj.bones] = pose
    shape = dict(zip(small_body.shape_names, 1 / (1 + np.exp(-logits)), strict=True))
    want = small_body.posed_vertices(shape, full, trans)
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(some, want[:, [0, 7, 500]], atol=1e-9)


def test_stages_without_an_option_follow_their_phases_effort() -> None:
    from clothlayer.estimation.arms import ARM_ITERATIONS
    from clothlayer.estimation.containment import CONTAIN_ITERATIONS

    default = EstimationOptions()
    assert default.scaled(ARM_ITERATIONS, "init_iterations") == ARM_ITERATIONS
    assert default.scaled(CONTAIN_ITERATIONS, "refine_iterations") == CONTAIN_ITERATIONS
    quick = EstimationOptions(init_iterations=12, track_iterations=1, refine_iterations=600)
    assert quick.scaled(ARM_ITERATIONS, "init_iterations") == ARM_ITERATIONS // 10
    assert quick.scaled(20, "track_iterations") == 1
    assert quick.scaled(CONTAIN_ITERATIONS, "refine_iterations") == 10 * CONTAIN_ITERATIONS
    assert EstimationOptions(init_iterations=1).scaled(ARM_ITERATIONS, "init_iterations") == 1
