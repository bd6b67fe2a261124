"""The start of frame 0 on captures: the facing of a striding body."""

from __future__ import annotations

import numpy as np
import pytest

from clothlayer.estimation import facing_candidates
from clothlayer.estimation.start import INIT_YAW_OFFSETS


def _angle_off(yaws: np.ndarray, truth: float) -> np.ndarray:
    """Degrees from each yaw to ``truth`` (radians), in [0, 180]."""
    return np.abs(np.degrees(np.angle(np.exp(1j * (yaws - truth)))))


@pytest.mark.parametrize("yaw_deg", [0.0, 50.0, -130.0])
def test_a_long_stride_still_gets_a_candidate_along_its_facing(small_body,  # type: ignore[no-untyped-def]
                                                                yaw_deg: float) -> None:
    """A long stride spreads the legs along the facing, so the whole body is widest front to
    back; the chest's widest axis is still the shoulders, and its candidates include the
    true facing. Without them every candidate lies 60-90 degrees off."""
    names = small_body.joint_names
    pose, trans = small_body.zero_pose(1)
    pose = pose.copy()
    pose[0, 0, 2] = np.radians(yaw_deg)
    pose[0, names.index("upperleg01.L"), 0] = -1.0  # the left thigh forward
    pose[0, names.index("upperleg01.R"), 0] = 0.7  # the right thigh back
    pose[0, names.index("lowerleg01.R"), 0] = 0.5
    for side in "LR":  # the arms hang: A-pose arms would widen the shoulders' axis anyway
        pose[0, names.index(f"upperarm01.{side}"), 1] = 0.6 if side == "L" else -0.6
    points = small_body.posed_vertices({}, pose, trans)[0]
    truth = np.radians(yaw_deg)
    whole = facing_candidates(points, (0.0,))[:2]
    assert _angle_off(whole, truth).min() > 45.0  # the whole body's axis is the stride's
    yaws = facing_candidates(points, INIT_YAW_OFFSETS)
    assert len(yaws) == 4 * len(INIT_YAW_OFFSETS)
    assert _angle_off(yaws, truth).min() < 10.0


def test_an_upright_body_gets_one_axis_only(small_body) -> None:  # type: ignore[no-untyped-def]
    """Standing, the chest's axis is the whole body's: no extra candidates (each costs a
    frame-0 fit)."""
    points = small_body.posed_vertices({}, *small_body.zero_pose(1))[0]
    assert len(facing_candidates(points, INIT_YAW_OFFSETS)) == 2 * len(INIT_YAW_OFFSETS)
