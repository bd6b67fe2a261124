"""Dataset bundles: round trips, every clothing source kind, and manifest errors by field path."""

from __future__ import annotations

import io
import json
import re
import shutil
import tarfile
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clothlayer.errors import FormatError, ValidationError
from clothlayer.formats import read_bundle, write_body, write_bundle, write_sequence
from clothlayer.formats.manifest import dataset_schema, parse_manifest
from clothlayer.formats.npz import body_arrays
from clothlayer.formats.obj import format_obj
from clothlayer.sequence import BodySequence, Dataset, MeshSequence, Sequence

REPO = Path(__file__).resolve().parents[2]
T = 3
#: A 1.7 m tall "dressed person" triangle fan: clothing and body meshes of plausible size.
PERSON = np.array([[0, 0, 0], [0.4, 0, 0.9], [0, 0.3, 1.7], [0.2, 0.2, 0.5]])
FACES = np.array([[0, 1, 2], [0, 2, 3]])


def _clothing(offset: float = 0.0, scale: float = 1.0) -> MeshSequence:
    frames = np.stack([PERSON + [0, 0, 0.01 * k + offset] for k in range(T)]) * scale
    return MeshSequence(frames, FACES, fps=30.0, uvs=np.array([[0, 0], [1, 0], [0, 1.0]]),
                        face_uvs=np.array([[0, 1, 2], [0, 2, 1]]))


def _body(with_vertices: bool = True, scale: float = 1.0) -> BodySequence:
    rng = np.random.default_rng(0)
    return BodySequence({"height": 0.5}, rng.normal(size=(T, 4, 3)) * 0.1,
                        np.zeros((T, 3)),
                        vertices=np.stack([PERSON * scale] * T) if with_vertices else None)


def _dataset(params: list[dict[str, Any]]) -> Dataset:
    return Dataset(tuple(Sequence(f"take {i}", _clothing(0.01 * i), _body(), p)
                         for i, p in enumerate(params)), name="skirts")


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    fits=st.lists(st.floats(0.5, 1.5), min_size=1, max_size=3),
    material=st.booleans(),
    as_zip=st.booleans(),
)
def test_bundle_round_trip(fits: list[float], material: bool, as_zip: bool) -> None:
    params = [{"fit": f, **({"material": [f, 2.0]} if material else {})} for f in fits]
    ds = _dataset(params)
    d = Path(tempfile.mkdtemp(prefix="clothlayer-bundle-"))
    try:
        target = d / ("b.zip" if as_zip else "b")
        write_bundle(target, ds)
        back = read_bundle(target)
        assert back.name == "skirts"
        assert [s.name for s in back.sequences] == [s.name for s in ds.sequences]
        for a, b in zip(back.sequences, ds.sequences, strict=True):
            np.testing.assert_array_equal(a.clothing.vertices, b.clothing.vertices)
            np.testing.assert_array_equal(a.clothing.faces, b.clothing.faces)
            assert a.parameters == b.parameters and a.body.shape == b.body.shape
        if as_zip:
            again = d / "again.zip"
            write_bundle(again, ds)
            assert again.read_bytes() == target.read_bytes(), "zip bundles are deterministic"
    finally:
        shutil.rmtree(d)


