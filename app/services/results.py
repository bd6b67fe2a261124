"""Result files: NPZ as written by the worker, other formats converted from it on first download
(with the core's writers: numpy, and usd-core for ``usdc``) and kept next to it, in the folder or
the bucket (``app.files``)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from app.errors import InvalidRequest, NotFound
from app.files import files_for
from app.models import SynthesisResultRecord
from app.services.synthesis import BODY_FILE, CLOTHING_FILE, result_dir, result_key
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


@dataclass(frozen=True)
class Download:
    """A result file to send: its local ``path`` (a folder), else ``blocks`` of ``size``
    bytes streamed from the bucket."""

    filename: str
    media: str
    path: Path | None = None
    blocks: Iterator[bytes] | None = None
    size: int = 0


def download(settings: Settings, result: SynthesisResultRecord, fmt: str) -> Download:
    """A result in ``fmt`` to send (see :func:`result_file`)."""
    key, media, name = result_file(settings, result, fmt)
    filename = f"{result.id}-{name}"
    files = files_for(settings)
    local = files.local_file(key)
    if local is not None:
        return Download(filename, media, path=local)
    blocks, size = files.stream(key)
    return Download(filename, media, blocks=blocks, size=size)


def result_file(settings: Settings, result: SynthesisResultRecord, fmt: str
                ) -> tuple[str, str, str]:
    """The storage key, media type and file name of a result in ``fmt``, converting it on
    first request (the converted file is stored beside the NPZ, in the folder or the bucket)."""
    fmt = ALIASES.get(fmt, fmt)
    if fmt not in FORMATS:
        raise InvalidRequest({"message": f"unknown format {fmt!r}", "field": "fmt",
                              "value": fmt, "known": [*FORMATS, *ALIASES]})
    files = files_for(settings)
    filename, media = FORMATS[fmt]
    target = result_key(result, filename)
    if not files.exists(target):
        if not files.exists(result_key(result, CLOTHING_FILE)):
            raise NotFound(f"result {result.id} has no files")
        with _LOCK:
            if not files.exists(target):
                _convert(settings, result, target, with_body=fmt not in _CLOTHING_ONLY)
    return target, media, filename


def _convert(settings: Settings, result: SynthesisResultRecord, target: str, *,
             with_body: bool) -> None:
    from clothlayer import formats

    directory = result_dir(settings, result)  # local copies of the NPZ files
    clothing = formats.read_mesh_sequence(directory / CLOTHING_FILE)
    body = None
    if with_body and (directory / BODY_FILE).is_file():
        body = formats.read_mesh_sequence(directory / BODY_FILE)
    name = target.rsplit("/", 1)[-1]
    suffix = ".zip" if name.endswith(".zip") else Path(name).suffix
    files = files_for(settings)
    # a .pc2 is written with its rest mesh beside it (<stem>.obj), which no download serves:
    # it goes with the temporary folder
    with files.tmp_dir() as tmp:
        out = tmp / f"out{suffix}"
        formats.write_sequence(out, clothing, body)
        files.put(target, out)
