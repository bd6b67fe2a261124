"""OBJ parsing: vertex order and count kept, fast path == full parser == trimesh, bit for bit."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats.obj import format_obj, parse_obj, parse_obj_vertices

FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])

#: Textual float forms studios' exporters write (fixed, scientific, signs, integers).
_FORMATS = ("%r", "%.6f", "%.9g", "%.3e", "%+.4f", "%.17g", "%d")


def _trimesh_vertices(data: bytes) -> np.ndarray:
    mesh = trimesh.load(io.BytesIO(data), file_type="obj", process=False, maintain_order=True)
    return np.asarray(mesh.vertices)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


@FAST
@given(
    values=arrays(np.float64, st.tuples(st.integers(3, 30), st.just(3)),
                  elements=st.floats(-1e4, 1e4, allow_nan=False, width=64)),
    fmt=st.sampled_from(_FORMATS),
    crlf=st.booleans(),
)
def test_fast_path_equals_full_parser_and_trimesh_bitwise(values: np.ndarray, fmt: str,
                                                          crlf: bool) -> None:
    n = len(values)
    text = "".join(f"v {fmt % x} {fmt % y} {fmt % z}\n" for x, y, z in values.tolist())
    text += "".join(f"f {i + 1} {i + 2} {i + 3}\n" for i in range(n - 2))
    data = text.replace("\n", "\r\n").encode() if crlf else text.encode()
    full = parse_obj(data).vertices
    fast = parse_obj_vertices(data, n)
    assert fast is not None
    np.testing.assert_array_equal(_bits(fast.vertices), _bits(full))
    np.testing.assert_array_equal(_bits(full), _bits(_trimesh_vertices(data)))


def test_vertex_order_and_count_kept_with_uvs_and_normals() -> None:
    # a quad whose corners have 2 uvs each on a seam; trimesh-style merging would reorder
    data = b"""# exported
