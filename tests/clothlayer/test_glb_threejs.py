"""A .glb we write plays in three.js: its GLTFLoader and AnimationMixer give back our frames."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from clothlayer.formats import write_sequence
from clothlayer.sequence import MeshSequence, from_canonical_frame

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"


def _three_available() -> bool:
    return shutil.which("node") is not None and (FRONTEND / "node_modules/three").is_dir()


def test_three_js_plays_the_morph_target_animation(tmp_path: Path) -> None:
    if not _three_available():
        if os.environ.get("CI"):  # scripts/setup.sh installs three.js: missing is a failure
            pytest.fail("three.js is not installed in frontend/node_modules")
        pytest.skip("three.js not installed (bash scripts/setup_dashboard.sh)")
    rng = np.random.default_rng(0)
    n_frames, fps = 9, 24.0
    base = rng.normal(size=(40, 3))
    motion = np.cumsum(rng.normal(scale=0.05, size=(n_frames, 40, 3)), axis=0)
    faces = np.array([[i, i + 1, i + 2] for i in range(38)])
    seq = MeshSequence(base[None] + motion, faces, fps=fps)
    body = MeshSequence(base[None, :10] + motion[:, :10] + 3.0, faces[:8], fps=fps)
    path = tmp_path / "seq.glb"
    write_sequence(path, seq, body)
    frames = [0, 3, 8]
    out = subprocess.run(["node", "check_glb.mjs", str(path), str(fps), *map(str, frames)],
                         cwd=FRONTEND, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    played = json.loads(out.stdout)
    assert played["morph_targets"] == n_frames
    assert played["duration"] == pytest.approx((n_frames - 1) / fps, abs=1e-4)
    assert "clothing" in played["meshes"] and len(played["meshes"]) == 2
    for f in frames:
        got = np.asarray(played["frames"][str(f)]).reshape(-1, 3)
        # three.js draws the file's glTF frame (Y-up): the library's (x, y, z) is (x, z, -y)
        np.testing.assert_allclose(got, from_canonical_frame(seq.vertices[f], "m", "y"),
                                   atol=1e-5)
