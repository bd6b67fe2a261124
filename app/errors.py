"""The service's errors and the one place that turns every error into JSON.

Services raise :class:`AppError` subclasses (never FastAPI's ``HTTPException``), so a Celery task
can call the same service. Every answer that is not a success is
``{"error": "<code>", "detail": ...}``.
"""

from __future__ import annotations

import logging
from typing import Any

logger = logging.getLogger("clothlayer.app")


class AppError(Exception):
    """An error a caller can act on: an HTTP status, a stable code and a detail."""

    status_code = 400
    code = "bad_request"

    def __init__(self, detail: Any = None, *, headers: dict[str, str] | None = None) -> None:
        self.detail = detail if detail is not None else self.code.replace("_", " ")
        self.headers = headers or {}
        super().__init__(str(self.detail))


class Unauthorized(AppError):
    status_code = 401
    code = "unauthorized"


class Forbidden(AppError):
    """Used only where the caller may know the resource exists (its own studio, wrong role)."""

    status_code = 403
    code = "forbidden"


class NotFound(AppError):
    status_code = 404
    code = "not_found"


class Conflict(AppError):
    status_code = 409
    code = "conflict"


class Gone(AppError):
    status_code = 410
    code = "gone"


class PreconditionFailed(AppError):
    status_code = 412
    code = "precondition_failed"


class PayloadTooLarge(AppError):
    status_code = 413
    code = "payload_too_large"


class UnsupportedMediaType(AppError):
    status_code = 415
    code = "unsupported_media_type"


class InvalidRequest(AppError):
    status_code = 422
    code = "invalid_request"


class InvalidUpload(AppError):
    status_code = 400
    code = "invalid_upload"


class ChecksumMismatch(AppError):
    """tus checksum extension: the chunk did not match its ``Upload-Checksum``."""

    status_code = 460
    code = "checksum_mismatch"


class InvalidData(AppError):
    """The science core refused the data (a ``ClothlayerError``): file, frame, field, value."""

    status_code = 422
    code = "invalid_data"


class ServiceUnavailable(AppError):
    status_code = 503
    code = "service_unavailable"


def error_body(code: str, detail: Any) -> dict[str, Any]:
    return {"error": code, "detail": detail}


#: Every code the API can answer with, for the OpenAPI document.
ERROR_CODES: dict[int, list[str]] = {}
for _cls in (
    AppError, Unauthorized, Forbidden, NotFound, Conflict, Gone, PreconditionFailed,
    PayloadTooLarge, UnsupportedMediaType, InvalidRequest, InvalidUpload, ChecksumMismatch,
    InvalidData, ServiceUnavailable,
):
    ERROR_CODES.setdefault(_cls.status_code, []).append(_cls.code)
ERROR_CODES.setdefault(422, []).append("validation_error")
ERROR_CODES.setdefault(405, []).append("method_not_allowed")
ERROR_CODES.setdefault(500, []).append("internal_error")
