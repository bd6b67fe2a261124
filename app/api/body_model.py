"""``GET /v1/body-model``: what a synthesis request's motion and shape are written against."""

from __future__ import annotations

from fastapi import APIRouter, Query

from app.api.deps import CurrentPrincipal
from app.schemas import BodyModelRead
from app.services import body_model

router = APIRouter(tags=["models"])


@router.get("/v1/body-model", response_model=BodyModelRead)
def get_body_model(
    _principal: CurrentPrincipal,
    model: str = Query(default=body_model.DEFAULT_BODY_MODEL, max_length=200,
                       description="body model identifier, 'anny:<topology>'"),
) -> BodyModelRead:
    """Joint names in pose order, shape parameters with their ranges and the pose layout:
    ``motion.arrays.pose`` is ``(T, J, 3)`` rotation vectors in this joint order. A model
    version's own parameter ranges are in ``GET /v1/models/{name}/versions/{ref}``."""
    return BodyModelRead.model_validate(body_model.describe(model))
