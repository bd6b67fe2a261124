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
        for op in item.values():
            responses = op.setdefault("responses", {})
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
