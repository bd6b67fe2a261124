"""The one rule for JSON request bodies, applied where the body is parsed.

Python's ``json`` accepts ``NaN``, ``Infinity`` and ``-Infinity`` (and turns ``1e400`` into
infinity); none of them is a number any field of this API takes, PostgreSQL's JSON refuses them
and an error body holding one cannot be rendered. Every JSON body is therefore checked once,
before FastAPI validates it: a body that is not UTF-8, a string that is not Unicode text
(JSON's ``\\ud800`` or ``\\u0000`` escapes; PostgreSQL cannot store them), a non-finite
number or an integer beyond 64 bits is a ``422 validation_error`` whose ``loc`` names the
field (``["body", "shape", "height"]``); query parameters get the text check too (a path with
a NUL names nothing: 404). ``app.main``'s request middleware applies it to every route (the
dashboard's JSON API too), except tus uploads, whose bodies are bytes streamed to disk.
"""

from __future__ import annotations

import json
import math
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError

#: Integers a JSON body may hold: 64-bit signed (every integer field has a smaller range).
MAX_JSON_INT = 2**63 - 1


def is_json(request: Request) -> bool:
    """Whether FastAPI will parse this body as JSON (no content type, or ``*/json``, ``+json``)."""
    content_type = request.headers.get("content-type")
    if not content_type:
        return True
    main = content_type.split(";")[0].strip().lower()
    subtype = main.partition("/")[2]
    return subtype == "json" or subtype.endswith("+json")


def _error(loc: list[str | int], msg: str, kind: str) -> RequestValidationError:
    return RequestValidationError([{"loc": ("body", *loc), "msg": msg, "type": kind}])


def _first_bad_value(value: Any) -> tuple[list[str | int], str, str] | None:
    """The path of the first non-finite float, out-of-range integer or string that is not
    Unicode (a lone surrogate escape such as ``"\\ud800"``) in ``value``, why, and the error
    type."""
    stack: list[tuple[list[str | int], Any]] = [([], value)]
    while stack:
        path, item = stack.pop()
        if isinstance(item, dict):
            for k in item:
                if not _unicode(k):
                    return path + [k.encode("utf-8", "backslashreplace").decode()], \
                        "the key is not valid Unicode text (a lone surrogate or NUL)", \
                        "string_unicode"
            stack.extend((path + [k], v) for k, v in reversed(list(item.items())))
        elif isinstance(item, str) and not _unicode(item):
            return (path, "not valid Unicode text (a lone surrogate escape such as \\ud800, "
                    "or NUL \\u0000)", "string_unicode")
        elif isinstance(item, list):
            stack.extend((path + [i], v) for i, v in reversed(list(enumerate(item))))
        elif isinstance(item, float) and not math.isfinite(item):
            return (path, "must be a finite number (NaN, Infinity and values beyond 1e308 are "
                    "refused)", "finite_number")
        elif isinstance(item, int) and not isinstance(item, bool) and abs(item) > MAX_JSON_INT:
            return (path, f"integer out of range (at most {MAX_JSON_INT} in magnitude)",
                    "int_out_of_range")
    return None


def storable_text(text: str) -> bool:
    """Whether ``text`` is storable text: Unicode (no lone surrogate) without NUL."""
    return _unicode(text)


def _unicode(text: str) -> bool:
    """Whether ``text`` is storable text: Unicode (no lone surrogate) without NUL."""
    if "\x00" in text:
        return False
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def check_json_body(body: bytes) -> None:
    """Refuse a JSON body that is not UTF-8 or holds a number no field accepts (422, by field).

    Malformed JSON is left to FastAPI (its ``json_invalid`` error names the position).
    """
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _error([], f"the body is not UTF-8 (byte {exc.start}); JSON bodies must be UTF-8",
                     "utf8_invalid") from None
    try:
        value = json.loads(text)
    except RecursionError:
        raise _error([], "the JSON body is nested too deeply", "json_invalid") from None
    except ValueError:  # JSONDecodeError (FastAPI names the position), or an over-long integer
        try:
            json.loads(text, parse_int=float)
        except ValueError:
            return
        raise _error([], "an integer in the body has too many digits",
                     "int_out_of_range") from None
    bad = _first_bad_value(value)
    if bad is not None:
        raise _error(*bad)
