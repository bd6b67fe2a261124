"""Garment vertices inside the body are moved out, with their neighbours (issue 20, item 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clothlayer.association import vertex_normals
from clothlayer.body import load_body_model
from clothlayer.body.skinning import skin
from clothlayer.constants import COLLISION_MARGIN_M
from clothlayer.model import ClothingModel
from clothlayer.motion import WalkParameters, read_bvh, resample_motion, walk
from clothlayer.simulation import edge_lengths, unique_edges
from clothlayer.synthesis import collision, synthesize
from clothlayer.synthesis.bounds import soft_clamp
from clothlayer.synthesis.collision import BodySurface, push_out
from tests.conftest import SHARED


def _shell(small_body, frames: int = 3):  # type: ignore[no-untyped-def]
    """The posed body and a garment made of the body's own mesh 1 cm above it, with a patch of
    the belly sunk 2 cm below the skin: 3 cm of push over a few rings."""
    rng = np.random.default_rng(0)
    pose = rng.normal(0.0, 0.05, (frames, small_body.n_joints, 3))
    transforms = small_body.joint_transforms({}, pose, np.zeros((frames, 3)))
    body = skin(small_body.skinning_weights, transforms, small_body.rest_vertices({}))
    normals = np.stack([vertex_normals(b, small_body.faces) for b in body])
    front = body[0] @ np.array([0.0, 1.0, 0.0])  # a patch: the vertices furthest forward ...
    centre = body[0][np.argmax(front)]
    patch = np.linalg.norm(body[0] - centre, axis=1) < 0.06  # ... and 6 cm around
    lift = np.where(patch, -0.02, 0.01)
    return body, body + lift[None, :, None] * normals, patch, body + 0.01 * normals


def test_a_garment_pushed_into_the_body_comes_out_without_tearing(small_body) -> None:  # type: ignore[no-untyped-def]
    body, garment, patch, rest = _shell(small_body)
    surface = BodySurface(body, small_body.faces)
    before = surface.query(garment)
    assert before.depth_mm.max() > 15.0 and (before.depth_mm[:, patch] > 0).mean() > 0.9
    out, after = push_out(garment, small_body.faces, surface)
    assert after.depth_mm.max() <= 0.05  # float32 queries
    # the sunk patch sits at the margin above the body
    np.testing.assert_allclose(after.signed_distance[:, patch].mean(), COLLISION_MARGIN_M,
                               atol=2e-3)
    # vertices far from any that was inside do not move (the 1 cm shell is inside the body
    # here and there too: between fingers, at the crotch); the neighbours follow smoothly
    moved = np.linalg.norm(out - garment, axis=-1)
    for t in range(len(body)):
        was_inside = garment[t][before.depth_mm[t] > 0]
        gap = np.linalg.norm(garment[t][:, None] - was_inside[None], axis=-1).min(axis=1)
        assert moved[t, gap > 0.3].max() < 5e-4  # 4 rings of this coarse mesh: ~16 cm
        assert moved[t, patch].min() > 0.02
    # against the garment before it sank (the 1 cm shell), the edges in and around the patch are
    # back near their length
    edges = unique_edges(small_body.faces)
    around = patch[edges].any(axis=1)
    ratio = (edge_lengths(out, edges) / edge_lengths(rest, edges))[:, around]
    assert ratio.max() < 1.3 and ratio.min() > 0.6, (ratio.min(), ratio.max())


def test_a_garment_outside_is_left_alone(small_body) -> None:  # type: ignore[no-untyped-def]
    """The patch lifted back to 1 cm: it is not touched."""
    body, garment, patch, _ = _shell(small_body, frames=2)
    lifted = garment.copy()
    normals = np.stack([vertex_normals(b, small_body.faces) for b in body])
    lifted[:, patch] = body[:, patch] + 0.01 * normals[:, patch]
    surface = BodySurface(body, small_body.faces)
    inside = surface.query(lifted).depth_mm > 0
    out, after = push_out(lifted, small_body.faces, surface)
    assert after.depth_mm.max() <= 0.05
    np.testing.assert_array_equal(out[:, patch], lifted[:, patch])
    assert inside.mean() < 0.05  # a few shell vertices between fingers, at the crotch


def test_soft_clamp_is_the_identity_inside_and_bounded_outside() -> None:
    x = np.linspace(-10.0, 10.0, 2001)[:, None]
    y = soft_clamp(x, np.array([-1.0]), np.array([2.0]), np.array([0.3]))
    inside = (x >= -1.0) & (x <= 2.0)
    np.testing.assert_array_equal(y[inside], x[inside])
    assert y.min() >= -1.3 and y.max() <= 2.3
    assert (np.diff(y[:, 0]) >= 0).all()  # monotone
    eps = 1e-6  # no kink at the edges: the slope is 1 on both sides
    edges = np.array([[-1.0 - eps], [-1.0 + eps], [2.0 - eps], [2.0 + eps]])
    y_edges = soft_clamp(edges, np.array([-1.0]), np.array([2.0]), np.array([0.3]))
    np.testing.assert_allclose(y_edges - edges, 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def skirt_model(walk_model: ClothingModel) -> ClothingModel:
    """A skirt trained on four procedural walks (the quality bench's): conftest's
    ``walk_model``, the same training test_pipeline's tests use, made once per session."""
    return walk_model


def _motions(body, shared: Path, frames: int = 150) -> dict[str, tuple[np.ndarray, np.ndarray]]:  # type: ignore[no-untyped-def]
    motions = {"walk": walk(body.joint_names, frames, 30.0, WalkParameters(speed=1.1, phase=1.0))}
    clip = shared / "data/motion/cmu/scaled_131_01.bvh"
    if clip.is_file():  # fast, and far from the training walks: the free network sinks the skirt
        bvh = resample_motion(read_bvh(clip.read_bytes()), 30.0)
        motions["CMU 131_01"] = (bvh.pose[:frames], bvh.translation[:frames])
    return motions


def test_the_two_pass_inside_test_equals_the_full_one(skirt_model: ClothingModel,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Same vertices inside, same depths, same closest points and the same push, on a walk and
    on a CMU clip where many vertices penetrate (and where, on frames 89-99, warp's sign
    differs between neighbouring vertices on one side of the body); vertices left out are
    truly further than the lower bound they get. Also a few frames at a time, so that the
    vertices of lone parts found in earlier frames are probed in later ones."""
    body = load_body_model(skirt_model.body_model)
    edges = unique_edges(skirt_model.faces)
    for name, (pose, trans) in _motions(body, SHARED).items():
        result = synthesize(skirt_model, pose=pose, translation=trans, extrapolation="free",
                            resolve_collisions=False, include_body=True)
        assert result.body is not None
        garment = result.clothing.vertices
        surface = BodySurface(result.body.vertices, body.faces)
        full, fast = surface.query(garment), surface.query(garment, edges=edges)
        inside = full.signed_distance < 0
        if name != "walk":
            assert inside.mean() > 0.01, inside.mean()  # a test with something to find
        np.testing.assert_array_equal(fast.signed_distance < 0, inside, err_msg=name)
        np.testing.assert_array_equal(fast.depth_mm, full.depth_mm, err_msg=name)
        sought = ~np.isnan(fast.nearest[..., 0])
        assert sought[inside].all(), name
        if name == "walk":  # nothing inside: nearly every vertex proved outside without it
            assert sought.mean() < 0.1, sought.mean()
        np.testing.assert_array_equal(fast.nearest[sought], full.nearest[sought], err_msg=name)
        np.testing.assert_array_equal(fast.outward[sought], full.outward[sought], err_msg=name)
        assert (full.signed_distance[~sought] >= fast.signed_distance[~sought]).all(), name
        with monkeypatch.context() as patch:
            patch.setattr(collision, "_PRETEST_CHUNK", 7 * max(len(edges), garment.shape[1]))
            chunked = surface.query(garment, edges=edges)
        np.testing.assert_array_equal(chunked.depth_mm, full.depth_mm, err_msg=name)
        sought = ~np.isnan(chunked.nearest[..., 0])
        assert sought[inside].all(), name
        np.testing.assert_array_equal(chunked.nearest[sought], full.nearest[sought],
                                      err_msg=name)
        assert (full.signed_distance[~sought] >= chunked.signed_distance[~sought]).all(), name
        out_full, after_full = push_out(garment, skirt_model.faces, surface, pretest=False)
        out_fast, after_fast = push_out(garment, skirt_model.faces, surface)
        np.testing.assert_array_equal(out_fast, out_full, err_msg=name)
        np.testing.assert_array_equal(after_fast.depth_mm, after_full.depth_mm, err_msg=name)


def test_warp_prints_nothing_on_stdout_when_synthesis_starts_it() -> None:
    # a CLI's stdout carries its result: warp's banner there (its INFO messages; warp 1.19
    # ignores the config.quiet this code used to set) broke output piped to another program
    import subprocess
    import sys

    script = ("from clothlayer.synthesis.collision import _closest_kernel\n"
              "_closest_kernel()\n"
              "import warp as wp\n"
              "wp.zeros(3, dtype=float, device='cpu')\n"
              "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, timeout=300)
    assert out.stdout == "ok\n", out.stdout
