"""Errors of the HTTP client: the API's answers, failed jobs and lost connections, typed.

Every answer of the API that is not a success is ``{"error": "<code>", "detail": ...}``
(docs/api.md); :func:`api_error` turns one into the :class:`ClothlayerAPIError` subclass of its
code, keeping the status, the code and the detail as the API sent them, so that a caller can
branch on the type (``except NotFoundError``) and still show what the server said.
"""

from __future__ import annotations

import json
from typing import Any


class ClothlayerClientError(Exception):
    """Base class of everything :mod:`clothlayer.client` raises."""


class ClothlayerConnectionError(ClothlayerClientError):
    """The server could not be reached or the connection dropped (no answer to parse)."""


class ClothlayerAPIError(ClothlayerClientError):
    """A 4xx or 5xx answer of the API.

    Parameters
    ----------
    status : int
        The HTTP status code.
    error : str
        The API's error code (``not_found``, ``validation_error``...); ``http_<status>`` when the
        body was not the API's error JSON (a proxy's HTML page, say).
    detail : Any
        The API's ``detail``: a sentence, or a dict naming the ``field``, ``file``, ``frame``,
        or for ``validation_error`` a list of ``{"loc": [...], "msg": ...}``.
    method, url : str, optional
        The request that was answered so, for the message.
    """

    def __init__(self, status: int, error: str, detail: Any, *, method: str = "",
                 url: str = "") -> None:
        self.status = status
        self.error = error
        self.detail = detail
        self.method = method
        self.url = url
        super().__init__(self._render())

    def _render(self) -> str:
        where = f"{self.method} {self.url}: ".lstrip() if self.method or self.url else ""
        return f"{where}{self.status} {self.error}: {describe_detail(self.detail)}"


class BadRequestError(ClothlayerAPIError):
    """A request the server cannot take as sent: 400 (``invalid_upload``: a tus header is
    missing or wrong), 405 (``method_not_allowed``), 412 (``precondition_failed``: no
    ``Tus-Resumable``), 415 (``unsupported_media_type``). The client's own requests never
    earn them; a proxy rewriting requests might."""


class UnauthorizedError(ClothlayerAPIError):
    """401: no key, or a key that is unknown or revoked."""


class ForbiddenError(ClothlayerAPIError):
    """403: the key's role may not do this."""


class NotFoundError(ClothlayerAPIError):
    """404: no such upload, dataset, model, version, job or result (in the key's studio)."""


class ConflictError(ClothlayerAPIError):
    """409: the resource is not in a state that allows it (an unfinished upload, an offset
    that does not match)."""


class GoneError(ClothlayerAPIError):
    """410: the upload expired."""


class PayloadTooLargeError(ClothlayerAPIError):
    """413: over the server's size limit (``Tus-Max-Size``)."""


class ValidationFailedError(ClothlayerAPIError):
    """422 ``validation_error``: the request's JSON does not fit the schema; ``detail`` lists
    ``loc``/``msg`` per problem."""


class InvalidDataError(ClothlayerAPIError):
    """422 ``invalid_data`` / ``invalid_request``: the data was refused; ``detail`` names the
    ``file``, ``frame``, ``field``, or ``problems`` per sequence."""


class ChecksumMismatchError(ClothlayerAPIError):
    """460: an uploaded chunk did not match its checksum; the server kept what came before."""


class ServerError(ClothlayerAPIError):
    """5xx: the server failed (``internal_error``) or is not ready (``service_unavailable``)."""


class JobError(ClothlayerClientError):
    """A job that did not succeed.

    Parameters
    ----------
    job : dict
        The job as ``GET /v1/jobs/<id>`` answered it (``state``, ``stage``, ``error``...).
    """

    def __init__(self, job: dict[str, Any], message: str) -> None:
        self.job = job
        self.job_id = str(job.get("id", ""))
        self.state = str(job.get("state", ""))
        error = job.get("error") or {}
        #: the job's error code (``invalid_data``...) and the rest of its error, as the API's
        #: errors carry them
        self.error = str(error.get("code", self.state)) if isinstance(error, dict) else self.state
        self.detail: Any = ({k: v for k, v in error.items() if k != "code"}
                            if isinstance(error, dict) else error)
        super().__init__(message)


class JobFailedError(JobError):
    """The job ended ``failed``; ``error`` and ``detail`` are the job's error."""

    def __init__(self, job: dict[str, Any]) -> None:
        super().__init__(job, "")
        self.args = (f"{job.get('kind', 'job')} job {self.job_id} failed: {self.error}: "
                     f"{describe_detail(self.detail)}",)


