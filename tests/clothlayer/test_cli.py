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
    usd = tmp_path / "walk.usdc"  # chosen by suffix, like the others; the body as a second mesh
    assert main(["synthesize", str(model), "--walk", "speed=1.1", "--frames", "6",
                 "--with-body", "--out", str(usd)]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 6
    from pxr import Usd

    stage = Usd.Stage.Open(str(usd))
    assert stage.GetEndTimeCode() == 5.0
    assert stage.GetPrimAtPath("/sequence/clothing").IsValid()
    assert stage.GetPrimAtPath("/sequence/body").IsValid()
    npz = tmp_path / "walk.npz"
    assert main(["synthesize", str(model), "--frames", "5", "--out", str(npz)]) == 0
    captured = capsys.readouterr()
    printed = json.loads(captured.out)
    assert printed["out"] == str(npz)
    assert printed["quality"]["verdict"] in ("ok", "warning", "poor")
    assert "quality: " in captured.err and "penetration: max" in captured.err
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


def test_demo_bundle_alone_writes_only_the_sample_zip(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``demo --bundle x.zip`` without ``--out``: the zip the bundle endpoint takes, no
    training; no destination, or a bundle not named .zip, is a one-line error."""
    import zipfile

    from clothlayer.formats import read_bundle

    sample = tmp_path / "sample.zip"
    assert main(["demo", "--bundle", str(sample), "--topology", SMALL_TOPOLOGY,
                 "--sequences", "2", "--frames", "6"]) == 0
    assert f"bundle:  {sample}" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sample.zip"]
    with zipfile.ZipFile(sample) as zf:
        assert "dataset.json" in zf.namelist()  # at the root, as the service reads it
    dataset = read_bundle(sample)
    assert [s.name for s in dataset.sequences] == ["walk_00", "walk_01"]
    assert all(s.clothing.n_frames == 6 for s in dataset.sequences)

    assert main(["demo", "--sequences", "2"]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["demo", "--bundle", str(tmp_path / "sample")]) == 2
    assert ".zip" in capsys.readouterr().err

def test_simulate_help_documents_clip_lists() -> None:
    out = subprocess.run([sys.executable, "-m", "clothlayer.cli", "simulate", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    text = " ".join(out.stdout.split())
    for words in ("CLIP[:WINDOW]", "120-360", "2s-6s", "--mirror", "--walk SPEED",
                  "never an input"):
        assert words in text, words


def test_simulate_clip_list_windows_mirror_and_walks(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Two windows of a Character Creator clip (frames, seconds), both mirrored, and a walk:
    five sequences on the small body, each with its own motion."""
    import numpy as np

    from clothlayer.body import load_body_model
    from clothlayer.bvh import read_bvh
    from clothlayer.formats import read_bundle
    from clothlayer.motion import mirror

    from .test_bvh_cc import make_cc_bvh

    clip = tmp_path / "cc.bvh"
    clip.write_text(make_cc_bvh(60, fps=60.0))  # + a T-pose at file frame 0
    common = ["--topology", SMALL_TOPOLOGY, "--frames", "3", "--fps", "60", "--preroll", "1",
              "--substeps", "2", "--iterations", "1", "--rings", "4", "--around", "12"]
    report_path = tmp_path / "report.json"
    assert main(["simulate", str(tmp_path / "lib.zip"), "--bvh", f"{clip}:11-20",
                 "--bvh", f"{clip}:0.5s-", "--mirror", "--walk", "1.2", *common,
                 "--report", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert list(report["motions"]) == ["cc_f11-20", "cc_f11-20_mirror", "cc_f30-61",
                                       "cc_f30-61_mirror", "walk1.2"]
    assert report["motions"]["cc_f11-20"]["dropped_rest_frame"] is True
    assert report["motions"]["cc_f11-20"]["units"] == "cm"
    seqs = {s.name: s for s in read_bundle(tmp_path / "lib.zip").sequences}
    assert sorted(seqs) == sorted(f"skirt_m0_l0.45_w1.6__{m}" for m in report["motions"])
    body = load_body_model(f"anny:{SMALL_TOPOLOGY}")
    raw = read_bvh(clip, body=body)
    first = seqs["skirt_m0_l0.45_w1.6__cc_f11-20"].body
    # file frame 11 is motion frame 10 (frame 0, the T-pose, was dropped)
    np.testing.assert_allclose(first.pose, raw.pose[10:13], atol=1e-6)
    np.testing.assert_allclose(first.translation[:, 2], raw.translation[10:13, 2], atol=1e-9)
    assert np.allclose(first.translation[0, :2], 0.0)  # each window starts at the origin
    flipped = seqs["skirt_m0_l0.45_w1.6__cc_f11-20_mirror"].body
    want = mirror(body.joint_names, first.pose, first.translation)
    np.testing.assert_allclose(flipped.pose, want[0], atol=1e-12)
    np.testing.assert_allclose(flipped.translation, want[1], atol=1e-12)
    np.testing.assert_allclose(seqs["skirt_m0_l0.45_w1.6__cc_f30-61"].body.pose,
                               raw.pose[29:32], atol=1e-6)
    assert all(s.clothing.n_frames == 3 for s in seqs.values())
    capsys.readouterr()
    # a window outside the clip names itself
    assert main(["simulate", str(tmp_path / "bad.zip"), "--bvh", f"{clip}:50-90",
                 *common]) == 2
    err = capsys.readouterr().err
    assert "50-90" in err and "0-61" in err
    # --frames 0: the window whole (file frames 55-61 are motion frames 54-60)
    assert main(["simulate", str(tmp_path / "whole.zip"), "--bvh", f"{clip}:55-",
                 *common, "--frames", "0"]) == 0
    assert read_bundle(tmp_path / "whole.zip").sequences[0].clothing.n_frames == 6
    assert main(["simulate", str(tmp_path / "no.zip"), "--walk", "1", *common,
                 "--frames", "0"]) == 2
    assert "frames" in capsys.readouterr().err
