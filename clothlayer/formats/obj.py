"""Wavefront OBJ: a full vectorised parser, a vertex-only fast path, and a writer.

The vertex order and count of the file are kept exactly: every ``v`` line is one vertex, in file
order, also when the file has ``vt``/``vn`` and ``f v/vt/vn`` corners (texture coordinates are
carried separately as ``uvs`` + per-corner ``face_uvs``, never by splitting vertices).
Polygons are fan-triangulated. Numbers are parsed by numpy's C parser (``np.fromstring`` with
``sep=" "``, the routine trimesh uses), so positions are bitwise equal to trimesh's.

Neither parser loops over lines or vertices in Python: line kinds, token counts and per-line
offsets are computed with numpy on ``np.frombuffer(data, np.uint8)``.
"""

from __future__ import annotations

import io
import re
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.obj_numbers import parse_v_run
from clothlayer.typed import FloatArray, IntArray

_V, _T, _N, _F, _SPACE, _NL = ord("v"), ord("t"), ord("n"), ord("f"), ord(" "), ord("\n")
_COMMENT = re.compile(rb"#[^\n]*")
_LEADING_WS = re.compile(rb"(?m)^[ \t\f\v]+")


@dataclass(frozen=True)
class ObjMesh:
    """One parsed OBJ frame.

    Attributes
    ----------
    vertices : (n, 3) float64
        One row per ``v`` line, in file order.
    faces : (F, 3) int64
        Fan-triangulated faces, 0-based.
    uvs : (n_uv, 2) float64 or None
        One row per ``vt`` line (``u v``; a ``w`` is dropped).
    face_uvs : (F, 3) int64 or None
        Per-corner indices into ``uvs``.
    n_normals : int
        Number of ``vn`` lines (normals are not carried: they are recomputed from positions).
    """

    vertices: FloatArray
    faces: IntArray
    uvs: FloatArray | None
    face_uvs: IntArray | None
    n_normals: int = 0


@dataclass(frozen=True)
class FastVertices:
    """Result of :func:`parse_obj_vertices`.

    Attributes
    ----------
    vertices : (n, 3) float64
        Positions of the ``v`` lines.
    rest : tuple[bytes, bytes]
        The file's bytes outside the ``v`` lines; equal ``rest`` in two frames means equal
        faces and uvs, so topology can be checked with a memory comparison.
    """

    vertices: FloatArray
    rest: tuple[bytes, bytes]


def _fromstring(text: bytes, dtype: type[np.float64] | type[np.int64]) -> np.ndarray | None:
    """C-level parse of whitespace-separated numbers; None if some token is not a number."""
    with warnings.catch_warnings():
        # numpy warns (and will raise) when it stops at a non-number: treat both as failure
        warnings.simplefilter("error", DeprecationWarning)
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except (DeprecationWarning, ValueError):
            return None


def _line_number(text: bytes, line_start: int) -> int:
    """1-based line number of a byte offset in the normalised text (which starts with \\n)."""
    return text.count(b"\n", 0, line_start)


def _normalise(data: bytes) -> bytes:
    """Unify line ends, join continuations, drop comments and indentation (all C-level)."""
    text = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n").replace(b"\\\n", b" ")
    if b"#" in text:
        text = _COMMENT.sub(b"", text)
    text = text.replace(b"\t", b" ")
    text = _LEADING_WS.sub(b"", text)
    return b"\n" + text + b"\n"


class _Lines:
    """Line table of normalised OBJ text: starts, ends and keyword kinds, all numpy."""

    def __init__(self, text: bytes) -> None:
        self.text = text
        buf = np.frombuffer(text, np.uint8)
        self.buf = buf
        nl = np.flatnonzero(buf == _NL)
        self.starts = nl[:-1] + 1
        self.ends = nl[1:]
        pad = np.concatenate([buf, np.zeros(3, np.uint8)])
        b0, b1, b2 = pad[self.starts], pad[self.starts + 1], pad[self.starts + 2]
        self.is_v = (b0 == _V) & (b1 == _SPACE)
        self.is_vt = (b0 == _V) & (b1 == _T) & (b2 == _SPACE)
        self.is_vn = (b0 == _V) & (b1 == _N) & (b2 == _SPACE)
        self.is_f = (b0 == _F) & (b1 == _SPACE)

    def block(self, select: np.ndarray, skip: int) -> tuple[bytes, np.ndarray, np.ndarray]:
        """Concatenate the selected lines without their keyword.

        Returns
        -------
        block : bytes
            The lines' payloads, each ending with a newline.
        tokens : (L,) int
            Number of whitespace-separated tokens on each selected line.
        starts : (L,) int
            Byte offset of each selected line in the text (for error messages).
        """
        starts, ends = self.starts[select], self.ends[select]
        delta = np.zeros(len(self.buf) + 1, np.int32)
        delta[starts + skip] += 1
        delta[ends + 1] -= 1
        arr = self.buf[np.cumsum(delta[:-1]) > 0]
        is_ws = arr <= _SPACE
        tok_start = ~is_ws
        tok_start[1:] &= is_ws[:-1]
        line_of_byte = np.cumsum(arr == _NL) - (arr == _NL)
        tokens = np.bincount(line_of_byte[tok_start], minlength=len(starts))
        return arr.tobytes(), tokens, starts