class JobCancelledError(JobError):
    """The job ended ``cancelled``."""

    def __init__(self, job: dict[str, Any]) -> None:
        super().__init__(job, f"{job.get('kind', 'job')} job {job.get('id')} was cancelled")


class JobTimeoutError(JobError, TimeoutError):
    """The job had not finished when the caller stopped waiting; it goes on running."""

    def __init__(self, job: dict[str, Any], seconds: float) -> None:
        super().__init__(job, f"{job.get('kind', 'job')} job {job.get('id')} still "
                              f"{job.get('state')} (stage {job.get('stage') or '?'!r}, "
                              f"{100 * float(job.get('progress') or 0):.0f} %) after "
                              f"{seconds:g} s; it goes on running on the server")


#: The API's error codes (app/errors.py) and the class each is raised as.
ERROR_CLASSES: dict[str, type[ClothlayerAPIError]] = {
    "bad_request": BadRequestError,
    "invalid_upload": BadRequestError,
    "method_not_allowed": BadRequestError,
    "precondition_failed": BadRequestError,
    "unsupported_media_type": BadRequestError,
    "unauthorized": UnauthorizedError,
    "forbidden": ForbiddenError,
    "not_found": NotFoundError,
    "conflict": ConflictError,
    "gone": GoneError,
    "payload_too_large": PayloadTooLargeError,
    "validation_error": ValidationFailedError,
    "invalid_request": InvalidDataError,
    "invalid_data": InvalidDataError,
    "checksum_mismatch": ChecksumMismatchError,
    "internal_error": ServerError,
    "service_unavailable": ServerError,
}
#: Answers whose body is not the API's error JSON, by status.
STATUS_CLASSES: dict[int, type[ClothlayerAPIError]] = {
    400: BadRequestError, 401: UnauthorizedError, 403: ForbiddenError, 404: NotFoundError,
    405: BadRequestError, 409: ConflictError, 410: GoneError, 412: BadRequestError,
    413: PayloadTooLargeError, 415: BadRequestError, 422: InvalidDataError,
    460: ChecksumMismatchError,
}


def api_error(status: int, body: bytes | str | None, *, method: str = "", url: str = ""
              ) -> ClothlayerAPIError:
    """The typed error of an answer with ``status`` and ``body``.

    Parameters
    ----------
    status : int
        HTTP status, 400 or more.
    body : bytes or str or None
        The answer's body: the API's ``{"error", "detail"}`` JSON, or anything else (then the
        error is ``http_<status>`` and ``detail`` the body's first 500 characters).
    method, url : str, optional
        The request, for the message.
    """
    text = body.decode("utf-8", "replace") if isinstance(body, bytes) else (body or "")
    try:
        parsed = json.loads(text) if text else None
    except ValueError:
        parsed = None
    if isinstance(parsed, dict) and isinstance(parsed.get("error"), str) and "detail" in parsed:
        code, detail = parsed["error"], parsed["detail"]
        cls = ERROR_CLASSES.get(code) or _by_status(status)
    else:
        code, detail = f"http_{status}", text[:500] or "(empty answer)"
        cls = _by_status(status)
    return cls(status, code, detail, method=method, url=url)


def _by_status(status: int) -> type[ClothlayerAPIError]:
    if status >= 500:
        return ServerError
    return STATUS_CLASSES.get(status, ClothlayerAPIError)


def describe_detail(detail: Any) -> str:
    """The API's ``detail`` as one line: a sentence, ``field: message`` pairs or
    ``loc: msg`` for schema errors."""
    if isinstance(detail, str):
        return detail
    if isinstance(detail, list):
        parts = []
        for item in detail:
            if isinstance(item, dict) and "msg" in item:
                loc = ".".join(str(p) for p in item.get("loc", ()))
                parts.append(f"{loc}: {item['msg']}" if loc else str(item["msg"]))
            else:
                parts.append(describe_detail(item))
        return "; ".join(parts)
    if isinstance(detail, dict):
        if "problems" in detail and isinstance(detail["problems"], list):
            return "; ".join(describe_detail(p) for p in detail["problems"])
        message = detail.get("message")
        where = [f"{k} {detail[k]!r}" for k in ("file", "frame", "field", "value")
                 if detail.get(k) is not None]
        if message is not None:
            return f"{message}" + (f" ({', '.join(where)})" if where else "")
        return json.dumps(detail, default=str)[:500]
    return str(detail)
