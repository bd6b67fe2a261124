"""Estimation options from a request: typed by their defaults, refused by name."""

from __future__ import annotations

from typing import Any

import pytest

from app.services.datasets import estimation_options
from clothlayer.errors import ValidationError


def test_options_are_converted_and_stages_can_be_switched_off() -> None:
    o = estimation_options({"anchor_iterations": 0, "contain_iterations": 0, "arm_iterations": 0,
                            "arm_sigma": 0.05, "arm_back": 0, "arm_starts": False,
                            "arm_inside": 0, "arm_keep": 0.5, "carry_neighbours": 0,
                            "carry_sigma": 0.02,
                            "normal_check": False, "init_yaw_offsets": [-30, 0, 30],
                            "init_pitches": [0, -5, 15], "arm_shrugs": [],
                            "smooth_learning_rate": 0.02, "weights": {"outside": 40, "extent": 0.5},
                            "leg_starts": False, "lowpass_frames": 0,
                            "contain_temporal_scale": 1})
    assert o.anchor_iterations == 0 and o.contain_iterations == 0 and o.normal_check is False
    assert o.arm_iterations == 0 and o.arm_sigma == 0.05 and o.arm_back == 0.0
    assert o.arm_starts is False and o.arm_inside == 0.0 and o.arm_keep == 0.5
    assert o.carry_neighbours == 0 and o.carry_sigma == 0.02
    assert o.init_yaw_offsets == (-30.0, 0.0, 30.0)
    assert o.init_pitches == (0.0, -5.0, 15.0)
    assert o.arm_shrugs == ()  # no extra clavicle starts
    assert o.leg_starts is False and o.lowpass_frames == 0
    assert o.contain_temporal_scale == 1.0 and isinstance(o.contain_temporal_scale, float)
    assert o.weights["outside"] == 40 and o.weights["tight"] == 1.0  # merged into the defaults
    assert o.weights["extent"] == 0.5  # every weight of the protocol may be set (issue 22)


def test_the_ingest_job_runs_the_reports_protocol() -> None:
    """No request options: EstimationOptions' defaults, which the crane and known-truth reports
    run too (they used to override five options and two weights)."""
    from clothlayer.estimation import EstimationOptions

    assert estimation_options({}) == EstimationOptions()
    assert estimation_options({}).weights["extent"] > 0


@pytest.mark.parametrize(("values", "field"), [
    ({"track_iterations": 0}, "estimation.track_iterations"),
    ({"anchor_iterations": -1}, "estimation.anchor_iterations"),
    ({"anchor_iterations": True}, "estimation.anchor_iterations"),
    ({"normal_check": "yes"}, "estimation.normal_check"),
    ({"init_yaw_offsets": []}, "estimation.init_yaw_offsets"),
    ({"init_yaw_offsets": [0, float("nan")]}, "estimation.init_yaw_offsets"),
    ({"init_pitches": [0, 60]}, "estimation.init_pitches"),
    ({"arm_shrugs": [120]}, "estimation.arm_shrugs"),
    ({"arm_shrugs": 25}, "estimation.arm_shrugs"),
    ({"learning_rate": float("inf")}, "estimation.learning_rate"),
    ({"arm_sigma": 0}, "estimation.arm_sigma"),
    ({"arm_back": -1}, "estimation.arm_back"),
    ({"arm_starts": 1}, "estimation.arm_starts"),
    ({"arm_inside": -0.5}, "estimation.arm_inside"),
    ({"arm_keep": float("nan")}, "estimation.arm_keep"),
    ({"carry_neighbours": 2.5}, "estimation.carry_neighbours"),
    ({"carry_rigid": 0}, "estimation.carry_rigid"),
    ({"weights": {"carry": -1}}, "estimation.weights"),
    ({"frame0_learning_rate": "slow"}, "estimation.frame0_learning_rate"),
    ({"arm_iterations": -5}, "estimation.arm_iterations"),
    ({"track_learning_rate": "fast"}, "estimation.track_learning_rate"),
    ({"smooth_learning_rate": -0.1}, "estimation.smooth_learning_rate"),
    ({"weights": {"outside": -1}}, "estimation.weights"),
    ({"leg_starts": "yes"}, "estimation.leg_starts"),
    ({"lowpass_frames": -3}, "estimation.lowpass_frames"),
    ({"lowpass_frames": 4.5}, "estimation.lowpass_frames"),
    ({"contain_temporal_scale": -1.0}, "estimation.contain_temporal_scale"),
    ({"bogus": 1}, "estimation.bogus"),
])
def test_bad_options_are_refused_by_name(values: dict[str, Any], field: str) -> None:
    with pytest.raises(ValidationError) as info:
        estimation_options(values)
    assert info.value.field == field
