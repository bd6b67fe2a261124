"""A synthesized result plays in Blender: its ``.glb`` and its ``.usdc`` imported into Blender
(PyPI ``bpy`` in ``.venv-blender``, made by ``scripts/setup_blender.sh``) show the sequence's
vertex positions, clothing and body, within 0.1 mm at the first, middle and last frames.

Blender is GPL, so it is a test tool only: it runs in its own interpreter as a subprocess
(``blender_play.py`` beside this file), never imported here or by the project's packages.

Frames. The library is metres, Z-up, facing -Y; so is Blender's world. The ``.glb`` is glTF's
Y-up, (x, y, z) -> (x, z, -y), and Blender's glTF importer turns it back, (x, y, z) ->
(x, -z, y); the ``.usdc`` is ``upAxis = "Y"``, the same (x, z, -y), and Blender's USD importer
turns the stage Z-up by the same rotation. So Blender's world coordinates are the library's
own: the test compares them unchanged. Time: glTF is in seconds and the importer keys time t at
frame t x the scene's rate, so the scene is set to the sequence's (integer) rate before the
import and frame k is then Blender frame k; USD time code k is Blender frame k (the importer
sets the frame range 0 .. T - 1 from the stage and leaves the scene's rate alone).

Vertices. Blender may keep, split or reorder the file's vertices (glTF has one uv per vertex,
so our ``.glb`` duplicates seam vertices after the originals): every Blender vertex is matched
to the sequence vertex nearest to it at the first frame, the match must be unambiguous (the
nearest within 1e-5 m, the second nearest a hundred times farther) and cover every sequence
vertex; the later frames are compared through that matching. The synthesized skirt has no uvs
(the synthetic garment carries none), so the test gives it a cylindrical unwrap with a seam, as
a studio's garment would carry, to exercise the ``.glb``'s seam duplicates.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from clothlayer.model import ClothingModel
from clothlayer.sequence import MeshSequence

REPO = Path(__file__).resolve().parents[2]
BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"
PLAY = Path(__file__).with_name("blender_play.py")
FRAMES, FPS = 24, 30
#: The issue's bound: Blender shows the sequence within 0.1 mm (float32 storage is ~1e-7 m).
TOLERANCE_M = 1e-4


def _blender_available() -> None:
    if BLENDER_PYTHON.is_file():
        return
    if os.environ.get("CI"):  # .ci/run installs it (scripts/setup_blender.sh): missing fails
        pytest.fail(f"Blender's interpreter is missing: {BLENDER_PYTHON}")
    pytest.skip(f"Blender is not installed ({BLENDER_PYTHON} is missing): run "
                "bash scripts/setup_blender.sh")


def _with_seamed_uvs(seq: MeshSequence) -> MeshSequence:
    """The sequence with a cylindrical unwrap about its vertical axis: u the angle, v the
    height; a face that straddles the angle's wrap gets its own uvs at u + 1 (a seam)."""
    rest = seq.vertices[0]
    centre = rest.mean(axis=0)
    u = (np.arctan2(rest[:, 1] - centre[1], rest[:, 0] - centre[0]) / (2 * np.pi)) % 1.0
    span = np.ptp(rest[:, 2]) or 1.0
    v = (rest[:, 2] - rest[:, 2].min()) / span
    corner_u = u[seq.faces]  # (F, 3)
    wraps = corner_u.max(axis=1) - corner_u.min(axis=1) > 0.5
    n = seq.n_vertices
    seamed = np.where(wraps[:, None] & (corner_u < 0.5), seq.faces + n, seq.faces)
    uvs = np.concatenate([np.column_stack([u, v]), np.column_stack([u + 1.0, v])])
    assert wraps.any(), "the unwrap has no seam"
    return MeshSequence(seq.vertices, seq.faces, fps=seq.fps, uvs=uvs, face_uvs=seamed)


@pytest.fixture(scope="module")
def result(walk_model: ClothingModel) -> tuple[MeshSequence, MeshSequence]:
    """A walk synthesized by the skirt model of ``conftest.py``, with its body."""
    from clothlayer.body import load_body_model
    from clothlayer.motion import WalkParameters, walk
    from clothlayer.synthesis import synthesize

    body_model = load_body_model(walk_model.body_model)
    pose, translation = walk(body_model.joint_names, FRAMES, float(FPS), WalkParameters())
    out = synthesize(walk_model, pose=pose, translation=translation, fps=float(FPS),
                     include_body=True)
    assert out.body is not None
    return _with_seamed_uvs(out.clothing), out.body


def _play(path: Path, out: Path, frames: list[int]) -> tuple[dict, dict[str, np.ndarray]]:
    # Blender's own interpreter and its own numpy (< 2): nothing of ours on its path
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["BLENDER_PLAY_FPS"] = str(FPS)
    done = subprocess.run([str(BLENDER_PYTHON), str(PLAY), str(path), str(out),
                           *map(str, frames)], capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-3000:]
    with np.load(out) as data:
        arrays = {k: data[k] for k in data.files}
    return json.loads(str(arrays.pop("meta"))), arrays


def _match(blender: np.ndarray, sequence: np.ndarray) -> np.ndarray:
    """Index of the sequence vertex each Blender vertex is (nearest, unambiguous, covering)."""
    from scipy.spatial import cKDTree

    distance, index = cKDTree(sequence).query(blender, k=2)
    assert distance[:, 0].max() < 1e-5, distance[:, 0].max()
    assert (distance[:, 1] > 100 * np.maximum(distance[:, 0], 1e-7)).all(), "ambiguous match"
    assert np.array_equal(np.unique(index[:, 0]), np.arange(len(sequence))), "uncovered vertex"
    return index[:, 0]


@pytest.mark.parametrize("suffix", [".glb", ".usdc"])
def test_blender_shows_the_sequence_at_three_frames(
    suffix: str, result: tuple[MeshSequence, MeshSequence], tmp_path: Path
) -> None:
    _blender_available()
    from clothlayer.formats import write_sequence

    clothing, body = result
    path = tmp_path / f"walk{suffix}"
    write_sequence(path, clothing, body)
    frames = [0, FRAMES // 2, FRAMES - 1]
    meta, arrays = _play(path, tmp_path / "played.npz", frames)
    assert sorted(meta["objects"]) == ["body", "clothing"], meta
    if suffix == ".usdc":
        assert (meta["frame_start"], meta["frame_end"]) == (0, FRAMES - 1), meta
    if suffix == ".glb":  # the seam duplicates reach Blender: the matching below is needed
        assert len(arrays[f"clothing/{frames[0]}"]) > clothing.n_vertices
    for name, seq in (("clothing", clothing), ("body", body)):
        matched = _match(arrays[f"{name}/{frames[0]}"], seq.vertices[frames[0]])
        for f in frames:
            got = arrays[f"{name}/{f}"]
            error = np.linalg.norm(got - seq.vertices[f][matched], axis=1).max()
            assert error < TOLERANCE_M, (name, f, error)
    # the frames differ (a walk): a frame shown at the wrong time would not match
    assert np.abs(clothing.vertices[frames[-1]] - clothing.vertices[0]).max() > 100 * TOLERANCE_M
