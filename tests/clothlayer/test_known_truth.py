"""The known-truth test bed: captures whose clothing never lies inside the body they hide."""

from __future__ import annotations

import numpy as np

from clothlayer.estimation import vertex_normals
from clothlayer.known_truth import (
    dressed_capture,
    garment_bones,
    resolve_penetration,
    truth_outside,
)
from clothlayer.synthetic import generate_dataset, generate_sequence, make_garment


def _rest(small_body):  # type: ignore[no-untyped-def]
    verts = small_body.posed_vertices({}, *small_body.zero_pose(1))
    return verts, vertex_normals(verts, small_body.faces)


def test_resolve_penetration_moves_only_garment_inside_the_body(small_body) -> None:  # type: ignore[no-untyped-def]
    verts, normals = _rest(small_body)
    rng = np.random.default_rng(0)
    # thick parts only: a point 2 cm inside a finger is out of its other side
    names = small_body.joint_names
    dominant = small_body.dominant_joints()
    thick = np.flatnonzero([names[j].startswith(("spine", "upperleg", "pelvis"))
                            for j in dominant])
    pick = rng.choice(thick, 200, replace=False)
    depth = rng.uniform(-0.015, 0.015, 200)  # half inside the body, half outside
    garment = verts[:, pick] + depth[None, :, None] * normals[:, pick]
    far = verts[:, :20] + 0.3 * normals[:, :20]  # nowhere near: outside the reach
    out = resolve_penetration(np.concatenate([garment, far], 1), verts, normals,
                              clearance=0.004)
    moved = np.linalg.norm(out - np.concatenate([garment, far], 1), axis=-1)[0]
    inside = depth < 0.004
    # what was inside (or closer than the clearance) is now at least ~clearance out ...
    offset = np.einsum("vk,vk->v", out[0, :200] - verts[0, pick], normals[0, pick])
    assert (offset[inside] > 0.003).all(), offset[inside].min()
    assert moved[:200][inside].min() > 0
    # ... and nothing else moved
    np.testing.assert_array_equal(moved[:200][~inside], 0.0)
    np.testing.assert_array_equal(moved[200:], 0.0)


def test_skin_beside_a_garment_stays_in_the_capture(small_body) -> None:  # type: ignore[no-untyped-def]
    """A hand hanging beside the trousers is seen, not hidden because a garment is near."""
    ds = generate_dataset(n_sequences=1, n_frames=2, topology="notoes_collapse10pc",
                          garment="skirt")
    seq = ds.sequences[0]
    capture = dressed_capture(seq, small_body)
    truth = capture.truth_vertices
    skin = capture.clothing.vertices[:, : capture.clothing.n_vertices - seq.clothing.n_vertices]
    # every skin vertex is a true-body vertex pushed out by the skin offset
    from scipy.spatial import cKDTree

    d, _ = cKDTree(truth[0]).query(skin[0])
    assert d.max() < 0.0045
    # the head, the arms and the hands are outside a skirt: all of them are in the capture
    names = small_body.joint_names
    dominant = small_body.dominant_joints()
    upper = np.array([names[j].startswith(("head", "lowerarm", "wrist", "finger"))
                      for j in dominant])
    seen, _ = cKDTree(skin[0]).query(truth[0, upper])
    assert (seen < 0.0045).mean() > 0.98
    # and the true body lies inside the capture by the estimator's own measure
    assert truth_outside(capture).max() < 0.02


def test_truth_outside_sees_a_body_poking_out(small_body) -> None:  # type: ignore[no-untyped-def]
    ds = generate_dataset(n_sequences=1, n_frames=1, topology="notoes_collapse10pc",
                          garment="shirt")
    capture = dressed_capture(ds.sequences[0], small_body)
    before = truth_outside(capture)
    from dataclasses import replace

    # shrink the clothing towards the body's centre: the true body now pokes out of it
    c = capture.clothing.vertices
    centre = c.mean(1, keepdims=True)
    shrunk = replace(capture, clothing=replace(capture.clothing,
                                               vertices=centre + 0.9 * (c - centre)))
    assert truth_outside(shrunk)[0] > before[0] + 0.2


def test_garment_bones_are_the_bones_it_is_worn_on(small_body) -> None:  # type: ignore[no-untyped-def]
    skirt = garment_bones(make_garment(small_body, "skirt"), small_body)
    shirt = garment_bones(make_garment(small_body, "shirt"), small_body)
    assert {"pelvis.L", "pelvis.R", "upperleg01.L", "upperleg01.R"} <= skirt
    # a shirt covers the shoulders, though its vertices there follow the spine and arms most
    assert {"spine01", "upperarm01.L", "upperarm01.R", "clavicle.L", "shoulder01.R"} <= shirt
    # nothing of the arms under a skirt, nothing below the knee under either
    assert not any(b.startswith(("clavicle", "upperarm", "lowerarm", "wrist", "finger"))
                   for b in skirt)
    assert not any(b.startswith(("lowerleg", "foot", "lowerarm", "wrist")) for b in skirt | shirt)


def test_a_skirt_never_hides_the_hand_beside_it(shared_dir, small_body) -> None:  # type: ignore[no-untyped-def]
    """Under CMU clip 131_01 the skinned skirt's bell holds a hand on frame 0: skin
    the estimator would be asked to find without seeing it, where a real hand would lie on
    the skirt. With the bones the skirt is worn on, it stays in the capture."""
    from scipy.spatial import cKDTree

    from clothlayer.bvh import read_bvh

    motion = read_bvh(shared_dir / "data/motion/cmu/scaled_131_01.bvh", body=small_body)
    binding = make_garment(small_body, "skirt")
    seq = generate_sequence(small_body, binding, name="skirt", fps=30.0,
                            pose=motion.pose[:1], translation=motion.translation[:1]).sequence
    names = small_body.joint_names
    dominant = small_body.dominant_joints()
    hand = np.array([names[j].startswith(("lowerarm", "wrist", "finger", "metacarpal"))
                     for j in dominant])

    def seen(capture) -> np.ndarray:  # type: ignore[no-untyped-def]
        skin = capture.clothing.vertices[0, : capture.clothing.n_vertices - binding.n_vertices]
        return cKDTree(skin).query(capture.truth_vertices[0])[0] < 0.0045

    every_bone = seen(dressed_capture(seq, small_body))
    worn_on = seen(dressed_capture(seq, small_body,
                                   covers=garment_bones(binding, small_body)))
    assert (~every_bone[hand]).sum() > 20  # the case this guards: the bell hides the hand
    assert worn_on[hand].all()
    # ... and the skin of the bones it is worn on stays under it: the hips
    hips = np.array([names[j].startswith(("pelvis", "upperleg01")) for j in dominant])
    np.testing.assert_array_equal(worn_on[hips], every_bone[hips])
