"""Mesh sequences in and out: per-frame OBJ/PLY containers, NPZ, PC2, GLB and USD, by extension.

Per-frame files (a folder, a zip or a tar of ``.obj`` or ``.ply``) are ordered by natural sort
of their names. The first frame is parsed fully (faces, uvs); the others, for OBJ, by the
vertex-only fast path, whose non-vertex bytes must equal the first frame's (else the frame is
parsed fully and its faces compared). Members are decompressed and fast-parsed two ahead in
background threads (zlib and the vertex kernel release the GIL), so both cores work; at most
three members are in memory at once.
"""

from __future__ import annotations

import collections
import fnmatch
import zipfile
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path, PurePosixPath
from typing import IO

import numpy as np

from clothlayer.errors import ClothlayerError, FormatError, ValidationError
from clothlayer.formats.archive import (
    DEFAULT_MAX_RATIO,
    DEFAULT_MAX_TOTAL_BYTES,
    Budget,
    Container,
    FolderContainer,
    PathLike,
    TarContainer,
    ZipContainer,
    atomic_output,
    is_tar_name,
    open_container,
)
from clothlayer.formats.gltf import read_glb_sequence, write_glb
from clothlayer.formats.npz import read_npz_meshes, write_npz_meshes
from clothlayer.formats.obj import (
    FastVertices,
    ObjMesh,
    format_obj,
    parse_obj,
    parse_obj_vertices,
)
from clothlayer.formats.pc2 import parse_pc2, sequence_from_pc2, write_pc2
from clothlayer.formats.ply import parse_ply
from clothlayer.sequence import MeshSequence, Units, UpAxis, to_canonical_frame

MESH_SUFFIXES = (".obj", ".ply")
#: Frames written by :func:`write_sequence` for the body; skipped next to clothing frames.
BODY_PREFIX = "body_"
DEFAULT_FPS = 30.0


def _relabel(exc: ClothlayerError, file: str, frame: int | None) -> ClothlayerError:
    """The same error, located at an archive member and frame."""
    out = type(exc)(exc.message, file=file, frame=frame if exc.frame is None else exc.frame,
                    field=exc.field, value=exc.value)
    out.__cause__ = exc
    return out


def mesh_members(names: list[str], pattern: str | None = None) -> list[str]:
    """The per-frame mesh files among container members, in natural order.

    With ``pattern`` (an ``fnmatch`` glob matched against the member's relative path or its
    file name), exactly the matching members.
    Without, every ``.obj``/``.ply`` member except ``body_*`` files when others remain (those
    are the body frames :func:`write_sequence` writes next to the clothing).
    """
    if pattern is not None:
        return [n for n in names if fnmatch.fnmatchcase(n, pattern)
                or fnmatch.fnmatchcase(PurePosixPath(n).name, pattern)]
    meshes = [n for n in names if n.lower().endswith(MESH_SUFFIXES)]
    clothing = [n for n in meshes if not PurePosixPath(n).name.startswith(BODY_PREFIX)]
    return clothing or meshes


def _parse_full(data: bytes, member: str) -> ObjMesh:
    if member.lower().endswith(".ply"):
        return parse_ply(data, name=member)
    return parse_obj(data, name=member)


def _prefetch(container: Container, names: list[str], n_vertices: int | None, depth: int = 2
              ) -> Iterator[tuple[str, bytes, FastVertices | None]]:
    """Yield ``(member, bytes, fast parse)`` in order while the next ``depth`` members are read
    and parsed in background threads.

    zlib's inflate and the vertex kernel (:mod:`clothlayer.formats.obj_numbers`) both release
    the GIL, so each thread inflates and parses its own member while the others do theirs: on
    two cores the two stages no longer take turns on one. With ``n_vertices`` None (PLY, or an
    OBJ whose first frame the fast path refused) members are only read. At most ``depth + 1``
    members are in memory.
    """

    def load(name: str) -> tuple[bytes, FastVertices | None]:
        data = container.read(name)
        return data, (None if n_vertices is None else parse_obj_vertices(data, n_vertices))

    if len(names) < 3 or isinstance(container, FolderContainer):
        for name in names:
            yield name, *load(name)
        return
    if not isinstance(container, ZipContainer):
        depth = 1  # tarfile is not thread-safe: one reader thread, as before
    with ThreadPoolExecutor(max_workers=depth, thread_name_prefix="clothlayer-read") as pool:
        pending = collections.deque(pool.submit(load, n) for n in names[:depth])
        try:
            for i, name in enumerate(names):
                data, fast = pending.popleft().result()
                if i + depth < len(names):
                    pending.append(pool.submit(load, names[i + depth]))
                yield name, data, fast
        finally:
            for future in pending:
                future.cancel()


