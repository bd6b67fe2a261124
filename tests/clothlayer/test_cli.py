"""The ``clothlayer`` command line: train, synthesize and evaluate on a small bundle."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from clothlayer.cli import main
from clothlayer.formats import read_glb_sequence, read_mesh_sequence, write_bundle
from clothlayer.synthetic import generate_dataset

from ..conftest import SHARED, SMALL_TOPOLOGY


@pytest.fixture(scope="module")
def bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "walks.zip"
    write_bundle(path, generate_dataset(n_sequences=3, n_frames=30, topology=SMALL_TOPOLOGY))
    return path


def test_every_command_has_help() -> None:
    for command in ([], ["demo"], ["train"], ["synthesize"], ["evaluate"], ["serve"],
                    ["simulate"]):
        out = subprocess.run([sys.executable, "-m", "clothlayer.cli", *command, "--help"],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert "usage: clothlayer" in out.stdout


def test_train_synthesize_evaluate(bundle: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    model = tmp_path / "model"
    assert main(["train", str(bundle), "--out", str(model), "--components", "10"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert trained["metrics"]["E_train_mm"] >= 0 and (model / "manifest.json").is_file()

    glb = tmp_path / "walk.glb"
    assert main(["synthesize", str(model), "--walk", "speed=1.1", "--frames", "12",
                 "--shape", "height=0.6", "--with-body", "--out", str(glb)]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 12
    assert read_glb_sequence(glb).n_frames == 12
    npz = tmp_path / "walk.npz"
    assert main(["synthesize", str(model), "--frames", "5", "--out", str(npz)]) == 0
    assert json.loads(capsys.readouterr().out)["out"] == str(npz)
    assert read_mesh_sequence(npz).n_frames == 5

    bvh = SHARED / "data/motion/cmu/scaled_131_01.bvh"
    if bvh.is_file():
        out = tmp_path / "cmu.zip"
        assert main(["synthesize", str(model), "--bvh", str(bvh), "--fps", "3",
                     "--out", str(out)]) == 0
        # 994 frames at 120 fps last 8.275 s: resampled to 3 fps, 25 frames
        assert json.loads(capsys.readouterr().out)["frames"] == 25
        assert read_mesh_sequence(out).n_frames == 25

    assert main(["evaluate", str(model), str(bundle)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["sequences"]) == 3 and report["mean_mm"] < 20.0


def test_errors_are_one_clear_line(bundle: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["train", str(bundle), "--out", str(tmp_path / "m"), "--config",
                 str(_write(tmp_path / "c.json", '{"n_componentz": 3}'))]) == 2
    assert "config.n_componentz" in capsys.readouterr().err
    assert main(["train", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "m2")]) == 2
    assert "missing.zip" in capsys.readouterr().err


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
