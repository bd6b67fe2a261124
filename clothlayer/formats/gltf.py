"""Binary glTF 2.0 (``.glb``) with the sequence as a morph-target animation.

Layout written by :func:`encode_glb` (read back by :func:`read_glb_meshes`):

- positions in glTF's frame, metres, **Y-up** (the spec's: +Y up, +Z front): a library
  position (x, y, z) (metres, Z-up, facing -Y) is written (x, z, -y), the rotation of
  :func:`clothlayer.sequence.from_canonical_frame`, so the person stands in every glTF viewer;
  ``mesh.extras.clothlayer.upAxis = "Y"`` records it (files written before it, without the key,
  held the library's Z-up positions and are read back as such). Blender's importer turns
  glTF's Y-up into its Z-up, (x, y, z) -> (x, -z, y), which gives back the library's own
  coordinates: ``tests/clothlayer/test_blender_playback.py`` checks it;
- one node + mesh per sequence (``"clothing"``, and ``"body"`` when given), one triangle
  primitive whose base mesh is frame 0: ``POSITION`` float32 (with min/max),
  ``TEXCOORD_0`` float32 when the sequence has uvs, ``indices`` uint32;
- one morph target per frame: ``POSITION`` deltas from frame 0 (float32, with min/max), named
  in ``mesh.extras.targetNames`` (``frame_0000``...), ``mesh.weights`` all zero;
- one animation (``"sequence"``) with a ``weights`` channel per node; its sampler's ``input``
  is the frame times ``k / fps`` and its ``output`` one-hot weight vectors, ``LINEAR``
  interpolation: at a frame's time the frame itself, between two frames a linear blend of
  them. (``STEP`` was tried first: key times are float32, so three.js asked for frame k at the
  float64 time k / fps showed frame k − 1 wherever the float32 key rounded up —
  ``tests/clothlayer/test_glb_threejs.py`` plays the file in three.js and checks this.)

glTF needs one uv per vertex. A vertex with several uvs (on a seam) is duplicated inside the
``.glb`` only: the first ``n`` glTF vertices are the sequence's vertices in order, duplicates
follow, and ``mesh.extras.clothlayer.duplicateOf`` names a uint32 accessor giving the source
vertex of each duplicate, so :func:`read_glb_meshes` restores the original vertex order and
count. UVs follow glTF's convention (``v`` flipped: ``1 - v``). Positions are float32, so a
round trip is exact to float32 precision only.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib as gl

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.archive import PathLike, atomic_output
from clothlayer.sequence import MeshSequence, from_canonical_frame, to_canonical_frame
from clothlayer.typed import FloatArray, IntArray

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


@dataclass(frozen=True)
class _GlbMesh:
    """A sequence re-indexed for glTF: one uv per vertex, duplicates after the originals."""

    source: IntArray  # (m,) original vertex of each glTF vertex
    faces: IntArray  # (F, 3) glTF vertex indices
    uvs: FloatArray | None  # (m, 2) per glTF vertex


def split_seams(n_vertices: int, faces: IntArray, uvs: FloatArray | None,
                face_uvs: IntArray | None) -> _GlbMesh:
    """Give every vertex a single uv by duplicating seam vertices after the originals.

    Parameters
    ----------
    n_vertices : int
    faces : (F, 3) int
    uvs : (n_uv, 2) float or None
    face_uvs : (F, 3) int or None

    Returns
    -------
    _GlbMesh
        ``source (m,)`` with ``source[:n] == arange(n)``, ``faces (F, 3)`` into the ``m``
        glTF vertices and ``uvs (m, 2)`` (zeros for vertices no face uses).
    """
    if uvs is None or face_uvs is None:
        return _GlbMesh(np.arange(n_vertices), faces, None)
    n_uv = max(len(uvs), 1)
    keys = faces.ravel().astype(np.int64) * n_uv + face_uvs.ravel()
    uniq, inverse = np.unique(keys, return_inverse=True)
    vert, uv = uniq // n_uv, uniq % n_uv
    primary = np.ones(len(uniq), bool)
    primary[1:] = vert[1:] != vert[:-1]  # the first uv (sorted) of each vertex keeps its slot
    index = np.where(primary, vert, n_vertices + np.cumsum(~primary) - 1)
    source = np.concatenate([np.arange(n_vertices), vert[~primary]])
    glb_uvs = np.zeros((len(source), 2))
    glb_uvs[index] = uvs[uv]
    return _GlbMesh(source, index[inverse].reshape(-1, 3), glb_uvs)


class _Builder:
    """Accumulates the binary chunk, buffer views and accessors of one glTF file."""

    def __init__(self) -> None:
        self.gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator="clothlayer"))
        self.chunks: list[bytes] = []
        self.size = 0

    def view(self, data: bytes, target: int | None = None, stride: int | None = None) -> int:
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        self.gltf.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.size,
                                                   byteLength=len(data), target=target,
                                                   byteStride=stride))
        self.chunks.append(data)
        self.size += len(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, view: int, array: np.ndarray, kind: str, *, offset: int = 0,
                 bounds: bool = False) -> int:
        count = len(array)
        acc = gl.Accessor(bufferView=view, byteOffset=offset,
                          componentType=_FLOAT if array.dtype == np.float32 else _UINT32,
                          count=count, type=kind)
        if bounds:
            flat = array.reshape(count, -1)
            acc.min = flat.min(axis=0).astype(float).tolist()
            acc.max = flat.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def add(self, array: np.ndarray, kind: str, *, target: int | None = None,
            bounds: bool = False) -> int:
        return self.accessor(self.view(array.tobytes(), target), array, kind, bounds=bounds)


def _add_mesh(b: _Builder, seq: MeshSequence, role: str) -> tuple[int, int]:
    """Add a morph-target mesh and its node; return (node index, number of targets)."""
    glb = split_seams(seq.n_vertices, seq.faces, seq.uvs, seq.face_uvs)
    frames = from_canonical_frame(seq.vertices[:, glb.source], "m", "y")  # (T, m, 3) Y-up
    base = frames[0].astype(np.float32)
    attrs = gl.Attributes(POSITION=b.add(base, "VEC3", target=_ARRAY_BUFFER, bounds=True))
    if glb.uvs is not None:
        tex = np.column_stack([glb.uvs[:, 0], 1.0 - glb.uvs[:, 1]]).astype(np.float32)
        attrs.TEXCOORD_0 = b.add(tex, "VEC2", target=_ARRAY_BUFFER)
    indices = b.add(glb.faces.astype(np.uint32).ravel(), "SCALAR",
                    target=_ELEMENT_ARRAY_BUFFER)
    deltas = (frames - frames[0]).astype(np.float32)  # (T, m, 3)
    # several vertex-attribute accessors share this view: the spec then requires byteStride
    view = b.view(deltas.tobytes(), _ARRAY_BUFFER, stride=12)
    lo, hi = deltas.min(axis=1).astype(float), deltas.max(axis=1).astype(float)
    targets = []
    stride = deltas.shape[1] * 12
    for k in range(seq.n_frames):  # one accessor per frame: glTF metadata, not vertex work
        acc = b.accessor(view, deltas[k], "VEC3", offset=k * stride)
        b.gltf.accessors[acc].min = lo[k].tolist()
        b.gltf.accessors[acc].max = hi[k].tolist()
        targets.append(gl.Attributes(POSITION=acc))
    extras: dict[str, Any] = {"fps": seq.fps, "nVertices": seq.n_vertices, "role": role,
                              "upAxis": "Y"}
    if len(glb.source) > seq.n_vertices:
        extras["duplicateOf"] = b.add(glb.source[seq.n_vertices:].astype(np.uint32), "SCALAR")
    names = [f"frame_{k:04d}" for k in range(seq.n_frames)]
    mesh = gl.Mesh(name=role, weights=[0.0] * seq.n_frames,
                   primitives=[gl.Primitive(attributes=attrs, indices=indices, mode=4,
                                            targets=targets)],
                   extras={"targetNames": names, "clothlayer": extras})
    b.gltf.meshes.append(mesh)
    b.gltf.nodes.append(gl.Node(name=role, mesh=len(b.gltf.meshes) - 1))
    return len(b.gltf.nodes) - 1, seq.n_frames


def encode_glb(clothing: MeshSequence, body: MeshSequence | None = None) -> bytes:
    """Encode a clothing (and optional body) sequence as a morph-animated ``.glb``.

    Parameters
    ----------
    clothing : MeshSequence
        ``(T, n, 3)`` frames.
    body : MeshSequence, optional
        ``(T, V, 3)`` frames with the same number of frames, animated the same way.

    Returns
    -------
    bytes
        The GLB file.
    """
    if body is not None and body.n_frames != clothing.n_frames:
        raise ValidationError(f"body has {body.n_frames} frames, clothing "
                              f"{clothing.n_frames}", field="body", value=body.n_frames)
    b = _Builder()
    nodes = [_add_mesh(b, clothing, "clothing")]
    if body is not None:
        nodes.append(_add_mesh(b, body, "body"))
    b.gltf.scenes = [gl.Scene(name="sequence", nodes=[n for n, _ in nodes])]
    b.gltf.scene = 0
    t = clothing.n_frames
    times = (np.arange(t) / clothing.fps).astype(np.float32)
    inp = b.add(times, "SCALAR", bounds=True)
    out = b.add(np.eye(t, dtype=np.float32).ravel(), "SCALAR")
    anim = gl.Animation(name="sequence")
    for i, (node, _) in enumerate(nodes):
        anim.samplers.append(gl.AnimationSampler(input=inp, output=out, interpolation="LINEAR"))
        anim.channels.append(gl.AnimationChannel(
            sampler=i, target=gl.AnimationChannelTarget(node=node, path="weights")))
    b.gltf.animations = [anim]
    blob = b"".join(b.chunks)
    blob += b"\0" * (-len(blob) % 4)
    b.gltf.buffers = [gl.Buffer(byteLength=len(blob))]
    b.gltf.set_binary_blob(blob)
    return b"".join(b.gltf.save_to_bytes())


def write_glb(path: PathLike, clothing: MeshSequence, body: MeshSequence | None = None
              ) -> None:
    """Write :func:`encode_glb`'s file to ``path`` atomically."""
    data = encode_glb(clothing, body)
    with atomic_output(path) as fh:
        fh.write(data)


