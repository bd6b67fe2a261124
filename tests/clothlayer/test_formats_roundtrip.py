"""Every writer's output reads back to the same sequence; bad inputs get located errors."""

from __future__ import annotations

import io
import shutil
import tarfile
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats import (
    read_body,
    read_glb_sequence,
    read_mesh_sequence,
    read_sequence_npz,
    write_body,
    write_sequence,
    write_sequence_npz,
)
from clothlayer.formats.gltf import read_glb_meshes, split_seams
from clothlayer.formats.obj import format_obj
from clothlayer.formats.ply import parse_ply
from clothlayer.sequence import BodySequence, MeshSequence, Sequence

FAST = settings(max_examples=15, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@st.composite
def mesh_sequences(draw: st.DrawFn, *, uvs: bool | None = None) -> MeshSequence:
    """Small random fixed-topology sequences, with or without uv seams."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(3, 20))
    t = draw(st.integers(1, 5))
    f = draw(st.integers(1, 16))
    scale = draw(st.sampled_from([1e-3, 1.0, 50.0]))
    vertices = rng.normal(size=(t, n, 3)) * scale
    faces = rng.integers(0, n, (f, 3))
    with_uvs = draw(st.booleans()) if uvs is None else uvs
    uv = rng.random((draw(st.integers(1, 12)), 2)) if with_uvs else None
    face_uvs = rng.integers(0, len(uv), (f, 3)) if uv is not None else None
    fps = draw(st.sampled_from([24.0, 25.0, 30.0, 59.94]))
    return MeshSequence(vertices, faces, fps=fps, uvs=uv, face_uvs=face_uvs)


def _same_corners_uv(a: MeshSequence, b: MeshSequence, atol: float = 0.0) -> None:
    assert (a.uvs is None) == (b.uvs is None)
    if a.uvs is not None and b.uvs is not None:
        np.testing.assert_allclose(a.uvs[a.face_uvs], b.uvs[b.face_uvs], atol=atol)


def _tmp() -> Path:
    return Path(tempfile.mkdtemp(prefix="clothlayer-formats-"))


@FAST
@given(seq=mesh_sequences())
def test_npz_round_trip_is_exact(seq: MeshSequence) -> None:
    d = _tmp()
    try:
        body = MeshSequence(seq.vertices * 2, seq.faces, fps=seq.fps)
        write_sequence(d / "s.npz", seq, body)
        back = read_mesh_sequence(d / "s.npz")
        np.testing.assert_array_equal(back.vertices, seq.vertices)
        np.testing.assert_array_equal(back.faces, seq.faces)
        assert back.fps == seq.fps
        _same_corners_uv(back, seq)
        assert back.source == str(d / "s.npz")
    finally:
        shutil.rmtree(d)


@FAST
@given(seq=mesh_sequences())
def test_obj_zip_folder_and_tar_round_trips_are_exact(seq: MeshSequence) -> None:
    d = _tmp()
    try:
        write_sequence(d / "s.zip", seq, seq.with_vertices(seq.vertices + 1))
        first = (d / "s.zip").read_bytes()
        write_sequence(d / "s.zip", seq, seq.with_vertices(seq.vertices + 1))
        assert (d / "s.zip").read_bytes() == first, "zip output must be deterministic"
        with zipfile.ZipFile(d / "s.zip") as zf:
            zf.extractall(d / "folder")  # test-side only: the reader never extracts
            with tarfile.open(d / "s.tar.gz", "w:gz") as tf:
                for name in zf.namelist():
                    data = zf.read(name)
                    info = tarfile.TarInfo(f"frames/{name}")
                    info.size = len(data)
                    tf.addfile(info, io.BytesIO(data))
        for source in ("s.zip", "folder", "s.tar.gz"):
            back = read_mesh_sequence(d / source, fps=seq.fps)
            np.testing.assert_array_equal(back.vertices, seq.vertices)
            np.testing.assert_array_equal(back.faces, seq.faces)
            _same_corners_uv(back, seq)
            body = read_mesh_sequence(d / source, members="body_*.obj")
            np.testing.assert_array_equal(body.vertices, seq.vertices + 1)
    finally:
        shutil.rmtree(d)


@FAST
@given(seq=mesh_sequences())
def test_pc2_round_trip_is_float32_exact_with_its_rest_mesh(seq: MeshSequence) -> None:
    d = _tmp()
    try:
        write_sequence(d / "cache.pc2", seq)
        assert (d / "cache.obj").is_file()
        data = (d / "cache.pc2").read_bytes()
        assert data[:12] == b"POINTCACHE2\0" and len(data) == 32 + seq.vertices.size * 4
        back = read_mesh_sequence(d / "cache.pc2", fps=seq.fps)
        np.testing.assert_array_equal(back.vertices, seq.vertices.astype(np.float32))
        np.testing.assert_array_equal(back.faces, seq.faces)
        _same_corners_uv(back, seq)
    finally:
        shutil.rmtree(d)


@FAST
@given(seq=mesh_sequences())
def test_glb_round_trip_and_trimesh_loads_it(seq: MeshSequence) -> None:
    d = _tmp()
    try:
        body = MeshSequence(seq.vertices[:, :3] + 5, np.array([[0, 1, 2]]), fps=seq.fps)
        write_sequence(d / "s.glb", seq, body)
        back = read_glb_sequence(d / "s.glb")
        scale = np.abs(seq.vertices).max() + 1
        np.testing.assert_allclose(back.vertices, seq.vertices, atol=4e-7 * scale)
        assert back.vertices.shape == seq.vertices.shape  # seam duplicates folded back
        np.testing.assert_array_equal(back.faces, seq.faces)
        assert back.fps == pytest.approx(seq.fps)
        _same_corners_uv(back, seq, atol=1e-6)
        meshes = read_glb_meshes(d / "s.glb")
        # float32 storage: the bound scales with the magnitude, as for the clothing above
        body_scale = np.abs(body.vertices).max() + 1
        np.testing.assert_allclose(meshes["body"].vertices, body.vertices, atol=4e-7 * body_scale)
        scene = trimesh.load(d / "s.glb")
        assert len(scene.geometry) == 2
    finally:
        shutil.rmtree(d)


def test_glb_follows_the_morph_target_layout(tmp_path: Path) -> None:
    import pygltflib

    box = trimesh.creation.box()
    frames = box.vertices[None] + np.linspace(0, 1, 4)[:, None, None] * [0, 0, 1]
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    seq = MeshSequence(frames, box.faces, fps=10, uvs=uvs,
                       face_uvs=np.arange(len(box.faces) * 3).reshape(-1, 3) % 4)
    write_sequence(tmp_path / "s.glb", seq)
    g = pygltflib.GLTF2.load(str(tmp_path / "s.glb"))
    prim = g.meshes[0].primitives[0]
    assert len(prim.targets) == 4
    assert g.meshes[0].extras["targetNames"] == [f"frame_{k:04d}" for k in range(4)]
    for target in prim.targets:
        acc = g.accessors[target["POSITION"]]
        assert acc.min is not None and acc.max is not None
    assert g.accessors[prim.attributes.POSITION].componentType == 5126
    assert g.accessors[prim.indices].componentType == 5125
    sampler = g.animations[0].samplers[0]
    times = g.accessors[sampler.input]
    assert times.count == 4 and times.max == [pytest.approx(0.3)]
    assert g.accessors[sampler.output].count == 16
    assert g.animations[0].channels[0].target.path == "weights"


def test_seam_split_keeps_original_vertices_first() -> None:
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    face_uvs = np.array([[0, 1, 2], [3, 1, 4]])  # vertex 2 has uvs 2 and 3: a seam
    out = split_seams(5, faces, np.random.default_rng(0).random((5, 2)), face_uvs)
    np.testing.assert_array_equal(out.source, [0, 1, 2, 3, 4, 2])
    np.testing.assert_array_equal(out.source[out.faces], faces)


@FAST
@given(seq=mesh_sequences(), with_pose=st.booleans(), with_vertices=st.booleans())
def test_body_and_sequence_npz_round_trips(seq: MeshSequence, with_pose: bool,
                                           with_vertices: bool) -> None:
    rng = np.random.default_rng(seq.n_vertices)
    t = seq.n_frames
    if not (with_pose or with_vertices):
        with_pose = True
    body = BodySequence(
        shape={"height": 0.4, "weight": 0.7, "âge": 0.1},
        pose=rng.normal(size=(t, 5, 3)) if with_pose else None,
        translation=rng.normal(size=(t, 3)) if with_pose else None,
        vertices=rng.normal(size=(t, 6, 3)) if with_vertices else None,
        model="anny:notoes",
    )
    d = _tmp()
    try:
        write_body(d / "body.npz", body)
        with np.load(d / "body.npz", allow_pickle=False) as z:
            assert z["shape_names"].dtype.kind == "U"
        back = read_body(d / "body.npz")
        assert back.shape == body.shape and back.model == body.model
        for key in ("pose", "translation", "vertices"):
            a, b = getattr(back, key), getattr(body, key)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
        full = Sequence("walk/01", seq, body, {"fit": 0.9, "material": [0.1, 2.0, 3.0]})
        write_sequence_npz(d / "seq.npz", full)
        again = read_sequence_npz(d / "seq.npz")
        assert again.name == full.name and again.parameters == full.parameters
        np.testing.assert_array_equal(again.clothing.vertices, seq.vertices)
        np.testing.assert_array_equal(again.clothing.faces, seq.faces)
        assert again.clothing.fps == seq.fps
        assert again.body.shape == body.shape
        assert read_mesh_sequence(d / "seq.npz").n_frames == t  # clothing of a sequence npz
    finally:
        shutil.rmtree(d)


def test_units_and_up_axis_are_converted(tmp_path: Path) -> None:
    v = np.array([[[100.0, 200.0, 300.0], [0, 0, 0], [1, 1, 1]]])
    write_sequence(tmp_path / "s.npz", MeshSequence(v, np.array([[0, 1, 2]])))
    seq = read_mesh_sequence(tmp_path / "s.npz", units="cm", up_axis="y")
    np.testing.assert_allclose(seq.vertices[0, 0], [1.0, -3.0, 2.0])
    with pytest.raises(ValidationError, match="unit") as info:
        read_mesh_sequence(tmp_path / "s.npz", units="ft")  # type: ignore[arg-type]
    assert info.value.field == "units"


def _frames_zip(path: Path, frames: list[bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for k, data in enumerate(frames):
            zf.writestr(f"mesh_{k}.obj", data)
    return path


TRI = np.array([[0, 1, 2]])
V3 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])


def test_changing_vertex_count_names_file_and_frame(tmp_path: Path) -> None:
    four = format_obj(np.vstack([V3, [[1, 1, 1]]]), TRI)
    path = _frames_zip(tmp_path / "s.zip", [format_obj(V3, TRI)] * 2 + [four])
    with pytest.raises(ValidationError, match="4 vertices") as info:
        read_mesh_sequence(path)
    assert info.value.frame == 2 and info.value.file == f"{path}/mesh_2.obj"


def test_changing_faces_are_refused(tmp_path: Path) -> None:
    path = _frames_zip(tmp_path / "s.zip", [format_obj(V3, TRI), format_obj(V3, TRI[:, ::-1])])
    with pytest.raises(ValidationError, match="topology") as info:
        read_mesh_sequence(path)
    assert info.value.frame == 1


def test_nan_vertex_names_member_and_frame(tmp_path: Path) -> None:
    bad = format_obj(V3, TRI).replace(b"v 1.0 0.0 0.0", b"v nan 0.0 0.0")
    path = _frames_zip(tmp_path / "s.zip", [format_obj(V3, TRI)] * 3 + [bad])
    with pytest.raises(ValidationError, match="not finite") as info:
        read_mesh_sequence(path)
    assert info.value.frame == 3 and info.value.file == f"{path}/mesh_3.obj"


def test_unparsable_frame_names_member_and_frame(tmp_path: Path) -> None:
    bad = format_obj(V3, TRI).replace(b"v 1.0 0.0 0.0", b"v 1.0 zero 0.0")
    path = _frames_zip(tmp_path / "s.zip", [format_obj(V3, TRI), bad])
    with pytest.raises(FormatError, match="line 2") as info:
        read_mesh_sequence(path)
    assert info.value.frame == 1 and info.value.file == f"{path}/mesh_1.obj"


def test_face_index_out_of_range_and_empty_sequences(tmp_path: Path) -> None:
    np.savez(tmp_path / "bad.npz", vertices=V3[None], faces=np.array([[0, 1, 7]]))
    with pytest.raises(ValidationError, match="out of range") as info:
        read_mesh_sequence(tmp_path / "bad.npz")
    assert info.value.file == str(tmp_path / "bad.npz") and info.value.value == 7
    np.savez(tmp_path / "empty.npz", vertices=np.zeros((0, 3, 3)), faces=TRI)
    with pytest.raises(ValidationError, match="no frames"):
        read_mesh_sequence(tmp_path / "empty.npz")
    np.savez(tmp_path / "nokeys.npz", verts=V3[None])
    with pytest.raises(ValidationError, match="missing array 'vertices'"):
        read_mesh_sequence(tmp_path / "nokeys.npz")


def test_npz_never_unpickles(tmp_path: Path) -> None:
    np.savez(tmp_path / "pickled.npz", vertices=np.array([V3], dtype=object), faces=TRI)
    with pytest.raises(FormatError, match="object arrays") as info:
        read_mesh_sequence(tmp_path / "pickled.npz")
    assert info.value.field == "vertices"


def test_truncated_pc2_and_wrong_rest_mesh(tmp_path: Path) -> None:
    seq = MeshSequence(np.stack([V3, V3 + 1]), TRI)
    write_sequence(tmp_path / "c.pc2", seq)
    data = (tmp_path / "c.pc2").read_bytes()
    (tmp_path / "c.pc2").write_bytes(data[:-6])
    with pytest.raises(FormatError, match="truncated") as info:
        read_mesh_sequence(tmp_path / "c.pc2")
    assert info.value.file == str(tmp_path / "c.pc2")
    (tmp_path / "c.pc2").write_bytes(data)
    (tmp_path / "other.obj").write_bytes(format_obj(np.vstack([V3, V3]), TRI))
    with pytest.raises(ValidationError, match="rest mesh has 6"):
        read_mesh_sequence(tmp_path / "c.pc2", rest_mesh=tmp_path / "other.obj")


def test_ply_frames_keep_vertex_order(tmp_path: Path) -> None:
    mesh = trimesh.Trimesh(np.random.default_rng(1).random((6, 3)),
                           np.array([[0, 1, 2], [3, 4, 5], [5, 1, 0]]), process=False)
    for binary in (True, False):
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary" if binary else "ascii")
        parsed = parse_ply(data)
        # trimesh writes PLY positions as float32
        np.testing.assert_allclose(parsed.vertices, mesh.vertices, atol=1e-6)
        np.testing.assert_array_equal(parsed.faces, mesh.faces)
    folder = tmp_path / "ply"
    folder.mkdir()
    for k in range(3):
        moved = trimesh.Trimesh(mesh.vertices + k, mesh.faces, process=False)
        (folder / f"f_{k}.ply").write_bytes(trimesh.exchange.ply.export_ply(moved))
    seq = read_mesh_sequence(folder)
    np.testing.assert_allclose(seq.vertices[2], mesh.vertices + 2, atol=1e-6)


def test_rest_mesh_only_for_pc2(tmp_path: Path) -> None:
    write_sequence(tmp_path / "s.npz", MeshSequence(V3[None], TRI))
    with pytest.raises(ValidationError, match="only for .pc2"):
        read_mesh_sequence(tmp_path / "s.npz", rest_mesh=tmp_path / "r.obj")


def test_unknown_extensions(tmp_path: Path) -> None:
    (tmp_path / "x.fbx").write_bytes(b"")
    with pytest.raises(FormatError, match="unknown"):
        read_mesh_sequence(tmp_path / "x.fbx")
    with pytest.raises(FormatError, match="unknown output"):
        write_sequence(tmp_path / "x.fbx", MeshSequence(V3[None], TRI))


def test_sequence_reader_uses_the_fast_path_and_matches_trimesh(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import clothlayer.formats.mesh_sequence as ms

    rng = np.random.default_rng(3)
    frames = rng.normal(size=(5, 6, 3))
    header = b"# exporter 1.0\nmtllib m.mtl\no cloth\n"
    tail = (b"vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl a\n"
            b"f 1/1/1 2/2/1 3/3/1 4/4/1\nf 4/1/1 5/2/1 6/3/1\n")
    blobs = [header + b"".join(b"v %.9f %.9f %.9f\n" % tuple(p) for p in f) + tail
             for f in frames]
    path = _frames_zip(tmp_path / "s.zip", blobs)
    calls = []
    real = ms.parse_obj
    monkeypatch.setattr(ms, "parse_obj", lambda data, name="": calls.append(name) or real(
        data, name=name))
    seq = read_mesh_sequence(path)
    assert calls == ["mesh_0.obj"], "later frames must go through the vertex-only path"
    for k, blob in enumerate(blobs):
        ref = trimesh.load(io.BytesIO(blob), file_type="obj", process=False,
                           maintain_order=True)
        np.testing.assert_array_equal(seq.vertices[k].view(np.int64),
                                      np.asarray(ref.vertices).view(np.int64))
    np.testing.assert_array_equal(seq.faces, [[0, 1, 2], [0, 2, 3], [3, 4, 5]])
    assert seq.uvs is not None and seq.face_uvs is not None


def test_ply_uvs_are_carried(tmp_path: Path) -> None:
    header = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              b"property float z\nproperty float s\nproperty float t\nelement face 1\n"
              b"property list uchar int vertex_indices\nend_header\n")
    data = header + b"0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"
    mesh = parse_ply(data)
    np.testing.assert_array_equal(mesh.vertices, V3)
    assert mesh.uvs is not None
    np.testing.assert_array_equal(mesh.uvs, [[0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(mesh.face_uvs, TRI)
    with pytest.raises(FormatError, match="PLY"):
        parse_ply(b"not a ply")


def test_corrupt_glb_is_a_format_error(tmp_path: Path) -> None:
    write_sequence(tmp_path / "s.glb", MeshSequence(np.stack([V3, V3 + 1]), TRI))
    data = (tmp_path / "s.glb").read_bytes()
    for name, blob in (("cut.glb", data[: len(data) - 30]), ("junk.glb", b"glTF" + b"\0" * 8),
                       ("text.glb", b"hello")):
        (tmp_path / name).write_bytes(blob)
        with pytest.raises(FormatError) as info:
            read_mesh_sequence(tmp_path / name)
        assert info.value.file == str(tmp_path / name)
