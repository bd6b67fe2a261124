"""PC2 point caches (Blender / 3ds Max / Maya): per-frame positions over a rest mesh.

Layout, all little-endian: a 32-byte header ``b"POINTCACHE2\\0"`` (12 bytes), int32 version (1),
int32 numPoints, float32 startFrame, float32 sampleRate, int32 numSamples, then
``numSamples * numPoints * 3`` float32 positions. A PC2 holds no faces, so the topology comes
from a rest mesh OBJ; :func:`write_pc2` writes it next to the cache as ``<stem>.obj``.
``sampleRate`` is the step between samples in frames (1.0 = every frame), not frames per second:
the frame rate is given separately.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.archive import PathLike, atomic_output
from clothlayer.formats.obj import ObjMesh, format_obj
from clothlayer.sequence import MeshSequence
from clothlayer.typed import FloatArray

MAGIC = b"POINTCACHE2\0"
_HEADER = struct.Struct("<12siiffi")
HEADER_SIZE = _HEADER.size  # 32


def parse_pc2(data: bytes, *, name: str = "<pc2>") -> FloatArray:
    """Decode a PC2 cache.

    Parameters
    ----------
    data : bytes
        The file's content.
    name : str
        For error messages.

    Returns
    -------
    (T, n, 3) float64
        Positions per sample (float32 in the file, widened exactly).

    Raises
    ------
    FormatError
        Wrong magic or version, negative counts, or a size that does not match the header.
    """
    if len(data) < HEADER_SIZE:
        raise FormatError("file is shorter than the 32-byte PC2 header", file=name,
                          value=len(data))
    magic, version, n_points, _start, _rate, n_samples = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FormatError("not a PC2 file (bad magic)", file=name, field="magic", value=magic)
    if version != 1:
        raise FormatError("unsupported PC2 version", file=name, field="version", value=version)
    if n_points <= 0 or n_samples <= 0:
        raise ValidationError("PC2 has no points or no samples", file=name,
                              field="numPoints", value=(n_points, n_samples))
    expected = HEADER_SIZE + n_samples * n_points * 12
    if len(data) != expected:
        raise FormatError(f"PC2 size {len(data)} does not match its header ({n_samples} "
                          f"samples x {n_points} points = {expected} bytes; truncated?)",
                          file=name, field="numSamples", value=len(data))
    points = np.frombuffer(data, dtype="<f4", offset=HEADER_SIZE)
    return points.reshape(n_samples, n_points, 3).astype(np.float64)


def sequence_from_pc2(positions: FloatArray, rest: ObjMesh, *, fps: float, source: str
                      ) -> MeshSequence:
    """Combine PC2 positions ``(T, n, 3)`` with the rest mesh's faces and uvs."""
    if positions.shape[1] != len(rest.vertices):
        raise ValidationError(
            f"PC2 has {positions.shape[1]} points but the rest mesh has "
            f"{len(rest.vertices)} vertices", file=source, field="numPoints",
            value=positions.shape[1],
        )
    return MeshSequence(positions, rest.faces, fps=fps, uvs=rest.uvs, face_uvs=rest.face_uvs,
                        source=source)


def encode_pc2(vertices: FloatArray, *, start_frame: float = 0.0,
               sample_rate: float = 1.0) -> bytes:
    """Encode positions ``(T, n, 3)`` as PC2 bytes (float32, little-endian)."""
    v = np.asarray(vertices)
    header = _HEADER.pack(MAGIC, 1, v.shape[1], start_frame, sample_rate, v.shape[0])
    return header + v.astype("<f4").tobytes()


def write_pc2(path: PathLike, seq: MeshSequence) -> None:
    """Write ``seq`` as a PC2 cache plus its rest mesh ``<stem>.obj`` (frame 0, faces, uvs).

    Positions are stored as float32 (the format's only precision).
    """
    target = Path(path)
    rest = format_obj(seq.vertices[0], seq.faces, seq.uvs, seq.face_uvs)
    with atomic_output(target.with_suffix(".obj")) as fh:
        fh.write(rest)
    with atomic_output(target) as fh:
        fh.write(encode_pc2(seq.vertices))