def read_frames(container: Container, names: list[str], *, fps: float | None = None
                ) -> MeshSequence:
    """Read per-frame mesh members of a container into one :class:`MeshSequence`.

    Parameters
    ----------
    container : Container
        Folder, zip or tar.
    names : list[str]
        The members, in frame order (all ``.obj`` or all ``.ply``).
    fps : float, optional
        Frames per second (default 30).

    Returns
    -------
    MeshSequence
        ``vertices (T, n, 3)`` in the files' own units and axes.

    Raises
    ------
    ValidationError
        No mesh files, mixed OBJ/PLY, a frame whose vertex count or faces differ from the
        first frame's (naming the member and the frame index).
    """
    label = container.label
    if not names:
        raise ValidationError("no .obj or .ply frame files found", file=label,
                              field="frames")
    kinds = {PurePosixPath(n).suffix.lower() for n in names}
    if len(kinds) > 1:
        raise ValidationError("frames mix file types", file=label, field="frames",
                              value=sorted(kinds))

    def where(member: str) -> str:
        return f"{label}/{member}"

    first_data = container.read(names[0])
    try:
        first = _parse_full(first_data, names[0])
    except ClothlayerError as exc:
        raise _relabel(exc, where(names[0]), 0) from exc
    n = len(first.vertices)
    is_obj = kinds == {".obj"}
    fast0 = parse_obj_vertices(first_data, n) if is_obj else None
    del first_data
    out = np.empty((len(names), n, 3))
    out[0] = first.vertices
    members = _prefetch(container, names[1:], n if fast0 is not None else None)
    for i in range(1, len(names)):
        try:
            member, data, fast = next(members)
        except ClothlayerError as exc:  # unreadable member: keep its archive/member location
            raise _relabel(exc, exc.file or where(names[i]), i) from exc
        try:
            if fast is not None and fast0 is not None and fast.rest == fast0.rest:
                out[i] = fast.vertices
                continue
            mesh = _parse_full(data, member)
        except ClothlayerError as exc:
            raise _relabel(exc, where(member), i) from exc
        if len(mesh.vertices) != n:
            raise ValidationError(
                f"frame has {len(mesh.vertices)} vertices but the first frame "
                f"({names[0]}) has {n}", file=where(member), frame=i, field="vertices",
                value=len(mesh.vertices),
            )
        if not np.array_equal(mesh.faces, first.faces):
            raise ValidationError(
                f"faces differ from the first frame's ({names[0]}): a sequence has one "
                "topology", file=where(member), frame=i, field="faces",
                value=len(mesh.faces),
            )
        out[i] = mesh.vertices
    try:
        return MeshSequence(out, first.faces, fps=DEFAULT_FPS if fps is None else fps,
                            uvs=first.uvs, face_uvs=first.face_uvs, source=label)
    except ValidationError as exc:
        if exc.frame is not None:
            raise _relabel(exc, where(names[exc.frame]), exc.frame) from exc
        raise


def canonical(seq: MeshSequence, units: Units, up_axis: UpAxis) -> MeshSequence:
    """Convert a sequence to metres, Z-up (unchanged, bit for bit, when already so)."""
    if units == "m" and up_axis == "z":
        return seq
    return seq.with_vertices(to_canonical_frame(seq.vertices, units, up_axis))


