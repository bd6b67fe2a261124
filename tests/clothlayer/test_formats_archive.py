"""Archives are untrusted: unsafe names, links, truncation and zip bombs get clear errors."""

from __future__ import annotations

import io
import struct
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats import read_mesh_sequence
from clothlayer.formats.archive import Budget, TarContainer, ZipContainer, natural_key
from clothlayer.formats.obj import format_obj

TRI = np.array([[0, 1, 2]])


def _frame(z: float = 0.0) -> bytes:
    return format_obj(np.array([[0, 0, z], [1, 0, z], [0, 1, z]], float), TRI)


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def test_natural_sort() -> None:
    names = ["mesh_10.obj", "mesh_2.obj", "mesh_1.obj", "a/mesh_3.obj"]
    assert sorted(names, key=natural_key) == ["a/mesh_3.obj", "mesh_1.obj", "mesh_2.obj",
                                              "mesh_10.obj"]


def test_frames_are_read_in_natural_order(tmp_path: Path) -> None:
    path = _zip(tmp_path / "s.zip", {f"mesh_{k}.obj": _frame(k) for k in (10, 2, 1)})
    seq = read_mesh_sequence(path)
    np.testing.assert_array_equal(seq.vertices[:, 0, 2], [1, 2, 10])


@pytest.mark.parametrize("member", ["../../x.obj", "a/../../x.obj", "/etc/x.obj",
                                    "C:/x.obj", "..\\x.obj"])
def test_unsafe_zip_member_names_are_refused(tmp_path: Path, member: str) -> None:
    path = _zip(tmp_path / "evil.zip", {"mesh_0.obj": _frame(), member: _frame()})
    with pytest.raises(FormatError) as info:
        read_mesh_sequence(path)
    assert info.value.file == str(path) and info.value.value == member


def test_unsafe_tar_members_are_refused(tmp_path: Path) -> None:
    for kind in ("symlink", "hardlink", "device", "dotdot", "absolute"):
        path = tmp_path / f"{kind}.tar"
        with tarfile.open(path, "w") as tf:
            data = _frame()
            info = tarfile.TarInfo("mesh_0.obj")
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
            bad = tarfile.TarInfo({"dotdot": "../../x.obj",
                                   "absolute": "/tmp/x.obj"}.get(kind, "mesh_1.obj"))
            if kind == "symlink":
                bad.type, bad.linkname = tarfile.SYMTYPE, "/etc/passwd"
            elif kind == "hardlink":
                bad.type, bad.linkname = tarfile.LNKTYPE, "mesh_0.obj"
            elif kind == "device":
                bad.type = tarfile.CHRTYPE
            else:
                bad.size = len(data)
            tf.addfile(bad, io.BytesIO(data) if bad.isfile() else None)
        with pytest.raises(FormatError, match="link|device|escapes|absolute") as info:
            read_mesh_sequence(path)
        assert info.value.file == str(path)


@pytest.mark.parametrize("suffix", [".tar", ".tar.gz"])
def test_tar_sequences_are_read(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"s{suffix}"
    with tarfile.open(path, "w:gz" if suffix.endswith("gz") else "w") as tf:
        for k in range(4):
            data = _frame(k)
            info = tarfile.TarInfo(f"seq/mesh_{k}.obj")
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    seq = read_mesh_sequence(path)
    np.testing.assert_array_equal(seq.vertices[:, 0, 2], [0, 1, 2, 3])


def test_truncated_and_corrupt_archives_name_the_file(tmp_path: Path) -> None:
    good = _zip(tmp_path / "good.zip", {f"mesh_{k}.obj": _frame(k) for k in range(3)})
    data = good.read_bytes()
    for name, blob in (("cut.zip", data[: len(data) // 2]), ("junk.zip", b"not a zip"),
                       ("cut.tar.gz", b"\x1f\x8b" + data[:50])):
        path = tmp_path / name
        path.write_bytes(blob)
        with pytest.raises(FormatError) as info:
            read_mesh_sequence(path)
        assert info.value.file == str(path)
    # flip bytes inside the first member's compressed data: CRC/inflate must catch it
    flipped = bytearray(data)
    offset = 30 + len("mesh_0.obj") + 5
    flipped[offset:offset + 8] = b"\xff" * 8
    path = tmp_path / "flipped.zip"
    path.write_bytes(bytes(flipped))
    with pytest.raises(FormatError, match="corrupt|truncated"):
        read_mesh_sequence(path)


def test_truncated_tar_gz(tmp_path: Path) -> None:
    path = tmp_path / "s.tar.gz"
    with tarfile.open(path, "w:gz") as tf:
        for k in range(3):
            data = _frame(k) * 50
            info = tarfile.TarInfo(f"mesh_{k}.obj")
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) - 40])
    with pytest.raises(FormatError) as info:
        read_mesh_sequence(path)
    assert info.value.file == str(path)


