"""USD export: the written ``.usdc`` opened with usd-core is the sequence, frame by frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from clothlayer.errors import ValidationError
from clothlayer.formats import write_sequence
from clothlayer.formats.usd import uv_layout, write_usd
from clothlayer.sequence import MeshSequence, from_canonical_frame, to_canonical_frame

Usd = pytest.importorskip("pxr.Usd")
from pxr import UsdGeom  # noqa: E402

#: 0.1 mm: float32 points of a person-sized mesh are good to ~0.1 um, far inside it.
ATOL_M = 1e-4


def _tube(n_frames: int, fps: float, *, seam_uvs: bool = True, rings: int = 8, around: int = 16,
          seed: int = 0) -> MeshSequence:
    """A skirt-like tube, Z-up metres, swaying; uvs with a seam (faceVarying) or per vertex."""
    rng = np.random.default_rng(seed)
    angle = np.linspace(0, 2 * np.pi, around, endpoint=False)
    height = np.linspace(0.6, 1.0, rings)
    ring, col = np.meshgrid(np.arange(rings), np.arange(around), indexing="ij")
    rest = np.stack([0.25 * np.cos(angle)[col], 0.2 * np.sin(angle)[col], height[ring]],
                    axis=-1).reshape(-1, 3)
    a = (ring[:-1] * around + col[:-1]).ravel()
    b = (ring[:-1] * around + (col[:-1] + 1) % around).ravel()
    c, d = a + around, b + around
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    t = np.arange(n_frames) / fps
    sway = np.stack([0.05 * np.sin(2 * np.pi * t), 0.02 * np.cos(3 * t), 0 * t], axis=1)
    vertices = rest[None] + sway[:, None] * (1.0 - rest[None, :, 2:]) * 3
    vertices = vertices + rng.normal(scale=1e-3, size=vertices.shape)
    if seam_uvs:  # one extra column of uvs closes the tube: vertices on the seam have two
        grid = np.stack(np.meshgrid(np.arange(around + 1) / around,
                                    np.arange(rings) / (rings - 1)), -1).reshape(-1, 2)
        a_uv = (ring[:-1] * (around + 1) + col[:-1]).ravel()  # the wrap face uses u = 1
        b_uv, c_uv, d_uv = a_uv + 1, a_uv + around + 1, a_uv + around + 2
        face_uvs = np.concatenate([np.stack([a_uv, b_uv, d_uv], 1),
                                   np.stack([a_uv, d_uv, c_uv], 1)])
        return MeshSequence(vertices, faces, fps=fps, uvs=grid, face_uvs=face_uvs)
    uvs = rng.random((len(rest), 2))
    return MeshSequence(vertices, faces, fps=fps, uvs=uvs, face_uvs=faces.copy())


def _body(clothing: MeshSequence) -> MeshSequence:
    """A stand-in body inside the tube, 1.7 m tall, following its sway."""
    body = _tube(clothing.n_frames, clothing.fps, seed=1)
    v = body.vertices * np.array([0.5, 0.5, 1.7])
    return MeshSequence(v, body.faces, fps=clothing.fps)


def _mesh(stage: object, role: str = "clothing") -> UsdGeom.Mesh:
    prim = stage.GetPrimAtPath(f"/sequence/{role}")  # type: ignore[attr-defined]
    assert prim.IsValid() and prim.IsA(UsdGeom.Mesh), role
    return UsdGeom.Mesh(prim)


@pytest.mark.parametrize("fps", [24.0, 30.0, 59.94])
def test_usdc_time_codes_metadata_and_points(tmp_path: Path, fps: float) -> None:
    seq = _tube(17, fps)
    path = tmp_path / "walk.usdc"
    write_usd(path, seq)
    stage = Usd.Stage.Open(str(path))
    assert stage.GetRootLayer().GetFileFormat().formatId == "usdc"
    assert stage.GetStartTimeCode() == 0.0
    assert stage.GetEndTimeCode() == 16.0
    assert stage.GetTimeCodesPerSecond() == pytest.approx(fps)
    assert stage.GetFramesPerSecond() == pytest.approx(fps)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/sequence"
    mesh = _mesh(stage)
    points = mesh.GetPointsAttr()
    assert list(points.GetTimeSamples()) == [float(k) for k in range(17)]
    for k in (0, 8, 16):
        usd_points = np.asarray(points.Get(Usd.TimeCode(k)), dtype=np.float64)
        # stage frame (metres, Y-up) back to the library's (metres, Z-up)
        assert_allclose(to_canonical_frame(usd_points, "m", "y"), seq.vertices[k], atol=ATOL_M)
        lo, hi = np.asarray(mesh.GetExtentAttr().Get(Usd.TimeCode(k)))
        assert_allclose(lo, usd_points.min(axis=0), atol=1e-6)
        assert_allclose(hi, usd_points.max(axis=0), atol=1e-6)
    # the person stands along +Y: heights of the tube (Z in the library) are the stage's Y
    first = np.asarray(points.Get(Usd.TimeCode(0)))
    assert_allclose(first[:, 1], seq.vertices[0, :, 2], atol=ATOL_M)
    assert not stage.GetPrimAtPath("/sequence/body").IsValid()


def test_usdc_topology_is_the_sequences_triangles(tmp_path: Path) -> None:
    seq = _tube(3, 30.0)
    write_usd(tmp_path / "s.usdc", seq)
    stage = Usd.Stage.Open(str(tmp_path / "s.usdc"))  # held: its prims die with it
    mesh = _mesh(stage)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
    assert_array_equal(counts, np.full(len(seq.faces), 3))
    assert_array_equal(indices.reshape(-1, 3), seq.faces)
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
    assert mesh.GetDoubleSidedAttr().Get() is True


def test_seam_uvs_are_face_varying_and_per_vertex_uvs_are_vertex(tmp_path: Path) -> None:
    seam = _tube(2, 30.0, seam_uvs=True)
    assert uv_layout(seam.n_vertices, seam.faces, seam.uvs, seam.face_uvs) == "faceVarying"
    write_usd(tmp_path / "seam.usdc", seam)
    stage = Usd.Stage.Open(str(tmp_path / "seam.usdc"))  # held: its prims die with it
    pv = UsdGeom.PrimvarsAPI(_mesh(stage)).GetPrimvar("st")
    assert pv.GetInterpolation() == UsdGeom.Tokens.faceVarying
    assert pv.GetTypeName() == "texCoord2f[]"
    corners = np.asarray(pv.ComputeFlattened(), dtype=np.float64)  # (3F, 2) per face corner
    assert seam.uvs is not None and seam.face_uvs is not None
    assert_allclose(corners, seam.uvs[seam.face_uvs.ravel()], atol=1e-7)

    per_vertex = _tube(2, 30.0, seam_uvs=False)
    write_usd(tmp_path / "vertex.usdc", per_vertex)
    stage = Usd.Stage.Open(str(tmp_path / "vertex.usdc"))
    pv = UsdGeom.PrimvarsAPI(_mesh(stage)).GetPrimvar("st")
    assert pv.GetInterpolation() == UsdGeom.Tokens.vertex and not pv.IsIndexed()
    assert per_vertex.uvs is not None
    assert_allclose(np.asarray(pv.Get()), per_vertex.uvs, atol=1e-7)

    bare = MeshSequence(seam.vertices, seam.faces, fps=30.0)
    write_usd(tmp_path / "bare.usdc", bare)
    stage = Usd.Stage.Open(str(tmp_path / "bare.usdc"))
    mesh = _mesh(stage)
    assert not UsdGeom.PrimvarsAPI(mesh).HasPrimvar("st")


def test_body_is_a_second_time_sampled_mesh(tmp_path: Path) -> None:
    clothing = _tube(9, 25.0)
    body = _body(clothing)
    write_usd(tmp_path / "both.usdc", clothing, body)
    stage = Usd.Stage.Open(str(tmp_path / "both.usdc"))
    mesh = _mesh(stage, "body")
    assert mesh.GetDoubleSidedAttr().Get() is False
    assert_array_equal(np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3),
                       body.faces)
    for k in (0, 4, 8):
        points = np.asarray(mesh.GetPointsAttr().Get(Usd.TimeCode(k)), dtype=np.float64)
        assert_allclose(to_canonical_frame(points, "m", "y"), body.vertices[k], atol=ATOL_M)
    with pytest.raises(ValidationError) as err:
        write_usd(tmp_path / "bad.usdc", clothing, MeshSequence(body.vertices[:3], body.faces))
    assert err.value.field == "body"


def test_centimetres_z_up_stage(tmp_path: Path) -> None:
    seq = _tube(5, 30.0)
    write_usd(tmp_path / "cm.usdc", seq, units="cm", up_axis="z")
    stage = Usd.Stage.Open(str(tmp_path / "cm.usdc"))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    for k in (0, 2, 4):
        points = np.asarray(_mesh(stage).GetPointsAttr().Get(Usd.TimeCode(k)), np.float64)
        assert_allclose(points * 0.01, seq.vertices[k], atol=ATOL_M)


def test_write_sequence_picks_usd_by_suffix_with_the_same_bytes(tmp_path: Path) -> None:
    clothing = _tube(6, 30.0)
    body = _body(clothing)
    write_sequence(tmp_path / "a.usdc", clothing, body)
    write_sequence(tmp_path / "b.USD", clothing, body)
    data = (tmp_path / "a.usdc").read_bytes()
    assert data[:8] == b"PXR-USDC"  # the binary crate, also behind the .usd suffix
    assert data == (tmp_path / "b.USD").read_bytes()  # deterministic
    stage = Usd.Stage.Open(str(tmp_path / "b.USD"))
    assert _mesh(stage, "body").GetPointsAttr().GetNumTimeSamples() == 6
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left


def test_bad_options_name_the_field(tmp_path: Path) -> None:
    seq = _tube(2, 30.0)
    for kwargs, field in (({"units": "ft"}, "units"), ({"up_axis": "x"}, "up_axis")):
        with pytest.raises(ValidationError) as err:
            write_usd(tmp_path / "x.usdc", seq, **kwargs)  # type: ignore[arg-type]
        assert err.value.field == field
    with pytest.raises(ValidationError) as err:
        write_usd(tmp_path / "x.abc", seq)
    assert err.value.field == "path"


@pytest.mark.parametrize("units", ["m", "cm", "mm"])
@pytest.mark.parametrize("up_axis", ["y", "z"])
def test_from_canonical_frame_inverts_to_canonical_frame(units: str, up_axis: str) -> None:
    v = np.random.default_rng(3).normal(size=(4, 7, 3))
    there = from_canonical_frame(v, units, up_axis)  # type: ignore[arg-type]
    assert_allclose(to_canonical_frame(there, units, up_axis), v,  # type: ignore[arg-type]
                    rtol=1e-12, atol=1e-12)
    # a rotation, not a mirror: handedness (the sign of the triple product) is kept
    assert np.linalg.det(from_canonical_frame(np.eye(3), "m", up_axis)) == pytest.approx(1.0)


# --- reading: a USD mesh cache as an upload -------------------------------------------------

QUADS_USDA = """#usda 1.0
(
    metersPerUnit = 0.01
    upAxis = "Y"
    timeCodesPerSecond = 24
    startTimeCode = 1001
    endTimeCode = 1003
)