def _write_body(path: Path, **kw: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_body(path, _body(**kw))


def _manifest(sequences: list[dict[str, Any]], **top: Any) -> dict[str, Any]:
    return {"format": "clothlayer-dataset", "version": 1, "name": "captures", "units": "m",
            "up_axis": "z", "fps": 30, **top, "sequences": sequences}


def _folder_bundle(root: Path, manifest: dict[str, Any] | str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    text = manifest if isinstance(manifest, str) else json.dumps(manifest, indent=2)
    (root / "dataset.json").write_text(text)
    return root


def test_every_clothing_source_kind(tmp_path: Path) -> None:
    root = tmp_path / "bundle"
    cm = _clothing(scale=100.0)  # centimetres, and Y-up for one of them
    frames = root / "a"
    frames.mkdir(parents=True)
    for k in range(T):
        (frames / f"mesh_{k}.obj").write_bytes(format_obj(cm.vertices[k], FACES))
    write_sequence(root / "b" / "clothing.zip", _clothing())
    write_sequence(root / "c" / "cache.pc2", _clothing())
    (root / "c" / "cache.obj").rename(root / "c" / "rest.obj")
    write_sequence(root / "d" / "clothing.npz", _clothing())
    with tarfile.open(root / "e.tar.gz", "w:gz") as tf:
        for k in range(T):
            data = format_obj(_clothing().vertices[k], FACES)
            info = tarfile.TarInfo(f"mesh_{k}.obj")
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    yup = np.stack([c[:, [0, 2, 1]] * [1, 1, -1] for c in _clothing().vertices])
    write_sequence(root / "f.npz", MeshSequence(yup, FACES))
    _write_body(root / "body.npz")
    seqs = [
        {"name": "glob", "clothing": "a/mesh_*.obj", "body": "body.npz", "units": "cm"},
        {"name": "zip", "clothing": "b/clothing.zip", "body": "body.npz"},
        {"name": "pc2", "clothing": "c/cache.pc2", "rest_mesh": "c/rest.obj",
         "body": "body.npz", "fps": 24},
        {"name": "npz", "clothing": "d/clothing.npz", "body": "body.npz"},
        {"name": "tar", "clothing": "e.tar.gz", "body": "body.npz"},
        {"name": "yup", "clothing": "f.npz", "body": "body.npz", "up_axis": "y"},
        {"name": "folder", "clothing": "a", "body": "body.npz", "units": "cm"},
    ]
    _folder_bundle(root, _manifest(seqs))
    folder_ds = read_bundle(root)
    zipped = tmp_path / "bundle.zip"
    with zipfile.ZipFile(zipped, "w") as zf:
        for path in sorted(root.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(root).as_posix())
    for ds in (folder_ds, read_bundle(zipped)):
        assert ds.name == "captures"
        for seq in ds.sequences:
            np.testing.assert_allclose(seq.clothing.vertices, _clothing().vertices,
                                       atol=1e-6, err_msg=seq.name)
        assert ds.sequences[2].clothing.fps == 24


def _error(root: Path, manifest: dict[str, Any] | str, error: type[Exception] = ValidationError
           ) -> Any:
    if root.exists():
        shutil.rmtree(root)
    _write_body(root / "body.npz")
    write_sequence(root / "c.npz", _clothing())
    _folder_bundle(root, manifest)
    with pytest.raises(error) as info:
        read_bundle(root)
    return info.value


def test_bad_json_gives_line_and_column(tmp_path: Path) -> None:
    err = _error(tmp_path / "b", '{\n  "format": "clothlayer-dataset",\n  "version": 1,,\n}',
                 FormatError)
    assert "line 3 column" in err.message and err.file.endswith("dataset.json")
    err = _error(tmp_path / "b", '{"format": "clothlayer-dataset", "format": "x"}', FormatError)
    assert "duplicate" in err.message
    err = _error(tmp_path / "b", '{"fps": NaN}', FormatError)
    assert "NaN" in err.message


GOOD = {"name": "s", "clothing": "c.npz", "body": "body.npz"}


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"colour": "red"}, "colour", "unknown key"),
        ({"format": "other"}, "format", "clothlayer-dataset"),
        ({"version": 2}, "version", "must be 1"),
        ({"units": "ft"}, "units", "one of"),
        ({"fps": 0}, "fps", "greater than 0"),
        ({"sequences": []}, "sequences", "at least 1"),
        ({"sequences": [GOOD, {**GOOD, "name": "t", "fpss": 30}]}, "sequences[1].fpss",
         "unknown key"),
        ({"sequences": [GOOD, {**GOOD, "name": "t", "fps": "30"}]}, "sequences[1].fps",
         "number"),
        ({"sequences": [{"name": "s", "clothing": "c.npz"}]}, "sequences[0].body", "missing"),
        ({"sequences": [GOOD, GOOD]}, "sequences[1].name", "unique"),
        ({"sequences": [{**GOOD, "clothing": "../../etc/x.npz"}]}, "sequences[0].clothing",
         "inside the bundle"),
        ({"sequences": [{**GOOD, "clothing": "/etc/x.npz"}]}, "sequences[0].clothing",
         "relative"),
        ({"sequences": [{**GOOD, "clothing": "missing.zip"}]}, "sequences[0].clothing",
         "not found"),
        ({"sequences": [{**GOOD, "body": "nobody.npz"}]}, "sequences[0].body", "not found"),
        ({"sequences": [{**GOOD, "rest_mesh": "r.obj"}]}, "sequences[0].rest_mesh", "pc2"),
        ({"parameters": {"fit": {"range": [0.8, 1.2]}},
          "sequences": [{**GOOD, "parameters": {"fit": 1.5}}]},
         "sequences[0].parameters.fit", "range"),
        ({"parameters": {"fit": {"range": [0.8, 1.2]}},
          "sequences": [{**GOOD, "parameters": {}}]}, "sequences[0].parameters.fit",
         "missing"),
        ({"parameters": {"fit": {}}, "sequences": [{**GOOD, "parameters": {"fit": 1, "x": 2}}]},
         "sequences[0].parameters.x", "unknown parameter"),
        ({"parameters": {"m": {"size": 3}}, "sequences": [{**GOOD, "parameters": {"m": [1]}}]},
         "sequences[0].parameters.m", "3 numbers"),
        ({"sequences": [{**GOOD, "parameters": {"m": "silk"}}]}, "sequences[0].parameters.m",
         "number"),
        ({"sequences": [{**GOOD, "parameters": {"m": 1}},
                        {**GOOD, "name": "t", "parameters": {"n": 1}}]},
         "sequences[1].parameters.m", "missing"),
        ({"parameters": {"fit": {"range": [2, 1]}}}, "parameters.fit.range", "lo <= hi"),
    ],
)
def test_manifest_errors_name_the_field(tmp_path: Path, change: dict[str, Any], field: str,
                                        words: str) -> None:
    err = _error(tmp_path / "b", _manifest([GOOD]) | change)
    assert err.field == field, err
    assert re.search(words, err.message), err


