"""Capture-like known truth: one watertight template, closed at the hem, carried over frames."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from clothlayer.capture_surface import (
    CAMERA_ELEVATIONS_DEG,
    bind_template,
    edge_stretch,
    folded_faces,
    stage_cameras,
    surface_topology,
    visual_hull,
)
from clothlayer.estimation import winding_inside
from clothlayer.garments import procedural_dress, procedural_skirt
from clothlayer.known_truth import capture_like, dressed_capture
from clothlayer.synthetic import generate_sequence

#: Walk frames of the capture-like sequences (15 fps: half a stride).
FRAMES = 8


def test_no_camera_looks_up() -> None:
    """A capture stage's cameras stand at or above the actor's middle (so a hem stays shut)."""
    cams = stage_cameras(np.array([-0.3, -0.3, -0.9]), np.array([0.3, 0.3, 0.9]), 0.004)
    assert len(cams) >= 8
    assert min(CAMERA_ELEVATIONS_DEG) >= 0
    for cam in cams:
        assert cam.centre[2] >= 0.0  # the box centre's height
        # the actor's centre projects to the image centre, every corner of the box inside
        corners = np.array([[x, y, z] for x in (-0.3, 0.3) for y in (-0.3, 0.3)
                            for z in (-0.9, 0.9)])
        px = cam.project(np.vstack([np.zeros(3), corners]))
        np.testing.assert_allclose(px[0], np.array(cam.size_px) / 2, atol=1e-6)
        assert (px[1:] > 0).all() and (px[1:] < np.array(cam.size_px)).all()


def test_two_touching_balls_become_one_surface_and_a_ring_keeps_its_hole() -> None:
    a = trimesh.creation.icosphere(3, radius=0.1)
    b = trimesh.creation.icosphere(3, radius=0.1)
    b.apply_translation([0.2, 0.0, 0.0])  # touching at one point
    both = trimesh.util.concatenate([a, b])
    v, f, report = visual_hull(both.vertices, both.faces, n_vertices=2000)
    topo = surface_topology(v, f)
    assert topo["watertight"] and topo["components"] == 1 and topo["genus"] == 0, topo
    assert report.cameras == 16 and abs(len(v) - 2000) < 20
    # one closed surface around both balls, a few millimetres over them
    assert winding_inside(v, f, both.vertices).all()
    assert winding_inside(v, f, np.array([[0.1, 0.0, 0.0]])).all()  # the contact is fused
    # a ring standing upright (its hole seen by the horizontal cameras) keeps its hole
    ring = trimesh.creation.torus(0.25, 0.05)
    ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    v, f, _ = visual_hull(ring.vertices, ring.faces, n_vertices=3000)
    assert surface_topology(v, f)["genus"] == 1


def test_a_template_bound_to_a_rigidly_moving_source_moves_rigidly() -> None:
    src = trimesh.creation.capsule(0.4, 0.08, count=[16, 16])
    v, f, _ = visual_hull(src.vertices, src.faces, n_vertices=1500)
    rot = Rotation.from_rotvec(np.array([[0, 0, 0], [0.3, -0.2, 0.9], [1.2, 0.4, -0.5]]))
    shift = np.array([[0, 0, 0], [0.1, 0.2, -0.1], [-0.5, 0.0, 0.3]])
    frames = np.stack([r.apply(src.vertices) + s for r, s in zip(rot, shift, strict=True)])
    out = bind_template(v, f, src.vertices, src.faces).pose(frames)
    np.testing.assert_allclose(out[0], v, atol=1e-12)  # exact on the binding frame
    for k in (1, 2):
        np.testing.assert_allclose(out[k], rot[k].apply(v) + shift[k], atol=1e-6)
    np.testing.assert_allclose(edge_stretch(out, f), 1.0, atol=1e-6)
    assert (folded_faces(out, f) == 0).all()


@pytest.fixture(scope="module")
def captures(small_body):  # type: ignore[no-untyped-def]
    """Capture-like sequences of the procedural skirt and dress under the walk."""
    rest = small_body.rest_vertices({})
    args = (rest, small_body.faces, small_body.joint_names, small_body.skinning_weights)
    out = {}
    for name, binding in (("skirt", procedural_skirt(*args)), ("dress", procedural_dress(*args))):
        seq = generate_sequence(small_body, binding, name=name, n_frames=FRAMES,
                                fps=15.0).sequence
        out[name] = (seq, capture_like(seq, small_body))
    return out


@pytest.mark.parametrize("garment", ["skirt", "dress"])
def test_capture_like_is_one_closed_surface_of_one_topology(captures, garment) -> None:  # type: ignore[no-untyped-def]
    seq, cap = captures[garment]
    cloth = cap.clothing
    assert cloth.vertices.shape[0] == FRAMES and 9_000 < cloth.n_vertices < 10_100
    for k in (0, FRAMES - 1):  # one face list serves every frame: same closed surface
        topo = surface_topology(cloth.vertices[k], cloth.faces)
        assert topo["watertight"] and topo["components"] == 1, topo
        # genus 0 but for loops a hull closes where a hand rests on the garment (arm, hand,
        # dress, torso: the walking dress's two hands at its sides, genus 3 here)
        assert 0 <= topo["genus"] <= (0 if garment == "skirt" else 3), topo
    np.testing.assert_array_equal(cap.truth.pose, seq.body.pose)  # the truth is unchanged
    assert cap.made["hull_seconds"] > 0


@pytest.mark.parametrize("garment", ["skirt", "dress"])
def test_the_hem_is_closed_and_holds_both_thighs(captures, small_body, garment) -> None:  # type: ignore[no-untyped-def]
    """A vertical line between the legs enters the surface once, at the hem's closure."""
    seq, cap = captures[garment]
    names = small_body.joint_names
    dominant = small_body.dominant_joints()
    for k in (0, FRAMES - 1):
        body = cap.truth_vertices[k]
        garment_v = seq.clothing.vertices[k]
        hem = garment_v[:, 2].min()
        thighs = [body[[names[j] == f"upperleg01.{s}" for j in dominant]] for s in "LR"]
        mid = (thighs[0].mean(0) + thighs[1].mean(0)) / 2
        top = min(t[:, 2].max() for t in thighs) - 0.05  # below the crotch
        z = np.arange(body[:, 2].min(), top, 0.005)
        line = np.column_stack([np.full_like(z, mid[0]), np.full_like(z, mid[1]), z])
        inside = winding_inside(cap.clothing.vertices[k], cap.clothing.faces, line)
        assert not inside[0] and inside[-1]
        assert np.count_nonzero(np.diff(inside.astype(int))) == 1  # crosses the surface once
        closure = z[np.argmax(inside)]
        assert abs(closure - hem) < 0.05, (closure, hem)
        # both thighs, and the air between them above the closure, are inside
        for t in thighs:
            assert winding_inside(cap.clothing.vertices[k], cap.clothing.faces, t).mean() > 0.99
        assert _crossings(cap.clothing.vertices[k], cap.clothing.faces, mid, z[0], top) == 1
    # the open-hemmed capture of the same frame: the line meets no surface below the crotch
    open_hem = dressed_capture(seq, small_body)
    assert _crossings(open_hem.clothing.vertices[k], open_hem.clothing.faces, mid, z[0],
                      top) == 0


