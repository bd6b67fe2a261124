"""The preview's wire format: one binary body the browser maps onto typed arrays without parsing.

``uint32 header_length | header JSON (utf-8, padded to 4 bytes) | buffers``; the header names
each buffer's dtype, shape and byte offset (from the start of the buffers).
"""

from __future__ import annotations

import json
import struct
from typing import Any

from app.services.dashboard import PreviewData


def encode(data: PreviewData) -> bytes:
    buffers: list[bytes] = []
    arrays: dict[str, Any] = {}
    offset = 0
    for name in ("clothing_vertices", "clothing_faces", "body_vertices", "body_faces",
                 "error_mm"):
        arr = getattr(data, name)
        if arr is None:
            continue
        raw = arr.tobytes()
        arrays[name] = {"dtype": str(arr.dtype), "shape": list(arr.shape), "offset": offset}
        buffers.append(raw)
        offset += len(raw)
    header = json.dumps({"title": data.title, "fps": data.fps, "arrays": arrays,
                         "ground_truth": data.ground_truth, "notes": data.notes}).encode()
    header += b" " * (-len(header) % 4)
    return struct.pack("<I", len(header)) + header + b"".join(buffers)