def test_zip_bomb_refused_from_headers(tmp_path: Path) -> None:
    path = tmp_path / "bomb.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("mesh_0.obj", _frame())
        with zf.open("zeros.obj", "w") as fh:
            chunk = b"\0" * (1 << 22)
            for _ in range(50):  # 200 MiB of zeros, ~200 kB compressed
                fh.write(chunk)
    assert path.stat().st_size < 1_000_000
    with pytest.raises(FormatError, match="zip bomb") as info:
        read_mesh_sequence(path)
    assert info.value.field == "max_ratio"
    with pytest.raises(FormatError, match="over the limit") as info:
        read_mesh_sequence(path, max_total_bytes=10_000_000, max_ratio=1e9)
    assert info.value.field == "max_total_bytes"


def test_lying_zip_header_cannot_bypass_the_limits(tmp_path: Path) -> None:
    big = b"v 0 0 0\n" * 200_000  # 1.6 MB that deflates well
    path = _zip(tmp_path / "liar.zip", {"mesh_0.obj": big})
    data = bytearray(path.read_bytes())
    # rewrite the declared uncompressed size (local header and central directory) to 100
    local = data.find(b"PK\x03\x04")
    struct.pack_into("<I", data, local + 22, 100)
    central = data.find(b"PK\x01\x02")
    struct.pack_into("<I", data, central + 24, 100)
    path.write_bytes(bytes(data))
    container = ZipContainer(path, budget=Budget(max_total_bytes=1000))
    with pytest.raises(FormatError, match="larger than its header"):
        container.read("mesh_0.obj")
    container.close()


def test_streamed_bytes_count_against_the_budget(tmp_path: Path) -> None:
    path = _zip(tmp_path / "s.zip", {f"mesh_{k}.obj": _frame(k) for k in range(3)})
    budget = Budget(max_total_bytes=10_000)
    container = ZipContainer(path, budget=budget)
    budget.used = budget.max_total_bytes - 10  # as if earlier members had used it up
    with pytest.raises(FormatError, match="exceeds the limit"):
        container.read("mesh_1.obj")
    container.close()


def test_tar_budget_stops_the_header_scan(tmp_path: Path) -> None:
    path = tmp_path / "s.tar"
    with tarfile.open(path, "w") as tf:
        for k in range(3):
            data = b"x" * 5000
            info = tarfile.TarInfo(f"mesh_{k}.obj")
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    with pytest.raises(FormatError, match="over the limit"):
        TarContainer(path, budget=Budget(max_total_bytes=8000))


def test_empty_archives_and_folders(tmp_path: Path) -> None:
    empty = _zip(tmp_path / "empty.zip", {})
    readme = _zip(tmp_path / "readme.zip", {"README.txt": b"hello"})
    folder = tmp_path / "folder"
    folder.mkdir()
    for path in (empty, readme, folder):
        with pytest.raises(ValidationError, match="no .obj or .ply"):
            read_mesh_sequence(path)


def test_macos_junk_members_are_ignored(tmp_path: Path) -> None:
    path = _zip(tmp_path / "mac.zip", {"mesh_0.obj": _frame(), "__MACOSX/._mesh_0.obj": b"\0",
                                       "._mesh_1.obj": b"\0\1"})
    assert read_mesh_sequence(path).n_frames == 1


def test_zip_symlink_member_refused(tmp_path: Path) -> None:
    path = tmp_path / "link.zip"
    with zipfile.ZipFile(path, "w") as zf:
        info = zipfile.ZipInfo("mesh_0.obj")
        info.external_attr = (0o120777 << 16)
        zf.writestr(info, "/etc/passwd")
    with pytest.raises(FormatError, match="symlink"):
        read_mesh_sequence(path)


def test_corrupt_member_read_ahead_in_the_background_names_it(tmp_path: Path) -> None:
    frames = {f"mesh_{k}.obj": _frame(k) * 20 for k in range(6)}
    path = _zip(tmp_path / "s.zip", frames)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("mesh_4.obj")
    start = info.header_offset + 30 + len("mesh_4.obj") + 10
    data[start:start + 20] = bytes(20)
    path.write_bytes(bytes(data))
    with pytest.raises(FormatError, match="corrupt|truncated") as err:
        read_mesh_sequence(path)
    assert err.value.value == "mesh_4.obj" and err.value.file == str(path)
    assert err.value.frame == 4


def test_zip_sequence_read_and_parsed_by_threads_equals_each_member_parsed_alone(
        tmp_path: Path) -> None:
    # enough members for the read-ahead threads, each frame's numbers in another textual form
    from clothlayer.formats.obj import parse_obj

    rng = np.random.default_rng(7)
    forms = ("%.6g", "%r", "%.4f", "%.3e")
    path = tmp_path / "seq.zip"
    frames = []
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for i in range(12):
            v = rng.normal(size=(500, 3))
            fmt = forms[i % len(forms)]
            text = "".join(f"v {fmt % x} {fmt % y} {fmt % z}\n" for x, y, z in v.tolist())
            data = (text + "f 1 2 3\nf 2 3 4\n").encode()
            frames.append(parse_obj(data).vertices)
            zf.writestr(f"frame_{i}.obj", data)
    seq = read_mesh_sequence(path)
    np.testing.assert_array_equal(seq.vertices.view(np.int64), np.stack(frames).view(np.int64))
