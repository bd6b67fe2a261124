"""A Python client of the clothlayer HTTP API (httpx, and tuspy for resumable uploads).

It speaks to a server over HTTP only: nothing of ``app/`` or ``workers/`` is imported, and the
science core never imports this package (``import clothlayer`` stays free of web code).

- ``api``: :class:`Client`, one method per step of docs/api.md (upload, dataset, train,
  synthesize, download) and job waiting with a progress bar.
- ``upload``: tus uploads of files and folders, resumed from the server's offset through a
  small state file.
- ``errors``: :class:`ClothlayerAPIError` (``status``, ``error``, ``detail`` as the API sent
  them) and one subclass per error code; :class:`JobFailedError` with the job's error.

Example::

    from clothlayer.client import Client

    with Client("http://127.0.0.1:8000", "cl_...") as c:
        upload_id = c.upload("walk.zip")
"""

from clothlayer.client.api import DOWNLOAD_FORMATS, Client
from clothlayer.client.errors import (
    BadRequestError,
    ChecksumMismatchError,
    ClothlayerAPIError,
    ClothlayerClientError,
    ClothlayerConnectionError,
    ConflictError,
    ForbiddenError,
    GoneError,
    InvalidDataError,
    JobCancelledError,
    JobError,
    JobFailedError,
    JobTimeoutError,
    NotFoundError,
    PayloadTooLargeError,
    ServerError,
    UnauthorizedError,
    ValidationFailedError,
)
from clothlayer.client.upload import UploadResult, UploadState

__all__ = [
    "DOWNLOAD_FORMATS",
    "BadRequestError",
    "ChecksumMismatchError",
    "Client",
    "ClothlayerAPIError",
    "ClothlayerClientError",
    "ClothlayerConnectionError",
    "ConflictError",
    "ForbiddenError",
    "GoneError",
    "InvalidDataError",
    "JobCancelledError",
    "JobError",
    "JobFailedError",
    "JobTimeoutError",
    "NotFoundError",
    "PayloadTooLargeError",
    "ServerError",
    "UnauthorizedError",
    "UploadResult",
    "UploadState",
    "ValidationFailedError",
]
