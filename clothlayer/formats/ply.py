"""PLY frames (ASCII or binary), read with trimesh's PLY element parser.

Vertex order and count are the file's (trimesh's ``fix_texture`` re-indexing is switched off).
Texture coordinates are taken per vertex (``s t``, ``u v`` or ``texture_u texture_v``
properties) or per triangle corner (a ``texcoord`` face list).
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from trimesh.exchange.ply import load_ply

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.obj import ObjMesh

_UV_NAMES = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"))


def parse_ply(data: bytes, *, name: str = "<ply>") -> ObjMesh:
    """Parse one PLY frame.

    Parameters
    ----------
    data : bytes
        The file's content.
    name : str
        File or member name, for error messages.

    Returns
    -------
    ObjMesh
        ``vertices (n, 3)`` in file order, triangulated ``faces (F, 3)`` and, when present,
        ``uvs (n_uv, 2)`` + ``face_uvs (F, 3)``.
    """
    if not data.startswith(b"ply"):
        raise FormatError("not a PLY file (no 'ply' magic)", file=name)
    try:
        kwargs: dict[str, Any] = load_ply(io.BytesIO(data), fix_texture=False,
                                          skip_materials=True)
    except Exception as exc:  # trimesh raises ValueError/KeyError/IndexError on bad data
        raise FormatError(f"malformed PLY ({type(exc).__name__}: {exc})", file=name) from exc
    if "vertices" not in kwargs:
        raise ValidationError("the PLY has no vertices", file=name, field="vertices")
    vertices = np.asarray(kwargs["vertices"], dtype=np.float64)
    faces = np.asarray(kwargs.get("faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    raw = kwargs.get("metadata", {}).get("_ply_raw", {})
    vdata = raw.get("vertex", {}).get("data", {})
    uvs = face_uvs = None
    for u, v in _UV_NAMES:
        try:
            uvs = np.column_stack([vdata[u], vdata[v]]).astype(np.float64)
            face_uvs = faces
            break
        except (KeyError, ValueError, TypeError):
            continue
    if uvs is None:
        texcoord = _face_texcoord(raw.get("face", {}).get("data"))
        if texcoord is not None and texcoord.shape == (len(faces), 6):
            uvs = texcoord.reshape(-1, 2).astype(np.float64)
            face_uvs = np.arange(len(uvs), dtype=np.int64).reshape(-1, 3)
    return ObjMesh(vertices, faces, uvs, face_uvs)


def _face_texcoord(face_data: Any) -> np.ndarray | None:
    """The per-corner ``texcoord`` list of triangle faces, if the file has one."""
    try:
        if isinstance(face_data, dict):
            return np.asarray(face_data["texcoord"], dtype=np.float64)
        if isinstance(face_data, np.ndarray) and face_data.dtype.names:
            return np.asarray(face_data["texcoord"]["f1"], dtype=np.float64)
    except (KeyError, ValueError, TypeError, IndexError):
        return None
    return None
