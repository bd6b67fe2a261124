"""Dress, T-shirt, trousers and a MakeHuman suit through newton's VBD solver (issue 5, item 1).

CI-sized: each procedural garment has a few hundred cloth vertices on the 1,229-vertex Anny and
is simulated for 8 walking frames; the MakeHuman suit (2,197 vertices, bound to ``anny-full``)
for 4. Real solver, real body model. The first run compiles warp kernels (about a minute,
cached in ``WARP_CACHE_PATH``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("newton", reason="the simulation extra (newton) is not installed")

from clothlayer.body import load_body_model
from clothlayer.errors import ValidationError
from clothlayer.garment_sizes import (
    dress_fit,
    sized_dress,
    sized_trousers,
    sized_tshirt,
    trousers_fit,
    tshirt_fit,
)
from clothlayer.garments import GarmentBinding, clear_of_body, load_mhclo
from clothlayer.motion import WalkParameters, walk
from clothlayer.simulation import (
    MATERIAL_PRESETS,
    SimulationResult,
    simulate_garment,
    unique_edges,
)

pytestmark = pytest.mark.slow

FPS = 30.0
N_RINGS, N_AROUND = 8, 32
#: 10 substeps: at 5, cotton's stretch is solver-limited and the trousers' seat reaches 1.5x
#: while the legs swing; at 10 every garment stays within 20 % of its rest lengths.
SIM: dict[str, Any] = {"substeps": 10, "iterations": 3, "preroll_frames": 4}


@pytest.fixture(scope="module")
def rest(small_body):  # type: ignore[no-untyped-def]
    return small_body.rest_vertices({})


@pytest.fixture(scope="module")
def motion(small_body):  # type: ignore[no-untyped-def]
    return walk(small_body.joint_names, 8, FPS, WalkParameters(speed=0.7))


def _build(kind: str, body: Any, rest: np.ndarray) -> GarmentBinding:
    if kind == "dress":
        return sized_dress(body, rest, n_rings=N_RINGS, n_around=N_AROUND)
    if kind == "tshirt":
        return sized_tshirt(body, rest)
    return sized_trousers(body, rest)


def _inside_depth(garment: np.ndarray, body_rest: np.ndarray, faces: np.ndarray) -> float:
    """Deepest garment vertex inside the body at rest, metres (negative: all outside)."""
    import trimesh

    mesh = trimesh.Trimesh(body_rest, faces, process=False)
    return float(trimesh.proximity.signed_distance(mesh, garment).max())


@pytest.mark.parametrize("kind", ["dress", "tshirt", "trousers"])
def test_procedural_garment_is_a_clean_mesh_outside_the_body_with_a_pinnable_band(
        kind: str, small_body, rest) -> None:  # type: ignore[no-untyped-def]
    g = _build(kind, small_body, rest)
    assert 100 < g.n_vertices < 400
    edges, counts = np.unique(np.sort(np.concatenate(
        [g.faces[:, [0, 1]], g.faces[:, [1, 2]], g.faces[:, [2, 0]]]), axis=1), axis=0,
        return_counts=True)
    assert counts.max() <= 2  # edge-manifold
    assert len(np.unique(g.faces)) == g.n_vertices  # no loose vertex
    # Euler characteristic: a tube (2 boundaries), trousers (waist + 2 hems), T-shirt
    # (neck, hem, 2 sleeves)
    euler = g.n_vertices - len(edges) + len(g.faces)
    assert euler == {"dress": 0, "tshirt": -2, "trousers": -1}[kind]
    cloth = g.rest_vertices(rest)
    assert _inside_depth(cloth, rest, small_body.faces) < -0.004  # >= 4 mm clear of the skin
    assert (g.hang == 0).sum() >= 8 and g.hang.max() == pytest.approx(1.0)
    pinned = cloth[g.hang == 0]
    assert pinned[:, 2].min() > cloth[g.hang == 1, 2].max()  # the band is above the hem


@pytest.fixture(scope="module")
def runs(small_body, rest, motion) -> dict[str, SimulationResult]:  # type: ignore[no-untyped-def]
    pose, translation = motion
    return {kind: simulate_garment(small_body, _build(kind, small_body, rest), pose=pose,
                                   translation=translation, fps=FPS,
                                   material=MATERIAL_PRESETS["cotton"], name=kind, **SIM)
            for kind in ("dress", "tshirt", "trousers")}


@pytest.mark.parametrize("kind", ["dress", "tshirt", "trousers"])
def test_procedural_garment_simulates_finite_outside_the_body_near_rest_lengths(
        kind: str, runs) -> None:  # type: ignore[no-untyped-def]
    result = runs[kind]
    report = result.report()
    v = result.clothing.vertices
    assert v.shape[0] == 8 and np.isfinite(v).all()
    assert report["pinned_vertices"] >= 8
    # the contact thickness is 5 mm: nothing sinks further than that into the body
    assert report["penetration_mm_max"] < 5.0
    assert report["inside_fraction_mean"] < 0.02
    lo, mean, hi = result.stretch.T
    assert np.all(np.abs(mean - 1.0) < 0.03), mean
    assert hi.max() < 1.25 and lo.min() > 0.8, (lo.min(), hi.max())
    # it walked along
    assert np.linalg.norm(v[-1].mean(0) - v[0].mean(0)) > 0.1


def test_sizes_change_the_fit_ratios_in_their_direction(small_body, rest) -> None:  # type: ignore[no-untyped-def]
    def dress(**kw: float) -> dict[str, float]:
        return dress_fit(sized_dress(small_body, rest, n_rings=N_RINGS, n_around=N_AROUND,
                                     **kw), small_body, rest, N_AROUND)

    short, long = dress(length=0.4, width=1.6), dress(length=0.7, width=2.4)
    assert short["length"] == pytest.approx(0.4, abs=0.02)
    assert long["length"] == pytest.approx(0.7, abs=0.02)
    assert 1.2 < short["width"] < long["width"] - 0.5

    small = tshirt_fit(sized_tshirt(small_body, rest, length=0.7, sleeve=0.2, girth=1.1),
                       small_body, rest)
    big = tshirt_fit(sized_tshirt(small_body, rest, length=1.0, sleeve=0.45, girth=1.4),
                     small_body, rest)
    assert small["length"] < big["length"] - 0.2
    assert small["sleeve"] == pytest.approx(0.2, abs=0.05)
    assert big["sleeve"] == pytest.approx(0.45, abs=0.05)
    assert 1.0 < small["girth"] < big["girth"] - 0.1

    shorts = trousers_fit(sized_trousers(small_body, rest, length=0.5, width=1.2),
                          small_body, rest)
    slacks = trousers_fit(sized_trousers(small_body, rest, length=0.85, width=1.8),
                          small_body, rest)
    assert shorts["length"] == pytest.approx(0.5, abs=0.05)
    assert slacks["length"] == pytest.approx(0.85, abs=0.05)
    assert 1.0 < shorts["width"] < slacks["width"] - 0.1

    for make, change, field in [(sized_dress, {"width": 0.5}, "fit.width"),
                                (sized_tshirt, {"sleeve": 1.5}, "fit.sleeve"),
                                (sized_trousers, {"length": 0.99}, "fit.length")]:
        with pytest.raises(ValidationError, match=field):
            make(small_body, rest, **change)


@pytest.mark.shared
def test_a_makehuman_suit_simulates_pinned_at_collar_and_waistband(
        small_body, rest, shared_dir: Path) -> None:  # type: ignore[no-untyped-def]
    """female_casualsuit01: jacket and trousers, two pieces of one mesh, bound to anny-full.

    ``pin="tops"`` holds the top 1.5 cm of each piece (the jacket's collar, the trousers'
    waistband); :func:`clear_of_body` first lifts the vertices MakeHuman lets dip into the
    hidden skin (up to 1 cm on Anny).
    """
    full = load_body_model("anny:anny-full")
    path = shared_dir / "data/garments/makehuman/female_casualsuit01/female_casualsuit01.mhclo"
    suit = clear_of_body(load_mhclo(path), full.rest_vertices({}), rest, small_body.faces)
    cloth = suit.rest_vertices(full.rest_vertices({}))
    assert _inside_depth(cloth, rest, small_body.faces) < 0.0
    pose, translation = walk(small_body.joint_names, 4, FPS, WalkParameters(speed=0.7))
    result = simulate_garment(small_body, suit, pose=pose, translation=translation, fps=FPS,
                              material=MATERIAL_PRESETS["cotton"], substeps=20, iterations=3,
                              preroll_frames=10, pin="tops", garment_body=full,
                              name="female_casualsuit01")
    report = result.report()
    v = result.clothing.vertices
    assert v.shape == (4, 2197, 3) and np.isfinite(v).all()
    assert report["pinned_vertices"] > 20
    assert report["penetration_mm_max"] < 5.0 and report["inside_fraction_mean"] < 0.01
    # 20 substeps (at 10, 1 % of the edges stretch beyond 1.17x); the few edges that stretch
    # most are at the armpits, where the arms come down from the binding's A-pose into the walk
    edges = unique_edges(suit.faces)
    rest_len = np.linalg.norm(cloth[edges[:, 0]] - cloth[edges[:, 1]], axis=1)
    ratio = np.linalg.norm(v[:, edges[:, 0]] - v[:, edges[:, 1]], axis=-1) / rest_len
    assert abs(float(ratio.mean()) - 1.0) < 0.03
    assert 0.9 < np.percentile(ratio, 1) and np.percentile(ratio, 99) < 1.12
    assert report["stretch_max"] < 1.5


@pytest.mark.parametrize("garment, size", [("dress", "0.5x1.6"), ("tshirt", "0.8x0.3x1.2"),
                                           ("trousers", "0.7x1.4")])
def test_simulate_command_makes_each_garment(garment: str, size: str, tmp_path: Path) -> None:
    from clothlayer.cli_simulate import add_simulate_command
    from clothlayer.formats import read_bundle

    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers())
    args = parser.parse_args([
        "simulate", str(tmp_path / "out.zip"), "--garment", garment, "--size", size,
        "--topology", "notoes_collapse10pc", "--frames", "3", "--preroll", "2",
        "--substeps", "5", "--iterations", "2", "--rings", str(N_RINGS),
        "--around", str(N_AROUND), "--report", str(tmp_path / "report.json")])
    assert args.func(args) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    (name, seq), = report["sequences"].items()
    assert name.startswith(garment)
    assert set(seq["fit"]) == {"dress": {"length", "width"},
                               "tshirt": {"length", "sleeve", "girth"},
                               "trousers": {"length", "width"}}[garment]
    dataset = read_bundle(tmp_path / "out.zip")
    assert dataset.sequences[0].clothing.n_frames == 3


def test_simulate_command_refuses_a_bad_size_naming_it(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.cli_simulate import add_simulate_command

    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers())
    args = parser.parse_args(["simulate", str(tmp_path / "x.zip"), "--garment", "tshirt",
                              "--size", "0.8x0.3", "--topology", "notoes_collapse10pc"])
    assert args.func(args) == 2
    assert "size" in capsys.readouterr().err


@pytest.mark.shared
def test_simulate_command_takes_a_makehuman_garment_by_name(
        tmp_path: Path, shared_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from clothlayer.cli_simulate import add_simulate_command

    monkeypatch.setenv("CLOTHLAYER_SHARED_DIR", str(shared_dir))
    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers())
    args = parser.parse_args([
        "simulate", str(tmp_path / "suit.zip"), "--garment", "makehuman:female_casualsuit01",
        "--topology", "notoes_collapse10pc", "--frames", "2", "--preroll", "10",
        "--substeps", "20", "--iterations", "3", "--report", str(tmp_path / "report.json")])
    assert args.func(args) == 0
    (seq,) = json.loads((tmp_path / "report.json").read_text())["sequences"].values()
    assert seq["cloth_vertices"] == 2197 and seq["pinned_vertices"] > 20
    assert seq["penetration_mm_max"] < 5.0
