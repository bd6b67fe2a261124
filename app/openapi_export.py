"""Export the app's OpenAPI document: ``python -m app.openapi_export > openapi.yaml``.

Every error response is documented with the one error schema ``{"error", "detail"}``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

ERROR_SCHEMA = {
    "title": "Error",
    "type": "object",
    "required": ["error", "detail"],
    "properties": {
        "error": {"type": "string", "description": "stable code, e.g. not_found, invalid_data"},
        "detail": {"description": "what went wrong; for invalid_data: message, file, frame, "
                                  "field, value (or a list of problems)"},
    },
}
#: Statuses particular to some operations, by (method, path): each one documented where it occurs.
_TUS = {"412": "Tus-Resumable: 1.0.0 missing or another version",
        "400": "a tus header is malformed (Upload-Length, Upload-Offset, Upload-Metadata, "
               "Upload-Checksum)"}
_UPLOAD_IN = {"409": "an upload named in the request is not complete",
              "410": "an upload named in the request has expired"}
_PARTICULAR: dict[tuple[str, str], dict[str, str]] = {
    ("post", "/v1/studios"): {"403": "a member key (studios are created by admins)",
                              "409": "a studio of that name exists"},
    ("post", "/v1/studios/{studio_id}/keys"): {"403": "a member key asking for an admin key"},
    ("delete", "/v1/keys/{key_id}"): {"409": "a key cannot revoke itself"},
    ("post", "/v1/datasets"): {"409": "a dataset of that name exists"},
    ("post", "/v1/datasets/simulated"): {"409": "a dataset of that name exists", **_UPLOAD_IN},
    ("post", "/v1/datasets/{dataset_id}/sequences"): {
        "409": "sequence names already used, or an upload is not complete",
        "410": _UPLOAD_IN["410"]},
    ("post", "/v1/datasets/{dataset_id}/bundle"): _UPLOAD_IN,
    ("post", "/v1/models/{name}/versions"): {"409": "the dataset has no ingested sequence"},
    ("post", "/v1/models/{name}/versions/{ref}/synthesize"): {
        "409": "the BVH upload is not complete, or the sequence has no canonical arrays",
        "410": _UPLOAD_IN["410"]},
    ("post", "/v1/jobs/{job_id}/cancel"): {"409": "the job has already finished"},
    ("post", "/v1/uploads"): {**_TUS, "413": "Upload-Length over Tus-Max-Size, or a "
                              "creation-with-upload body longer than Upload-Length",
                              "460": "creation-with-upload: the body does not match "
                              "Upload-Checksum"},
    ("head", "/v1/uploads/{upload_id}"): {**_TUS, "410": "the upload has expired"},
    ("patch", "/v1/uploads/{upload_id}"): {
        **_TUS, "410": "the upload has expired", "413": "the chunk goes past Upload-Length",
        "415": "Content-Type is not application/offset+octet-stream"},
    ("delete", "/v1/uploads/{upload_id}"): _TUS,
    ("get", "/v1/uploads/{upload_id}"): {"410": "the upload has expired"},
}
_COMMON = {
    "401": "missing, unknown or revoked API key",
    "404": "not found (also: belongs to another studio)",
    "422": "invalid request body or data (validation_error, invalid_request, invalid_data)",
    "500": "internal error",
}


def openapi_document() -> dict[str, Any]:
    from app.errors import ERROR_CODES
    from app.main import create_app
    from app.runtime import Runtime
    from app.settings import Settings

    with tempfile.TemporaryDirectory() as tmp:
        app = create_app(Runtime(Settings(data_dir=Path(tmp))))
        doc = app.openapi()
    schemas = doc.setdefault("components", {}).setdefault("schemas", {})
    schemas["Error"] = ERROR_SCHEMA
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    ref = {"$ref": "#/components/schemas/Error"}
    for path, item in doc["paths"].items():
        for method, op in item.items():
            responses = op.setdefault("responses", {})
            for status, text in _PARTICULAR.get((method, path), {}).items():
                responses.setdefault(status, {"description": text})
            for status, text in _COMMON.items():
                if status == "401" and path in ("/healthz", "/readyz", "/metrics"):
                    continue
                responses.setdefault(status, {"description": text})
            for status, resp in responses.items():
                if status.startswith(("4", "5")) and status != "503" or (
                    status == "503" and path != "/readyz"
                ):
                    codes = ERROR_CODES.get(int(status), [])
                    desc = resp.get("description", "")
                    if codes and "codes:" not in desc:
                        desc = f"{desc} (codes: {', '.join(sorted(set(codes)))})".strip()
                    resp["description"] = desc
                    resp["content"] = {"application/json": {"schema": dict(ref)}}
    return doc


def dump(doc: dict[str, Any]) -> str:
    return yaml.safe_dump(doc, sort_keys=True, allow_unicode=True, width=100)


def main() -> int:
    sys.stdout.write(dump(openapi_document()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
