"""The body model a synthesis request is written for: joints in pose order, shape parameters
and their ranges, the pose layout. Answered by the core's tables (no model loaded, no torch in
the web process)."""

from __future__ import annotations

from typing import Any

from app.errors import InvalidRequest
from clothlayer.errors import ValidationError

DEFAULT_BODY_MODEL = "anny:anny"


def describe(name: str = DEFAULT_BODY_MODEL) -> dict[str, Any]:
    """The description of ``name`` (``anny:<topology>``); an unknown one is a 422 naming
    ``model``."""
    from clothlayer.body.anny_model import TOPOLOGIES
    from clothlayer.body.anny_rig import describe_body_model

    try:
        return describe_body_model(name)
    except ValidationError as exc:
        raise InvalidRequest({
            "message": f"unknown body model {name!r}: expected 'anny:<topology>'",
            "field": "model", "value": name,
            "known": [f"anny:{t}" for t in TOPOLOGIES],
        }) from exc
