"""Body estimation under clothing against a known Anny body (small topology, CI-fast)."""

from __future__ import annotations

import numpy as np
import pytest

from clothlayer.estimation import EstimationOptions, estimate_body, vertex_normals
from clothlayer.known_truth import dressed_capture, joint_positions
from clothlayer.synthetic import generate_dataset

#: Issue targets: mean body vertex error under tight clothing and under a wide skirt (mm).
TARGET_MM = {"shirt": 20.0, "skirt": 35.0}


@pytest.mark.parametrize("garment", ["shirt", "skirt"])
def test_estimate_meets_targets(small_body, garment: str) -> None:  # type: ignore[no-untyped-def]
    ds = generate_dataset(n_sequences=1, n_frames=8, topology="notoes_collapse10pc",
                          garment=garment)
    capture = dressed_capture(ds.sequences[0], small_body)
    lines: list[str] = []
    est = estimate_body(capture.clothing, small_body,
                        EstimationOptions(init_iterations=80, track_iterations=30,
                                          refine_iterations=80), progress=lines.append)
    err = np.linalg.norm(est.vertices - capture.truth_vertices, axis=-1) * 1000
    truth = capture.truth
    joints = np.linalg.norm(
        joint_positions(small_body, truth.shape, truth.pose, truth.translation)
        - joint_positions(small_body, est.body.shape, est.body.pose, est.body.translation),
        axis=-1) * 1000
    print(f"{garment}: vertex {err.mean():.1f} mm, joints {joints.mean():.1f} mm, outside "
          f"{100 * est.outside_fraction.max():.2f} % (max), {est.seconds:.1f} s")
    assert err.mean() < TARGET_MM[garment]
    assert est.body.pose is not None and est.body.pose.shape == (8, small_body.n_joints, 3)
    assert any(line.startswith("done") for line in lines)
    # The bound: never more than 5 mm outside on more than 2 % of the body's vertices.
    assert est.outside_fraction.mean() <= 0.02, est.outside_fraction
    # ... on every frame: the containment pass pulls the frames the tracker let drift back in
    # (under the skirt the last frames reached 2.3-2.8 % before it: head and feet)
    assert (est.outside_fraction <= 0.02).all(), est.outside_fraction
    assert any(line.startswith("containment") for line in lines) or \
        est.outside_fraction.max() <= EstimationOptions().contain_target


def test_normals_point_outward_on_open_and_closed_meshes(small_body) -> None:  # type: ignore[no-untyped-def]
    rest = small_body.posed_vertices({}, *small_body.zero_pose(1))
    n = vertex_normals(rest, small_body.faces)
    centre = rest[0].mean(0)
    assert (np.einsum("vk,vk->v", rest[0] - centre, n[0]) > 0).mean() > 0.6
    flipped = vertex_normals(rest, small_body.faces[:, ::-1])
    np.testing.assert_allclose(flipped, n, atol=1e-12)