def read_mesh_bytes(data: bytes, name: str, *, fps: float | None = None,
                    rest_mesh: bytes | None = None, budget: Budget | None = None,
                    members: str | None = None) -> MeshSequence:
    """Read a mesh sequence held in memory, by the extension of ``name``.

    ``.npz``, ``.pc2`` (with ``rest_mesh`` OBJ bytes), ``.glb``, ``.obj``/``.ply`` (one frame),
    a USD mesh cache (``.usd``/``.usdc``/``.usda``: its own metadata's units and axis only), or
    a nested ``.zip``/tar of per-frame files (sharing ``budget``). No other unit conversion.
    """
    lower = name.lower()
    if lower.endswith(".npz"):
        return read_npz_meshes(data, name=name, fps=fps, budget=budget)[0]
    if lower.endswith((".usd", ".usdc", ".usda")):
        from clothlayer.formats.usd import read_usd_bytes  # imports pxr only when asked for

        return read_usd_bytes(data, name, fps=fps,
                              max_total_bytes=budget.max_total_bytes - budget.used
                              if budget is not None else DEFAULT_MAX_TOTAL_BYTES)
    if lower.endswith(".glb"):
        seq = read_glb_sequence(data, name=name)
        return seq if fps is None else MeshSequence(seq.vertices, seq.faces, fps, seq.uvs,
                                                    seq.face_uvs, seq.source)
    if lower.endswith(".pc2"):
        if rest_mesh is None:
            raise ValidationError("a .pc2 cache needs a rest mesh (OBJ) for its faces",
                                  file=name, field="rest_mesh")
        rest = parse_obj(rest_mesh, name=f"{name} (rest mesh)")
        return sequence_from_pc2(parse_pc2(data, name=name), rest,
                                 fps=DEFAULT_FPS if fps is None else fps, source=name)
    if lower.endswith(MESH_SUFFIXES):
        mesh = _parse_full(data, name)
        return MeshSequence(mesh.vertices[None], mesh.faces,
                            fps=DEFAULT_FPS if fps is None else fps, uvs=mesh.uvs,
                            face_uvs=mesh.face_uvs, source=name)
    if lower.endswith(".zip") or is_tar_name(lower):
        container = open_container(data, name=name, budget=budget)
        try:
            return read_frames(container, mesh_members(container.names(), members), fps=fps)
        finally:
            container.close()
    raise FormatError("unknown mesh sequence file type (expected a folder, .zip, .tar, "
                      ".tar.gz, .npz, .pc2, .glb, .obj or .ply)", file=name)


def read_mesh_sequence(
    path: PathLike,
    *,
    fps: float | None = None,
    units: Units = "m",
    up_axis: UpAxis = "z",
    rest_mesh: PathLike | None = None,
    members: str | None = None,
    max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES,
    max_ratio: float = DEFAULT_MAX_RATIO,
) -> MeshSequence:
    """Read a clothing (or any fixed-topology) mesh sequence and convert it to metres, Z-up.

    Parameters
    ----------
    path : path
        A folder, ``.zip`` or tar (``.tar``, ``.tar.gz``, ``.tgz``...) of per-frame ``.obj`` or
        ``.ply`` files (natural sort: ``mesh_2`` before ``mesh_10``); an ``.npz``; a ``.pc2``
        point cache; a ``.glb`` written by :func:`write_sequence`; a USD mesh cache
        (``.usd``/``.usdc``/``.usda``: one mesh with time-sampled points, converted by its
        ``metersPerUnit``/``upAxis`` when authored,
        :func:`clothlayer.formats.usd.read_usd_sequence`); or a single ``.obj``/``.ply``.
    fps : float, optional
        Frames per second; default the file's (``.npz``, ``.glb``) or 30.
    units : {"m", "cm", "mm"}
        Units the file is in.
    up_axis : {"y", "z"}
        Up axis of the file.
    rest_mesh : path, optional
        For ``.pc2``: the OBJ with faces and uvs (default ``<stem>.obj`` next to the cache).
    members : str, optional
        ``fnmatch`` glob selecting the frame files inside a folder or archive, matched against
        a member's relative path or its file name (e.g. ``"body_*.obj"``); default every
        ``.obj``/``.ply`` except ``body_*`` files.
    max_total_bytes, max_ratio
        Zip-bomb limits: total decompressed bytes, and uncompressed/compressed ratio of any
        member over 1 MiB.

    Returns
    -------
    MeshSequence
        ``vertices (T, n, 3)`` metres Z-up, in the files' vertex order; ``faces (F, 3)``;
        ``uvs (n_uv, 2)`` + ``face_uvs (F, 3)`` when the files have them; ``source`` = path.

    Raises
    ------
    FormatError
        Unreadable, corrupt, truncated or unsafe files (named, with the archive member).
    ValidationError
        Empty sequences, changing vertex counts or faces, NaN/Inf (naming the frame), face
        indices out of range, unknown units.
    """
    to_canonical_frame(np.zeros((1, 3)), units, up_axis)  # refuse bad units before reading
    p = Path(path)
    label = str(path)
    budget = Budget(max_total_bytes, max_ratio)
    if p.is_dir():
        folder = FolderContainer(p)
        return canonical(read_frames(folder, mesh_members(folder.names(), members), fps=fps),
                         units, up_axis)
    if not p.is_file():
        raise ValidationError("file not found", file=label)
    lower = p.name.lower()
    if lower.endswith(".zip") or is_tar_name(lower):
        container: ZipContainer | TarContainer = (
            ZipContainer(p, budget=budget) if lower.endswith(".zip")
            else TarContainer(p, budget=budget))
        try:
            seq = read_frames(container, mesh_members(container.names(), members), fps=fps)
        finally:
            container.close()
        return canonical(seq, units, up_axis)
    if lower.endswith((".usd", ".usdc", ".usda")):
        from clothlayer.formats.usd import read_usd_sequence  # imports pxr only when asked for

        return canonical(read_usd_sequence(p, fps=fps, name=label,
                                           max_total_bytes=max_total_bytes), units, up_axis)
    rest: bytes | None = None
    if rest_mesh is not None and not lower.endswith(".pc2"):
        raise ValidationError("rest_mesh is only for .pc2 point caches", file=label,
                              field="rest_mesh", value=str(rest_mesh))
    if lower.endswith(".pc2"):
        rest_path = Path(rest_mesh) if rest_mesh is not None else p.with_suffix(".obj")
        if not rest_path.is_file():
            raise ValidationError("the rest mesh of the .pc2 cache is missing", file=label,
                                  field="rest_mesh", value=str(rest_path))
        rest = rest_path.read_bytes()
    if lower.endswith(".npz"):
        return canonical(read_npz_meshes(p, name=label, fps=fps, budget=budget)[0], units,
                         up_axis)
    return canonical(read_mesh_bytes(p.read_bytes(), label, fps=fps, rest_mesh=rest,
                                     budget=budget), units, up_axis)