def _read_accessor(g: gl.GLTF2, blob: bytes, index: int, name: str) -> np.ndarray:
    try:
        acc = g.accessors[index]
        view = g.bufferViews[acc.bufferView]
        dtype = np.dtype(_DTYPES[acc.componentType]).newbyteorder("<")
        width = _WIDTH[acc.type]
    except (IndexError, KeyError, TypeError) as exc:
        raise FormatError("glTF accessor is malformed", file=name, field="accessors",
                          value=index) from exc
    item = dtype.itemsize * width
    if view.byteStride not in (None, item):
        raise FormatError("interleaved glTF buffer views are not supported", file=name,
                          field="bufferViews", value=acc.bufferView)
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    end = start + acc.count * item
    if end > (view.byteOffset or 0) + view.byteLength or end > len(blob):
        raise FormatError("glTF accessor runs past its buffer (truncated?)", file=name,
                          field="accessors", value=index)
    arr = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
    return arr.reshape(acc.count, width) if width > 1 else arr


def _target_position(target: Any, name: str) -> int:
    """POSITION accessor of a morph target (pygltflib loads targets as plain dicts)."""
    index = target.get("POSITION") if isinstance(target, dict) else target.POSITION
    if not isinstance(index, int):
        raise FormatError("morph target without POSITION", file=name, field="targets")
    return index


