"""The client's typed errors, without a server: every error code of the API (app/errors.py)
becomes its class with the status, code and detail as sent; bodies that are not the API's
JSON still give a typed error by status; details read as one line. The live server's answers
are in test_client.py."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

from clothlayer.client import (
    BadRequestError,
    ChecksumMismatchError,
    Client,
    ClothlayerAPIError,
    ConflictError,
    ForbiddenError,
    GoneError,
    InvalidDataError,
    JobFailedError,
    NotFoundError,
    PayloadTooLargeError,
    ServerError,
    UnauthorizedError,
    ValidationFailedError,
)
from clothlayer.client.errors import ERROR_CLASSES, api_error, describe_detail

CODES = [
    (400, "invalid_upload", BadRequestError), (405, "method_not_allowed", BadRequestError),
    (412, "precondition_failed", BadRequestError),
    (415, "unsupported_media_type", BadRequestError), (401, "unauthorized", UnauthorizedError),
    (403, "forbidden", ForbiddenError), (404, "not_found", NotFoundError),
    (409, "conflict", ConflictError), (410, "gone", GoneError),
    (413, "payload_too_large", PayloadTooLargeError),
    (422, "validation_error", ValidationFailedError), (422, "invalid_data", InvalidDataError),
    (422, "invalid_request", InvalidDataError), (460, "checksum_mismatch", ChecksumMismatchError),
    (500, "internal_error", ServerError), (503, "service_unavailable", ServerError),
]


@pytest.mark.parametrize(("status", "code", "cls"), CODES)
def test_each_api_code_is_its_class(status: int, code: str, cls: type) -> None:
    detail = {"message": "refused", "field": "name", "value": "x y"}
    err = api_error(status, json.dumps({"error": code, "detail": detail}).encode(),
                    method="POST", url="http://h/v1/datasets")
    assert type(err) is cls and isinstance(err, ClothlayerAPIError)
    assert (err.status, err.error, err.detail) == (status, code, detail)
    assert str(err) == (f"POST http://h/v1/datasets: {status} {code}: refused "
                        "(field 'name', value 'x y')")


def test_the_app_codes_are_all_known() -> None:
    """A code added to app/errors.py without a class here would raise the bare base class."""
    from app.errors import ERROR_CODES

    known = {code for codes in ERROR_CODES.values() for code in codes}
    assert known <= set(ERROR_CLASSES), known - set(ERROR_CLASSES)


@pytest.mark.parametrize(("status", "body", "cls"), [
    (502, b"<html>bad gateway</html>", ServerError), (404, b"", NotFoundError),
    (418, b"{\"teapot\": true}", ClothlayerAPIError)])
def test_other_bodies_are_typed_by_status(status: int, body: bytes, cls: type) -> None:
    err = api_error(status, body)
    assert type(err) is cls and err.error == f"http_{status}"
    assert err.detail == (body.decode() or "(empty answer)")


def test_details_read_as_one_line() -> None:
    assert describe_detail([{"loc": ["body", "motion", "walk", "speed"], "msg": "too fast"},
                            {"loc": [], "msg": "and more"}]) == (
        "body.motion.walk.speed: too fast; and more")
    assert describe_detail({"problems": [{"message": "NaN", "file": "a.zip", "frame": 3},
                                         {"message": "empty", "file": "b.zip"}]}) == (
        "NaN (file 'a.zip', frame 3); empty (file 'b.zip')")
    assert describe_detail({"weird": 1}) == '{"weird": 1}'


def _mock(answers: dict[tuple[str, str], tuple[int, Any]]) -> httpx.MockTransport:
    def handle(request: httpx.Request) -> httpx.Response:
        status, body = answers[(request.method, request.url.path)]
        return httpx.Response(status, json=body)

    return httpx.MockTransport(handle)


def test_a_failed_ingest_job_and_a_conflict_through_the_client() -> None:
    job = {"id": "j1", "kind": "ingest", "state": "failed", "stage": "failed", "progress": 0,
           "error": {"code": "invalid_data", "message": "no frames", "file": "x.zip",
                     "field": "frames"}}
    transport = _mock({
        ("POST", "/v1/datasets"): (409, {"error": "conflict",
                                         "detail": "a dataset named 'x' already exists"}),
        ("POST", "/v1/datasets/d1/bundle"): (202, {"job": job, "dataset": {}}),
    })
    with Client("http://server", "cl_k", transport=transport, state_file=False,
                progress=False) as c:
        with pytest.raises(ConflictError, match="409 conflict: a dataset named 'x'"):
            c.create_dataset("x")
        with pytest.raises(JobFailedError) as failed:
            c.add_bundle("d1", "u1")
    assert (failed.value.error, failed.value.detail["field"]) == ("invalid_data", "frames")
    assert str(failed.value) == ("ingest job j1 failed: invalid_data: no frames "
                                 "(file 'x.zip', field 'frames')")