def _crossings(vertices: np.ndarray, faces: np.ndarray, at: np.ndarray, z0: float,
               z1: float) -> int:
    """Triangles the vertical segment at ``at``'s (x, y) from ``z0`` to ``z1`` passes through."""
    tri = vertices[faces]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    det = np.where(det == 0, np.nan, det)
    l0 = ((b[:, 1] - c[:, 1]) * (at[0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (at[1] - c[:, 1])) / det
    l1 = ((c[:, 1] - a[:, 1]) * (at[0] - c[:, 0]) + (a[:, 0] - c[:, 0]) * (at[1] - c[:, 1])) / det
    l2 = 1 - l0 - l1
    hit = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
    z = l0 * a[:, 2] + l1 * b[:, 2] + l2 * c[:, 2]
    return int((hit & (z > z0) & (z < z1)).sum())


@pytest.mark.parametrize("garment", ["skirt", "dress"])
def test_the_true_body_stays_inside_and_the_template_stretches_boundedly(
        captures, small_body, garment) -> None:  # type: ignore[no-untyped-def]
    seq, cap = captures[garment]
    cloth = cap.clothing
    names = small_body.joint_names
    hand = np.array([names[j].startswith(("finger", "metacarpal", "wrist"))
                     for j in small_body.dominant_joints()])
    inside = np.stack([winding_inside(cloth.vertices[k], cloth.faces, cap.truth_vertices[k])
                       for k in range(FRAMES)])
    # the hull holds the actor it was carved around, but for millimetres of fingertips and
    # toes the smoothing and the decimation round off
    assert inside[0, ~hand].mean() > 0.995, inside[0, ~hand].mean()
    assert inside[:, ~hand].mean(1).min() > 0.99, inside[:, ~hand].mean(1)
    assert inside[:, hand].mean(1).min() > 0.75, inside[:, hand].mean(1)  # fused fingertips
    # the membrane closing the hem stretches as the legs swing under it (the walking skirt's
    # worst frame: 1 % of its edges beyond 2.4x), the rest of the surface hardly at all
    stretch = edge_stretch(cloth.vertices, cloth.faces)
    assert np.median(np.abs(stretch - 1)) < 0.02
    assert np.percentile(stretch, 99, axis=1).max() < 3.0
    assert np.percentile(stretch, 1, axis=1).min() > 0.5
    assert (stretch.max(0) > 2.0).mean() < 0.05  # no region torn open
    assert stretch.max() < 15.0  # no vertex thrown off
    assert folded_faces(cloth.vertices, cloth.faces).max() < 0.01 * len(cloth.faces)
    # and every template vertex stays near the actor
    source = np.concatenate([cap.truth_vertices, seq.clothing.vertices], axis=1)
    tree = [cKDTree(source[k]).query(cloth.vertices[k])[0].max() for k in range(FRAMES)]
    assert max(tree) < tree[0] + 0.05, tree


def test_a_template_frame_outside_the_sequence_is_refused(captures, small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.errors import ValidationError

    seq, _ = captures["skirt"]
    with pytest.raises(ValidationError) as err:
        capture_like(seq, small_body, template_frame=FRAMES)
    assert err.value.field == "template_frame"  # type: ignore[attr-defined]


def test_the_open_frame_is_the_one_with_the_arms_away_from_the_actor(small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.known_truth import open_frame

    pose, trans = small_body.zero_pose(3)
    pose = pose.copy()
    left = small_body.joint_names.index("upperarm01.L")
    right = small_body.joint_names.index("upperarm01.R")
    pose[0, left, 1], pose[0, right, 1] = 0.8, -0.8  # arms down against the sides
    pose[2, left, 1], pose[2, right, 1] = -0.8, 0.8  # arms raised
    verts = small_body.posed_vertices({}, pose, trans)
    assert open_frame(verts, np.zeros((3, 0, 3)), small_body) == 2
    # a garment around the raised hands touches them: the rest pose is then the open one
    hands = np.array([n.startswith(("finger", "wrist")) for n in
                      np.asarray(small_body.joint_names)[small_body.dominant_joints()]])
    sleeve = np.repeat(verts[2][hands][None], 3, axis=0) + 0.01
    assert open_frame(verts, sleeve, small_body) == 1
