"""The synthesis API's walk (``motion.walk``) is the CLI's ``--walk``: the same options, the
same defaults (clothlayer.motion.WalkParameters). Refusals over HTTP are in the bad-input
corpus (``synth-walk-*``); the walk synthesized by the worker is checked in test_flow."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from app.schemas import MotionInput, WalkInput
from clothlayer.cli import build_parser
from clothlayer.motion import WalkParameters


def test_walk_options_are_walk_parameters_with_their_defaults() -> None:
    options = WalkInput().model_dump()
    assert options.pop("frames") == build_parser().parse_args(
        ["synthesize", "m", "--out", "x.glb"]).frames
    assert options == WalkParameters().to_dict()


def test_defaults_lie_inside_the_ranges_and_bounds_name_the_field() -> None:
    WalkInput.model_validate(WalkParameters().to_dict())
    for name, value in (("speed", 3.5), ("hip_amplitude", -0.1), ("frames", 0),
                        ("phase", 7.0), ("stride", 1.0)):
        with pytest.raises(ValidationError) as err:
            MotionInput.model_validate({"walk": {name: value}})
        assert err.value.errors()[0]["loc"] == ("walk", name)
