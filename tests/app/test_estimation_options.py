"""Estimation options from a request: typed by their defaults, refused by name."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from app.services.datasets import estimation_options
from clothlayer.errors import ValidationError


def test_options_are_converted() -> None:
    o = estimation_options({"init_iterations": 40, "track_iterations": 5, "refine_iterations": 1,
                            "threads": 1, "margin": 0, "hand_weight": 1, "lowpass_frames": 0})
    assert (o.init_iterations, o.track_iterations, o.refine_iterations, o.threads) == (40, 5, 1, 1)
    assert o.margin == 0.0 and isinstance(o.margin, float)
    assert o.hand_weight == 1.0 and isinstance(o.hand_weight, float)
    assert o.lowpass_frames == 0  # 0 (and 1): no low-pass


def test_the_ingest_job_runs_the_reports_protocol() -> None:
    """No request options: EstimationOptions' defaults, which the crane and known-truth reports
    run too."""
    from clothlayer.estimation import EstimationOptions

    assert estimation_options({}) == EstimationOptions()


def test_a_user_sets_only_the_documented_options() -> None:
    """The options a studio engineer may set: resources, effort, clothing thickness, hands and
    capture noise; every other value of the estimation is a constant."""
    from clothlayer.estimation import EstimationOptions

    assert {f.name for f in dataclasses.fields(EstimationOptions)} == {
        "threads", "init_iterations", "track_iterations", "refine_iterations", "margin",
        "hand_weight", "lowpass_frames"}


@pytest.mark.parametrize(("values", "field"), [
    ({"init_iterations": 0}, "estimation.init_iterations"),
    ({"init_iterations": 2.5}, "estimation.init_iterations"),
    ({"track_iterations": 0}, "estimation.track_iterations"),
    ({"track_iterations": True}, "estimation.track_iterations"),
    ({"refine_iterations": -1}, "estimation.refine_iterations"),
    ({"refine_iterations": "60"}, "estimation.refine_iterations"),
    ({"threads": 0}, "estimation.threads"),
    ({"margin": -0.001}, "estimation.margin"),
    ({"margin": float("inf")}, "estimation.margin"),
    ({"margin": "thick"}, "estimation.margin"),
    ({"hand_weight": float("nan")}, "estimation.hand_weight"),
    ({"hand_weight": -1}, "estimation.hand_weight"),
    ({"hand_weight": True}, "estimation.hand_weight"),
    ({"lowpass_frames": -3}, "estimation.lowpass_frames"),
    ({"lowpass_frames": 4.5}, "estimation.lowpass_frames"),
    ({"bogus": 1}, "estimation.bogus"),
    # constants of the estimation, no longer options: refused by name
    ({"weights": {"outside": 40}}, "estimation.weights"),
    ({"learning_rate": 0.01}, "estimation.learning_rate"),
    ({"nn_every": 1}, "estimation.nn_every"),
    ({"key_frames": 8}, "estimation.key_frames"),
    ({"chunk": 24}, "estimation.chunk"),
    ({"anchor_iterations": 0}, "estimation.anchor_iterations"),
    ({"arm_iterations": 0}, "estimation.arm_iterations"),
    ({"contain_iterations": 0}, "estimation.contain_iterations"),
    ({"carry_neighbours": 0}, "estimation.carry_neighbours"),
    ({"leg_starts": False}, "estimation.leg_starts"),
    ({"normal_check": False}, "estimation.normal_check"),
    ({"winding_inside": 0}, "estimation.winding_inside"),
    ({"init_yaw_offsets": [0]}, "estimation.init_yaw_offsets"),
    ({"extent_gap": 0.05}, "estimation.extent_gap"),
    ({"smooth_learning_rate": 0.02}, "estimation.smooth_learning_rate"),
])
def test_bad_options_are_refused_by_name(values: dict[str, Any], field: str) -> None:
    with pytest.raises(ValidationError) as info:
        estimation_options(values)
    assert info.value.field == field
