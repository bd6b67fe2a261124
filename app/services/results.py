"""Result files: NPZ as written by the worker, other formats converted from it on first download
(with the core's writers: numpy, and usd-core for ``usdc``) and kept next to it."""

from __future__ import annotations

import contextlib
import os
import threading
from pathlib import Path

from app.errors import InvalidRequest, NotFound
from app.models import SynthesisResultRecord
from app.services.synthesis import BODY_FILE, CLOTHING_FILE, result_dir
from app.settings import Settings

FORMATS = {
    "npz": (CLOTHING_FILE, "application/octet-stream"),
    "zip": ("clothing_obj.zip", "application/zip"),
    "pc2": ("clothing.pc2", "application/octet-stream"),
    "glb": ("clothing.glb", "model/gltf-binary"),
    # IANA registers model/vnd.usda (text) and model/vnd.usdz+zip, nothing for the binary
    # crate: octet-stream, as for .npz and .pc2
    "usdc": ("clothing.usdc", "application/octet-stream"),
}
#: Other names accepted for a format (not listed in a result's downloads).
ALIASES = {"usd": "usdc"}
#: Formats holding one mesh: the body, when the result has one, is left out of them.
_CLOTHING_ONLY = {"pc2"}
_LOCK = threading.Lock()


def result_file(settings: Settings, result: SynthesisResultRecord, fmt: str) -> tuple[Path, str]:
    """The path and media type of a result in ``fmt``, converting it if needed."""
    fmt = ALIASES.get(fmt, fmt)
    if fmt not in FORMATS:
        raise InvalidRequest({"message": f"unknown format {fmt!r}", "field": "fmt",
                              "value": fmt, "known": [*FORMATS, *ALIASES]})
    directory = result_dir(settings, result)
    source = directory / CLOTHING_FILE
    if not source.is_file():
        raise NotFound(f"result {result.id} has no files")
    filename, media = FORMATS[fmt]
    target = directory / filename
    if not target.is_file():
        with _LOCK:
            if not target.is_file():
                _convert(directory, target, with_body=fmt not in _CLOTHING_ONLY)
    return target, media


def _convert(directory: Path, target: Path, *, with_body: bool) -> None:
    from clothlayer import formats

    clothing = formats.read_mesh_sequence(directory / CLOTHING_FILE)
    body = None
    if with_body and (directory / BODY_FILE).is_file():
        body = formats.read_mesh_sequence(directory / BODY_FILE)
    suffix = ".zip" if target.name.endswith(".zip") else target.suffix
    tmp = directory / f".{os.getpid()}.tmp{suffix}"
    # a .pc2 is written with its rest mesh beside it (<stem>.obj), which no download serves
    leftovers = [tmp, tmp.with_suffix(".obj")] if suffix == ".pc2" else [tmp]
    try:
        formats.write_sequence(tmp, clothing, body)
        os.replace(tmp, target)
    finally:
        for path in leftovers:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
