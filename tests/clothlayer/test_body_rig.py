"""Anny's rig tables (clothlayer.body.anny_rig) are what the loaded model says, so the API's
``GET /v1/body-model`` can answer without loading it."""

from __future__ import annotations

from typing import Any

import pytest

from clothlayer.body.anny_rig import (
    JOINT_NAMES,
    JOINT_PARENTS,
    SHAPE_DEFAULT,
    SHAPE_PARAMETERS,
    SHAPE_RANGE,
    describe_body_model,
)
from clothlayer.errors import ValidationError
from tests.imports import modules_loaded


def test_tables_are_the_loaded_models(small_body: Any) -> None:
    assert list(JOINT_NAMES) == small_body.joint_names
    assert list(JOINT_PARENTS) == small_body.joint_parents.tolist()
    assert [p.name for p in SHAPE_PARAMETERS] == small_body.shape_names
    # a parent comes before its children: the order a pose array is chained in
    assert JOINT_PARENTS[0] == -1 and all(p < j for j, p in enumerate(JOINT_PARENTS) if j)


def test_descriptions_name_annys_anchors() -> None:
    from anny.models.model_data import PHENOTYPE_VARIATIONS

    ends = {"gender": ("male", "female"), "age": ("baby", "old"), "height": ("short", "tall"),
            "proportions": ("ideal", "uncommon")}
    for p in SHAPE_PARAMETERS:
        assert p.name in PHENOTYPE_VARIATIONS
        for word in ends.get(p.name, ()):
            assert word in p.description, (p.name, word)


def test_shape_range_is_what_the_body_accepts(small_body: Any) -> None:
    lo, hi = SHAPE_RANGE
    assert small_body.shape_vector({"height": lo, "weight": hi})[4] == lo
    assert small_body.shape_vector({})[0] == SHAPE_DEFAULT
    for bad in (lo - 1e-6, hi + 1e-6):
        with pytest.raises(ValidationError) as err:
            small_body.shape_vector({"age": bad})
        assert err.value.field == "shape.age"


def test_describe_body_model() -> None:
    d = describe_body_model()
    assert d["name"] == "anny:anny" and d["topology"] == "anny"
    assert d["pose"]["shape"] == ["T", len(JOINT_NAMES), 3]
    assert d["pose"]["representation"] == "rotation_vector" and d["pose"]["units"] == "radians"
    assert d["translation"]["shape"] == ["T", 3] and d["frame"]["up_axis"] == "z"
    assert [s["name"] for s in d["shape_parameters"]][:2] == ["gender", "age"]
    assert describe_body_model("anny:notoes")["joint_names"] == d["joint_names"]
    with pytest.raises(ValidationError) as err:
        describe_body_model("smpl:neutral")
    assert err.value.field == "body.model"


def test_describing_loads_no_torch() -> None:
    code = ("from clothlayer.body.anny_rig import describe_body_model;"
            "describe_body_model('anny:anny')")
    assert modules_loaded(code, ("torch", "anny", "warp")) == []