mtllib x.mtl
o cloth
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 5 5 5
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
vn 0 0 1
vn 0 0 1
usemtl a
s off
f 1/1/1 2/2/1 3/3/2 4/4/2
f 3/5/1 2/5/1 5/5/1
"""
    mesh = parse_obj(data)
    np.testing.assert_array_equal(mesh.vertices,
                                  [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5]])
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3], [2, 1, 4]])
    assert mesh.uvs is not None and mesh.face_uvs is not None
    np.testing.assert_array_equal(mesh.face_uvs, [[0, 1, 2], [0, 2, 3], [4, 4, 4]])
    assert mesh.n_normals == 2
    fast = parse_obj_vertices(data, 5)
    assert fast is not None
    np.testing.assert_array_equal(fast.vertices, mesh.vertices)
    np.testing.assert_array_equal(_trimesh_vertices(data), mesh.vertices)


def test_polygons_are_fan_triangulated_and_relative_indices_resolve() -> None:
    data = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\nf 1 2 3 5 4\nf -1 -2 -3\n"
    mesh = parse_obj(data)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 4], [0, 4, 3], [4, 3, 2]])


def test_vertices_scattered_between_objects_use_the_masked_fast_path() -> None:
    data = b"o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\n"
    fast = parse_obj_vertices(data, 6)
    assert fast is not None
    np.testing.assert_array_equal(fast.vertices, parse_obj(data).vertices)


def test_fast_path_declines_what_it_cannot_be_sure_of() -> None:
    assert parse_obj_vertices(b"v 0 0 0\nv 1 1 1\n", 3) is None  # count differs
    assert parse_obj_vertices(b"v 0 0 0\nv 1 1 1 1 1 1\n", 2) is None  # ragged rows
    assert parse_obj_vertices(b"v 0 0 0 # c\nv 1 1 1\n", 2) is None  # comment
    assert parse_obj_vertices(b"f 1 2 3\n", 1) is None


@FAST
@given(
    vertices=arrays(np.float64, st.tuples(st.integers(3, 12), st.just(3)),
                    elements=st.floats(-1e6, 1e6, allow_nan=False, width=64)),
    n_faces=st.integers(1, 10),
    with_uvs=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_writer_round_trips_exactly(vertices: np.ndarray, n_faces: int, with_uvs: bool,
                                    seed: int) -> None:
    rng = np.random.default_rng(seed)
    faces = rng.integers(0, len(vertices), (n_faces, 3))
    uvs = rng.random((5, 2)) if with_uvs else None
    face_uvs = rng.integers(0, 5, (n_faces, 3)) if with_uvs else None
    mesh = parse_obj(format_obj(vertices, faces, uvs, face_uvs))
    np.testing.assert_array_equal(_bits(mesh.vertices), _bits(vertices))
    np.testing.assert_array_equal(mesh.faces, faces)
    if with_uvs:
        assert mesh.uvs is not None
        np.testing.assert_array_equal(mesh.uvs, uvs)
        np.testing.assert_array_equal(mesh.face_uvs, face_uvs)
    else:
        assert mesh.uvs is None


@pytest.mark.parametrize(
    ("data", "error", "words"),
    [
        (b"v 1 2\nf 1 1 1\n", FormatError, "line 1"),
        (b"v 0 0 0\nv 1 2 x\n", FormatError, "line 2"),
        (b"v 0 0 0\nf 1 1\n", FormatError, "fewer than 3"),
        (b"v 0 0 0\nf 1 1 9\n", ValidationError, "out of range"),
        (b"v 0 0 0\nf 1 0 1\n", ValidationError, "out of range"),
        (b"v 0 0 0\nvt 0 0\nf 1/1 1/1 1\n", FormatError, "texture coordinates"),
        (b"v 0 0 0\nvt 0 0\nf 1/4 1/1 1/1\n", ValidationError, "uvs"),
        (b"# nothing\n", ValidationError, "no vertices"),
    ],
)
def test_malformed_obj_errors_name_the_line(data: bytes, error: type[Exception],
                                            words: str) -> None:
    with pytest.raises(error, match=words) as info:
        parse_obj(data, name="shirt_0001.obj")
    assert "shirt_0001.obj" in str(info.value)


def _loadtxt(text: bytes) -> np.ndarray:
    return np.loadtxt(io.BytesIO(text.replace(b"v", b" ")), dtype=np.float64, ndmin=2,
                      comments=None)


@FAST
@given(
    # positions as exporters write them: micrometres to kilometres, and zeros
    values=arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)),
                  elements=st.just(0.0) | st.floats(1e-6, 1e4) | st.floats(-1e4, -1e-6)),
    fmt=st.sampled_from(("%.6g", "%.6f", "%.9g", "%.3e", "%+.4f", "%.15g", "%d", "%.8E")),
)
def test_vertex_kernel_takes_the_usual_forms_and_equals_numpy_bitwise(values: np.ndarray,
                                                                      fmt: str) -> None:
    from clothlayer.formats.obj_numbers import parse_v_run

    text = "".join(f"v {fmt % x} {fmt % y}\t{fmt % z} \n" for x, y, z in values.tolist()).encode()
    got = parse_v_run(text, 0, len(text), len(values))
    assert got is not None  # these forms are all inside the exact fast path
    np.testing.assert_array_equal(_bits(got), _bits(_loadtxt(text)))


@pytest.mark.parametrize("line", [
    b"v -0 -0.0 -0e5", b"v .5 5. +1.25", b"v 1e-22 9007199254740992 1e22",
    b"v 0.000000000000000000001 1.000000000000000 -123456789012345",
    b"v 0e999 7E+2 3e-0",
])
def test_vertex_kernel_edge_forms_equal_numpy_bitwise(line: bytes) -> None:
    from clothlayer.formats.obj_numbers import parse_v_run

    text = line + b"\n"
    got = parse_v_run(text, 0, len(text), 1)
    assert got is not None
    np.testing.assert_array_equal(_bits(got), _bits(_loadtxt(text)))


@pytest.mark.parametrize("text", [
    b"v 0.12345678901234567 0 0\n",  # 17 digits: over 2^53, numpy decides
    b"v 1e23 0 0\n", b"v 1e-23 0 0\n", b"v inf 0 0\n", b"v nan 0 0\n",
    b"v 0 0 0 1\n",  # a fourth value (w or colours)
    b"v 0 0\n", b"v 0 0 0 # c\n", b"v 0 0 0x1\n", b"v 1.2.3 0 0\n", b"v - 0 0\n",
    b"v 1e 0 0\n", b"vt 0 0 0\n", b"v 0 0 0\n\n", b"v 0 0 0\nv 1 1 1\n",  # two lines, one asked
])
def test_vertex_kernel_declines_what_numpy_must_decide(text: bytes) -> None:
    from clothlayer.formats.obj_numbers import parse_v_run

    assert parse_v_run(text, 0, len(text), 1) is None


def test_vertex_kernel_declined_runs_still_parse_bitwise_by_numpy() -> None:
    # 17-significant-digit positions (repr of arbitrary doubles) leave the kernel's exact path
    rng = np.random.default_rng(5)
    values = rng.normal(size=(20, 3))
    text = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in values.tolist()).encode()
    fast = parse_obj_vertices(text, 20)
    assert fast is not None
    np.testing.assert_array_equal(_bits(fast.vertices), _bits(values))