def test_implausible_heights_are_refused(tmp_path: Path) -> None:
    root = tmp_path / "b"
    # a person 1800 units tall declared in metres (it was millimetres)
    write_sequence(root / "mm.npz", _clothing(scale=1000.0 * 1800 / 1700))
    _write_body(root / "body.npz")
    _folder_bundle(root, _manifest([{**GOOD, "clothing": "mm.npz"}]))
    with pytest.raises(ValidationError, match="1800.000 m tall") as info:
        read_bundle(root)
    assert info.value.field == "units" and info.value.file.endswith("mm.npz")
    (root / "dataset.json").write_text(json.dumps(_manifest(
        [{**GOOD, "clothing": "mm.npz", "units": "mm"}])))
    assert read_bundle(root).sequences[0].clothing.vertices[0, :, 2].max() == pytest.approx(
        1.8)
    _write_body(root / "body.npz", scale=100.0)  # body meshes in cm inside a metres file
    with pytest.raises(ValidationError, match="tall") as info:
        read_bundle(root)
    assert info.value.file.endswith("body.npz")


def test_nested_archives_get_the_safety_checks(tmp_path: Path) -> None:
    inner = io.BytesIO()
    with zipfile.ZipFile(inner, "w") as zf:
        zf.writestr("mesh_0.obj", format_obj(PERSON, FACES))
        zf.writestr("../../escape.obj", format_obj(PERSON, FACES))
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("mesh_0.obj", b"\0" * (20 << 20))
    body = io.BytesIO()
    np.savez(body, **body_arrays(_body()))
    for name, blob, words in (("evil.zip", inner.getvalue(), "escapes"),
                              ("bomb.zip", bomb.getvalue(), "zip bomb")):
        bundle = tmp_path / f"outer_{name}"
        with zipfile.ZipFile(bundle, "w") as zf:
            zf.writestr("dataset.json", json.dumps(_manifest(
                [{"name": "s", "clothing": name, "body": "body.npz"}])))
            zf.writestr(name, blob)
            zf.writestr("body.npz", body.getvalue())
        with pytest.raises(FormatError, match=words) as info:
            read_bundle(bundle)
        assert name in info.value.file


def test_bundle_without_manifest_and_existing_target(tmp_path: Path) -> None:
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "x.txt").write_text("hi")
    with pytest.raises(ValidationError, match="dataset.json"):
        read_bundle(tmp_path / "b")
    with pytest.raises(ValidationError, match="already exists"):
        write_bundle(tmp_path / "b", _dataset([{}]))


def test_documented_example_manifest_is_valid() -> None:
    doc = (REPO / "docs" / "dataset-format.md").read_text()
    block = re.search(r"```json\n(.*?)```", doc, re.S)
    assert block is not None
    manifest = parse_manifest(block.group(1).encode())
    assert manifest.sequences and manifest.parameters


def test_schema_is_valid_json_schema_shape() -> None:
    schema = dataset_schema()
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert set(schema["required"]) == {"format", "version", "sequences"}
    assert (REPO / "clothlayer" / "schemas" / "dataset.schema.json").is_file()