def Xform "cache"
{
    def Mesh "cloth"
    {
        int[] faceVertexCounts = [4, 3]
        int[] faceVertexIndices = [0, 1, 2, 3, 1, 4, 2]
        uniform token orientation = "leftHanded"
        point3f[] points.timeSamples = {
            1001: [(0, 0, 0), (100, 0, 0), (100, 100, 0), (0, 100, 0), (200, 50, 0)],
            1002: [(0, 0, 10), (100, 0, 10), (100, 100, 10), (0, 100, 10), (200, 50, 10)],
            1003: [(0, 0, 20), (100, 0, 20), (100, 100, 20), (0, 100, 20), (200, 50, 20)],
        }
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5)] (
            interpolation = "faceVarying"
        )
        int[] primvars:st:indices = [0, 1, 2, 3, 4, 4, 4]
    }
}
"""


def test_written_usd_reads_back_as_the_sequence(tmp_path: Path) -> None:
    from clothlayer.formats import read_mesh_sequence

    clothing = _tube(5, 25.0)
    body = _body(clothing)
    for options, name in (({}, "m_y.usdc"), ({"units": "cm", "up_axis": "z"}, "cm_z.usd")):
        write_usd(tmp_path / name, clothing, body, **options)  # type: ignore[arg-type]
        back = read_mesh_sequence(tmp_path / name)
        assert_allclose(back.vertices, clothing.vertices, atol=ATOL_M)  # the clothing, not body
        assert_array_equal(back.faces, clothing.faces)
        assert back.fps == pytest.approx(25.0)
        assert back.uvs is not None and back.face_uvs is not None
        assert clothing.uvs is not None and clothing.face_uvs is not None
        assert_allclose(back.uvs[back.face_uvs], clothing.uvs[clothing.face_uvs], atol=1e-7)
    from clothlayer.formats.usd import read_usd_sequence

    only_body = read_usd_sequence(tmp_path / "m_y.usdc", mesh="/sequence/body")
    assert_allclose(only_body.vertices, body.vertices, atol=ATOL_M)


def test_a_dcc_cache_with_quads_cm_y_up_and_frame_numbers(tmp_path: Path) -> None:
    from clothlayer.formats import read_mesh_sequence

    (tmp_path / "cloth.usda").write_text(QUADS_USDA)
    seq = read_mesh_sequence(tmp_path / "cloth.usda")
    assert seq.n_frames == 3 and seq.fps == 24.0  # time codes 1001-1003, one per frame
    # the quad fans into two triangles; left-handed winding flipped to counter-clockwise
    assert_array_equal(seq.faces, [[0, 2, 1], [0, 3, 2], [1, 2, 4]])
    # centimetres Y-up -> metres Z-up: file (x, y, z) is (x, -z, y) in the library
    assert_allclose(seq.vertices[2, 2], [1.0, -0.2, 1.0], atol=1e-9)
    assert seq.uvs is not None and seq.face_uvs is not None
    assert_array_equal(seq.face_uvs, [[0, 2, 1], [0, 3, 2], [4, 4, 4]])
    # an explicit fps wins over the layer's
    assert read_mesh_sequence(tmp_path / "cloth.usda", fps=48.0).fps == 48.0


@pytest.mark.parametrize("text, field, frame", [
    # a static mesh: no time samples
    ("def Mesh \"m\" {\n int[] faceVertexCounts = [3]\n int[] faceVertexIndices = [0, 1, 2]\n"
     " point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]\n}\n", "points", None),
    # the mesh behind a reference is not followed (the server opens no other file)
    ("def Xform \"m\" (\n prepend references = @/etc/other.usda@\n)\n{\n}\n", "points", None),
    # a frame with another point count
    ("def Mesh \"m\" {\n int[] faceVertexCounts = [3]\n int[] faceVertexIndices = [0, 1, 2]\n"
     " point3f[] points.timeSamples = {\n  0: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],\n"
     "  1: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],\n  2: [(0, 0, 0), (1, 0, 0)],\n }\n}\n",
     "points", 2),
    # time samples at uneven steps
    ("def Mesh \"m\" {\n int[] faceVertexCounts = [3]\n int[] faceVertexIndices = [0, 1, 2]\n"
     " point3f[] points.timeSamples = {\n  0: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],\n"
     "  1: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],\n  5: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],\n }\n}\n",
     "points", None),
    # no topology
    ("def Mesh \"m\" {\n point3f[] points.timeSamples = {\n  0: [(0, 0, 0), (1, 0, 0), (0, 1, 0)],"
     "\n }\n}\n", "faceVertexCounts", None),
])
def test_usd_without_a_usable_time_sampled_mesh_is_refused(tmp_path: Path, text: str,
                                                             field: str, frame: int | None
                                                             ) -> None:
    from clothlayer.formats import read_mesh_sequence

    (tmp_path / "bad.usda").write_text("#usda 1.0\n\n" + text)
    with pytest.raises(ValidationError) as err:
        read_mesh_sequence(tmp_path / "bad.usda")
    assert err.value.field == field and err.value.frame == frame
    assert err.value.file == str(tmp_path / "bad.usda")


def test_corrupt_usd_is_a_format_error(tmp_path: Path) -> None:
    from clothlayer.errors import FormatError
    from clothlayer.formats import read_mesh_sequence

    seq = _tube(3, 30.0)
    write_usd(tmp_path / "ok.usdc", seq)
    data = (tmp_path / "ok.usdc").read_bytes()
    for name, content in (("garbage.usdc", b"not usd at all" * 20),
                          ("cut.usdc", data[: len(data) // 2]), ("text.usd", b"#usda 1.0\n(((")):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(FormatError) as err:
            read_mesh_sequence(tmp_path / name)
        assert err.value.file == str(tmp_path / name)


def test_usd_member_of_an_archive_reads_from_bytes(tmp_path: Path) -> None:
    from clothlayer.formats.mesh_sequence import read_mesh_bytes

    seq = _tube(4, 30.0)
    write_usd(tmp_path / "s.usdc", seq)
    for name, data in (("take/s.usdc", (tmp_path / "s.usdc").read_bytes()),
                       ("take/q.usda", QUADS_USDA.encode())):
        back = read_mesh_bytes(data, name)
        assert back.source == name and back.n_frames in (3, 4)
    assert_allclose(read_mesh_bytes((tmp_path / "s.usdc").read_bytes(), "s.usdc").vertices,
                    seq.vertices, atol=ATOL_M)
    with pytest.raises(ValidationError) as err:
        read_mesh_bytes(b"#usda 1.0\n", "bundle.zip/empty.usda")
    assert err.value.file == "bundle.zip/empty.usda" and err.value.field == "points"


def test_usd_cores_validators_find_nothing(tmp_path: Path) -> None:
    """Every validator usd-core ships (stage metadata, encapsulation, attribute types,
    composition...) passes the written file: what usdchecker would say."""
    from pxr import UsdValidation

    clothing = _tube(5, 30.0)
    write_usd(tmp_path / "s.usdc", clothing, _body(clothing))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert any(v.GetMetadata().name == "usdGeomValidators:StageMetadataChecker"
               for v in validators)
    stage = Usd.Stage.Open(str(tmp_path / "s.usdc"))
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [(e.GetName(), e.GetMessage()) for e in errors] == []


def test_points_beyond_the_byte_limit_are_refused_before_reading_them(tmp_path: Path) -> None:
    from clothlayer.errors import FormatError
    from clothlayer.formats import read_mesh_sequence

    seq = _tube(10, 30.0)  # 128 points x 10 samples x 24 bytes = 30720 bytes as float64
    write_usd(tmp_path / "s.usdc", seq)
    assert read_mesh_sequence(tmp_path / "s.usdc", max_total_bytes=30720).n_frames == 10
    with pytest.raises(FormatError) as err:
        read_mesh_sequence(tmp_path / "s.usdc", max_total_bytes=30719)
    assert err.value.field == "max_total_bytes"