def _zip_info(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))  # deterministic bytes
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    return info


def encode_obj_zip(fh: IO[bytes], clothing: MeshSequence,
                   body: MeshSequence | None = None) -> None:
    """Write per-frame OBJs (``frame_0000.obj``..., ``body_0000.obj``...) as a zip into ``fh``.

    Members have a fixed date and mode, so the same sequence always gives the same bytes.
    """
    width = max(4, len(str(clothing.n_frames - 1)))
    with zipfile.ZipFile(fh, "w") as zf:
        for prefix, seq in (("frame_", clothing), (BODY_PREFIX, body)):
            if seq is None:
                continue
            for k in range(seq.n_frames):  # one file per frame: the format's unit
                data = format_obj(seq.vertices[k], seq.faces, seq.uvs, seq.face_uvs)
                zf.writestr(_zip_info(f"{prefix}{k:0{width}d}.obj"), data)


def write_sequence(path: PathLike, clothing: MeshSequence,
                   body: MeshSequence | None = None) -> None:
    """Write a clothing sequence (and optionally the body's meshes), format by extension.

    Parameters
    ----------
    path : path
        ``.npz`` (keys ``vertices``, ``faces``, ``fps``, ``uvs``, ``face_uvs``,
        ``body_vertices``, ``body_faces``); ``.zip`` of per-frame OBJs (``frame_0000.obj``...,
        ``f v/vt`` corners when there are uvs, body frames as ``body_0000.obj``); ``.pc2``
        (float32 cache plus the rest mesh ``<stem>.obj`` next to it; no body); ``.glb``
        (morph-target animation, body as a second animated mesh); ``.usdc`` or ``.usd``
        (binary USD: time-sampled ``UsdGeomMesh`` points, metres, Y-up, body as a second
        mesh; :mod:`clothlayer.formats.usd`).
    clothing : MeshSequence
        ``(T, n, 3)`` frames.
    body : MeshSequence, optional
        ``(T, V, 3)`` body frames (same T).

    Files are written to a temporary file and moved into place (``os.replace``); the output
    is deterministic (same input, same bytes).
    """
    if body is not None and body.n_frames != clothing.n_frames:
        raise ValidationError(f"body has {body.n_frames} frames but the clothing has "
                              f"{clothing.n_frames}", field="body", value=body.n_frames)
    lower = str(path).lower()
    if lower.endswith(".npz"):
        write_npz_meshes(path, clothing, body)
    elif lower.endswith(".zip"):
        with atomic_output(path) as fh:
            encode_obj_zip(fh, clothing, body)
    elif lower.endswith(".pc2"):
        if body is not None:
            raise ValidationError("a .pc2 cache holds one mesh: write the body separately",
                                  file=str(path), field="body")
        write_pc2(path, clothing)
    elif lower.endswith(".glb"):
        write_glb(path, clothing, body)
    elif lower.endswith((".usdc", ".usd")):
        from clothlayer.formats.usd import write_usd  # imports pxr only when asked for

        write_usd(path, clothing, body)
    else:
        raise FormatError("unknown output type (expected .npz, .zip, .pc2, .glb, .usdc or "
                          ".usd)", file=str(path))