def read_glb_meshes(source: PathLike | bytes, *, name: str | None = None
                    ) -> dict[str, MeshSequence]:
    """Read the morph-animated meshes of a ``.glb`` written by :func:`encode_glb`.

    Frames are rebuilt as base + target ``k`` and turned from glTF's Y-up back to the
    library's metres, Z-up; seam duplicates are folded back, so the vertex order and count are
    the original sequence's.

    Returns
    -------
    dict[str, MeshSequence]
        By mesh name (``"clothing"``, ``"body"``).
    """
    label = name or (str(source) if not isinstance(source, bytes) else "<glb>")
    try:
        data = source if isinstance(source, bytes) else Path(source).read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read file: {exc.strerror}", file=label) from exc
    if data[:4] != b"glTF" or len(data) < 12:
        raise FormatError("not a binary glTF file (bad magic)", file=label)
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise FormatError("only glTF 2.0 binary files are supported", file=label,
                          field="version", value=version)
    if length != len(data):
        raise FormatError(f"GLB header says {length} bytes but the file has {len(data)} "
                          "(truncated?)", file=label, field="length", value=len(data))
    try:
        g = gl.GLTF2.load_from_bytes(data)
        blob = g.binary_blob() or b""
    except Exception as exc:  # pygltflib raises assorted errors on corrupt input
        raise FormatError(f"corrupt glTF ({type(exc).__name__}: {exc})", file=label) from exc
    out: dict[str, MeshSequence] = {}
    for i, mesh in enumerate(g.meshes):
        if len(mesh.primitives) != 1:
            raise FormatError("expected one primitive per mesh", file=label,
                              field=f"meshes[{i}].primitives", value=len(mesh.primitives))
        prim = mesh.primitives[0]
        extras = (mesh.extras or {}).get("clothlayer", {})
        base = _read_accessor(g, blob, prim.attributes.POSITION, label).astype(np.float64)
        deltas = [_read_accessor(g, blob, _target_position(t, label), label)
                  for t in prim.targets or []]
        frames: FloatArray = (base[None] + np.asarray(deltas, dtype=np.float64) if deltas
                              else base[None])
        if extras.get("upAxis") == "Y":  # else an older file: the library's Z-up as stored
            frames = to_canonical_frame(frames, "m", "y")
        if prim.indices is None:
            raise FormatError("mesh has no indices", file=label, field=f"meshes[{i}]")
        faces = _read_accessor(g, blob, prim.indices, label).astype(np.int64).reshape(-1, 3)
        n = int(extras.get("nVertices", len(base)))
        source_of = np.arange(len(base))
        if "duplicateOf" in extras:
            source_of[n:] = _read_accessor(g, blob, int(extras["duplicateOf"]), label)
        uvs = face_uvs = None
        if prim.attributes.TEXCOORD_0 is not None:
            tex = _read_accessor(g, blob, prim.attributes.TEXCOORD_0, label).astype(np.float64)
            uvs = np.column_stack([tex[:, 0], 1.0 - tex[:, 1]])
            face_uvs = faces
        out[mesh.name or f"mesh_{i}"] = MeshSequence(
            frames[:, :n], source_of[faces], fps=float(extras.get("fps", 30.0)), uvs=uvs,
            face_uvs=face_uvs, source=label,
        )
    if not out:
        raise ValidationError("the glTF has no meshes", file=label, field="meshes")
    return out


def read_glb_sequence(path: PathLike | bytes, *, mesh: str = "clothing",
                      name: str | None = None) -> MeshSequence:
    """Read one morph-animated mesh (default the clothing) of a ``.glb``."""
    meshes = read_glb_meshes(path, name=name)
    if mesh in meshes:
        return meshes[mesh]
    if mesh == "clothing" and len(meshes) == 1:
        return next(iter(meshes.values()))
    raise ValidationError("no such mesh in the glTF", file=name or str(path), field="mesh",
                          value=mesh)