def _table(block: bytes) -> np.ndarray | None:
    """C-level parse of a block of equal-length rows of numbers; None if ragged or not numeric.

    ``np.loadtxt`` is numpy's C reader (correctly rounded like ``np.fromstring``, so the
    values are bitwise those trimesh gets) and refuses rows of differing lengths by itself.
    Both OBJ parsers use it for uniform blocks so that they agree bit for bit.
    """
    try:
        stream: Any = io.BytesIO(block)  # numpy's stubs omit binary streams, which it reads
        return np.loadtxt(stream, dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        return None


def _numbers(lines: _Lines, select: np.ndarray, skip: int, k: int, what: str, name: str
             ) -> np.ndarray:
    """Parse ``(L, k)`` numbers from the selected lines, naming the first bad line on error."""
    block, tokens, starts = lines.block(select, skip)
    short = np.flatnonzero(tokens < k)
    out: np.ndarray | None = None
    if not short.size and (tokens == tokens[0]).all():
        table = _table(block)
        out = None if table is None or table.shape != (len(tokens), tokens[0]) else table[:, :k]
    elif not short.size:
        # rows of differing lengths (some with vertex colours): first k numbers of each row
        flat = _fromstring(block, np.float64)
        if flat is not None and flat.size == tokens.sum():
            out = flat[(np.cumsum(tokens) - tokens)[:, None] + np.arange(k)]
    if out is None:
        bad = int(short[0]) if short.size else _first_unparsable(block)
        start = int(starts[bad])
        raise FormatError(f"malformed {what} line {_line_number(lines.text, start)} "
                          f"(needs {k} numbers)", file=name, field=what,
                          value=lines.text[start:lines.text.find(b"\n", start)].decode(
                              "utf-8", "replace"))
    return np.ascontiguousarray(out)


def _first_unparsable(block: bytes) -> int:
    """Index of the first line of a block with a token that is not a number (error path)."""
    for i, line in enumerate(block.split(b"\n")):
        parsed = _fromstring(line, np.float64)
        if parsed is None or parsed.size != len(line.split()):
            return i
    return 0


def parse_obj(data: bytes, *, name: str = "<obj>") -> ObjMesh:
    """Parse a whole OBJ file (vertices, texture coordinates, faces).

    Parameters
    ----------
    data : bytes
        The file's content.
    name : str
        File or archive-member name, for error messages.

    Returns
    -------
    ObjMesh
        ``vertices (n, 3)`` in file order, fan-triangulated ``faces (F, 3)``, and
        ``uvs (n_uv, 2)`` + ``face_uvs (F, 3)`` when the faces reference ``vt``.

    Raises
    ------
    FormatError
        Malformed numbers, faces with fewer than 3 corners, index 0, or corners that mix
        with and without texture coordinates; the message gives the line number.
    ValidationError
        A face index outside the vertices (or uvs) defined before it.
    """
    try:
        text = _normalise(data)
    except Exception as exc:  # pragma: no cover - bytes methods cannot fail on bytes
        raise FormatError("cannot read OBJ text", file=name) from exc
    lines = _Lines(text)
    if not lines.is_v.any():
        raise ValidationError("the OBJ has no vertices ('v' lines)", file=name,
                              field="vertices")
    vertices = _numbers(lines, lines.is_v, 2, 3, "v", name)
    uvs = _numbers(lines, lines.is_vt, 3, 2, "vt", name) if lines.is_vt.any() else None
    faces, face_uvs = _faces(lines, name, len(vertices), 0 if uvs is None else len(uvs))
    if face_uvs is None:
        uvs = None
    return ObjMesh(vertices, faces, uvs, face_uvs, int(lines.is_vn.sum()))


def _faces(lines: _Lines, name: str, n_v: int, n_uv: int) -> tuple[IntArray, IntArray | None]:
    """Fan-triangulated faces and per-corner uv indices of the ``f`` lines."""
    if not lines.is_f.any():
        return np.zeros((0, 3), np.int64), None
    block, corners, starts = lines.block(lines.is_f, 2)
    # 'v//vn' has no uv: make the empty field an explicit 0 so every corner splits alike
    block = block.replace(b"//", b"/0/")
    arr = np.frombuffer(block, np.uint8)
    is_ws = arr <= _SPACE
    tok_start = ~is_ws
    tok_start[1:] &= is_ws[:-1]
    token_of_byte = np.cumsum(tok_start) - 1
    slashes = np.bincount(token_of_byte[arr == ord("/")], minlength=int(tok_start.sum()))
    fields = slashes + 1
    flat = _fromstring(block.replace(b"/", b" "), np.int64)
    line_of_corner = np.repeat(np.arange(len(corners)), corners)
    if flat is None or flat.size != fields.sum():
        bad = _first_unparsable(block.replace(b"/", b" "))
        raise _face_error("malformed face", lines, starts, bad, name)
    if (fields > 3).any():
        bad = int(line_of_corner[np.argmax(fields > 3)])
        raise _face_error("malformed face corner (more than v/vt/vn)", lines, starts, bad,
                          name)
    if (corners < 3).any():
        raise _face_error("face with fewer than 3 corners", lines, starts,
                          int(np.argmax(corners < 3)), name)
    offsets = np.cumsum(fields) - fields
    v_idx = flat[offsets]
    uv_idx = np.where(fields >= 2, flat[np.minimum(offsets + 1, flat.size - 1)], 0)
    # relative (negative) indices count back from the elements defined before the face line
    f_lines = np.flatnonzero(lines.is_f)
    v_before = (np.cumsum(lines.is_v) - lines.is_v)[f_lines][line_of_corner]
    vt_before = (np.cumsum(lines.is_vt) - lines.is_vt)[f_lines][line_of_corner]
    v0 = _resolve(v_idx, v_before, n_v, "v", lines, starts, line_of_corner, name)
    has_uv = uv_idx != 0
    uv0: IntArray | None = None
    if has_uv.any():
        if not has_uv.all():
            raise _face_error("some face corners have texture coordinates and others not",
                              lines, starts, int(line_of_corner[np.argmin(has_uv)]), name)
        uv0 = _resolve(uv_idx, vt_before, n_uv, "vt", lines, starts, line_of_corner, name)
    # fan triangulation: corners (0, j, j+1) for j = 1 .. k-2 of each face
    n_tri = corners - 2
    face_of_tri = np.repeat(np.arange(len(corners)), n_tri)
    j = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    first = (np.cumsum(corners) - corners)[face_of_tri]
    tri = np.stack([first, first + j, first + j + 1], axis=1)
    return v0[tri], (None if uv0 is None else uv0[tri])


def _resolve(idx: np.ndarray, before: np.ndarray, limit: int, what: str, lines: _Lines,
             starts: np.ndarray, line_of_corner: np.ndarray, name: str) -> IntArray:
    """1-based / negative OBJ indices to 0-based, refusing 0 and out-of-range ones."""
    out = np.where(idx > 0, idx - 1, before + idx)
    bad = (idx == 0) | (out < 0) | (out >= limit)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValidationError(
            f"face index {int(idx[i])} is out of range for {limit} "
            f"{'vertices' if what == 'v' else 'uvs'} (line "
            f"{_line_number(lines.text, int(starts[line_of_corner[i]]))})", file=name,
            field="faces" if what == "v" else "face_uvs", value=int(idx[i]),
        )
    return out.astype(np.int64)


def _face_error(message: str, lines: _Lines, starts: np.ndarray, i: int, name: str
                ) -> FormatError:
    start = int(starts[i])
    end = lines.text.find(b"\n", start)
    return FormatError(f"{message} on line {_line_number(lines.text, start)}", file=name,
                       field="f", value=lines.text[start:end].decode("utf-8", "replace"))


def parse_obj_vertices(data: bytes, n_vertices: int) -> FastVertices | None:
    """Vertex-only fast path: the positions of the ``v`` lines, without parsing faces.

    Finds the run of ``v`` lines with bytes methods (numpy masks on
    ``np.frombuffer(data, np.uint8)`` when the ``v`` lines are scattered between objects) and
    parses all their numbers in one call: the compiled kernel of
    :mod:`clothlayer.formats.obj_numbers` (which releases the GIL, so read-ahead threads parse
    in parallel) for the usual ``v x y z`` lines, numpy's C reader otherwise. No Python loop
    over lines or vertices. Gives bitwise the same float64 positions as :func:`parse_obj`
    and as trimesh.

    Parameters
    ----------
    data : bytes
        The file's content.
    n_vertices : int
        The expected vertex count (the first frame's).

    Returns
    -------
    FastVertices or None
        None when the fast path cannot be sure (a different ``v`` line count, indented or
        commented ``v`` lines, lines with differing numbers of values...): the caller then
        uses :func:`parse_obj`, which reports the problem precisely.
    """
    # the usual layout, with bytes methods only (C loops over the raw data): all v lines in
    # one run from the first to the last. Any other line inside that run (vt, vn, f, o, a
    # comment) makes the C number parser fail, and then the scattered-layout path runs.
    if n_vertices <= 0:
        return None
    s0 = 0 if data.startswith(b"v ") else data.find(b"\nv ") + 1
    if s0 == 0 and not data.startswith(b"v "):
        return None
    s_last = max(data.rfind(b"\nv ") + 1, s0)
    end = data.find(b"\n", s_last)
    end = len(data) if end < 0 else end + 1
    # the usual numbers, by the compiled kernel that releases the GIL (bitwise numpy's)
    fast = parse_v_run(data, s0, end, n_vertices)
    if fast is not None:
        return FastVertices(fast, (data[:s0], data[end:]))
    # inside v lines a 'v' can only be the keyword (numbers have none): blank them all
    table = _table(data[s0:end].replace(b"v", b" "))
    if table is None:
        return _scattered_vertices(data, n_vertices)
    if table.shape[0] != n_vertices or table.shape[1] < 3:
        return None
    return FastVertices(np.ascontiguousarray(table[:, :3]), (data[:s0], data[end:]))


def _scattered_vertices(data: bytes, n_vertices: int) -> FastVertices | None:
    """Fast path for v lines spread over the file (per-object blocks), with numpy masks."""
    buf = np.frombuffer(data, np.uint8)
    if buf.size < 2:
        return None
    cand = np.flatnonzero((buf[:-1] == _V) & (buf[1:] == _SPACE))
    starts = cand[(cand == 0) | (buf[cand - 1] == _NL)]
    if len(starts) != n_vertices or n_vertices == 0:
        return None
    nl = np.flatnonzero(buf == _NL)
    ends = np.append(nl, len(buf) - 1)[np.searchsorted(nl, starts)] + 1
    delta = np.zeros(len(buf) + 1, np.int32)
    delta[starts] += 1
    delta[ends] -= 1
    inside = np.cumsum(delta[:-1]) > 0
    arr = buf[inside]
    arr[np.cumsum(ends - starts) - (ends - starts)] = _SPACE  # blank out the 'v' keywords
    table = _table(arr.tobytes())
    if table is None or table.shape[0] != n_vertices or table.shape[1] < 3:
        return None
    return FastVertices(np.ascontiguousarray(table[:, :3]), (buf[~inside].tobytes(), b""))


def format_obj(vertices: FloatArray, faces: IntArray, uvs: FloatArray | None = None,
               face_uvs: IntArray | None = None) -> bytes:
    """Write one OBJ frame.

    Floats are written with ``repr`` (shortest round-trip form), so reading the file back
    gives bitwise the same float64 values. Deterministic: no timestamps or names.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (F, 3) int
    uvs : (n_uv, 2) float, optional
    face_uvs : (F, 3) int, optional
        Written as ``f v/vt`` corners when given with ``uvs``.

    Returns
    -------
    bytes
        ASCII OBJ text.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    parts = [("v %r %r %r\n" * len(v)) % tuple(v.ravel().tolist())]
    if uvs is not None and face_uvs is not None:
        uv = np.asarray(uvs, dtype=np.float64)
        parts.append(("vt %r %r\n" * len(uv)) % tuple(uv.ravel().tolist()))
        corners = np.stack([f, np.asarray(face_uvs, dtype=np.int64) + 1], axis=-1)
        parts.append(("f %d/%d %d/%d %d/%d\n" * len(f)) % tuple(corners.ravel().tolist()))
    else:
        parts.append(("f %d %d %d\n" * len(f)) % tuple(f.ravel().tolist()))
    return "".join(parts).encode("ascii")
