"""Cloth simulation with newton's VBD solver: stability, materials, validation, held-out data.

CI-sized: a 256-vertex skirt on the 1,229-vertex Anny for a few dozen frames. The first run
compiles warp kernels (about a minute, cached in ``WARP_CACHE_PATH``); later runs take well
under two minutes for the whole module.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("newton", reason="the simulation extra (newton) is not installed")

from clothlayer.errors import ValidationError
from clothlayer.metrics import mean_vertex_error_mm
from clothlayer.motion import WalkParameters, walk
from clothlayer.simulation import (
    MATERIAL_PRESETS,
    Material,
    SimulationCase,
    SimulationExploded,
    _check_frame,
    material,
    simulate_dataset,
    simulate_garment,
    sized_skirt,
    skirt_fit,
    unique_edges,
)
from clothlayer.synthesis import synthesize
from clothlayer.training import TrainingConfig, train_model

pytestmark = pytest.mark.slow

N_RINGS, N_AROUND = 8, 32
FPS = 30.0
#: A 20-frame preroll lets the skirt settle before the walk: the material response of a settled
#: skirt is smooth enough to interpolate, that of one still collapsing from its A-line is not.
SIM = {"substeps": 10, "iterations": 5, "preroll_frames": 20}
#: Noise on the per-sequence parameters (in units of their spread) smooths the regression
#: between the few training materials / sizes (§5.2); 0.1 overfits them.
NOISE = {"parameter_noise": 0.5, "noise_copies": 8}


@pytest.fixture(scope="module")
def motion(small_body):  # type: ignore[no-untyped-def]
    return walk(small_body.joint_names, 24, FPS, WalkParameters(speed=0.7))


@pytest.fixture(scope="module")
def rest(small_body):  # type: ignore[no-untyped-def]
    return small_body.rest_vertices({})


@pytest.fixture(scope="module")
def skirt(small_body, rest):  # type: ignore[no-untyped-def]
    return sized_skirt(small_body, rest, length=0.45, width=1.6, n_rings=N_RINGS,
                       n_around=N_AROUND)


def _material_cases(skirt):  # type: ignore[no-untyped-def]
    """Five materials on a line in log-material space from silk (mat_0) to denim (mat_4)."""
    silk, denim = MATERIAL_PRESETS["silk"].to_dict(), MATERIAL_PRESETS["denim"].to_dict()
    cases = []
    for i, t in enumerate(np.linspace(0.0, 1.0, 5)):
        values = {k: float(silk[k] ** (1 - t) * denim[k] ** t) for k in silk}
        cases.append(SimulationCase(f"mat_{i}", skirt, Material(**values)))
    return cases


@pytest.fixture(scope="module")
def material_sim(small_body, skirt, motion, tmp_path_factory):  # type: ignore[no-untyped-def]
    """The held-out material test's five simulations, run once for the module: its two ends
    are the silk and denim runs the other tests check (see ``runs``)."""
    pose, translation = motion
    bundle = tmp_path_factory.mktemp("material") / "sim.zip"
    sim = simulate_dataset(small_body, _material_cases(skirt), pose=pose,
                           translation=translation, fps=FPS, parameters=("material",),
                           bundle=bundle, **SIM)
    return sim, bundle


@pytest.fixture(scope="module")
def runs(material_sim):  # type: ignore[no-untyped-def]
    """Silk and denim on the skirt: the material grid's ends (t = 0 and 1 give the presets'
    values exactly, x ** 1.0 * y ** 0.0 == x), simulated by ``simulate_dataset`` through the
    same ``simulate_garment`` call with the same body, skirt, motion and solver settings as
    a direct run (2 simulations saved)."""
    sim, _ = material_sim
    ends = {"silk": sim.results["mat_0"], "denim": sim.results["mat_4"]}
    for name, result in ends.items():
        assert result.settings["material"] == MATERIAL_PRESETS[name].to_dict(), name
    return ends


def test_tiny_simulation_stays_finite_outside_the_body_and_near_rest_lengths(
        runs, skirt) -> None:  # type: ignore[no-untyped-def]
    for result in runs.values():
        v = result.clothing.vertices
        assert v.shape == (24, skirt.n_vertices, 3)
        assert np.isfinite(v).all()
        # the contact thickness is 5 mm: nothing sinks further than that into the body
        assert result.penetration_mm.max() < 5.0
        assert result.inside_fraction.mean() < 0.02
        lo, mean, hi = result.stretch.T
        assert np.all(np.abs(mean - 1.0) < 0.03)
        assert hi.max() < 1.2 and lo.min() > 0.8
        # the cloth actually moved with the walk (the waistband rides along)
        assert np.linalg.norm(v[-1].mean(0) - v[0].mean(0)) > 0.4


def test_two_materials_give_measurably_different_sequences(runs) -> None:  # type: ignore[no-untyped-def]
    diff = np.linalg.norm(runs["silk"].clothing.vertices - runs["denim"].clothing.vertices,
                          axis=-1).mean(axis=1) * 1000.0
    assert diff.mean() > 5.0, diff


def test_materials_refuse_unknown_names_and_out_of_range_values() -> None:
    with pytest.raises(ValidationError, match="material.stiffness"):
        Material.from_dict({"stiffness": 100.0})
    with pytest.raises(ValidationError, match=r"material.density.*-0.1"):
        Material(density=-0.1)
    with pytest.raises(ValidationError, match="material.bend_stiffness"):
        Material.from_dict({"bend_stiffness": 1e3})
    with pytest.raises(ValidationError, match="material.friction"):
        Material(friction=float("nan"))
    with pytest.raises(ValidationError, match="unobtainium"):
        material("unobtainium")
    silkier = material({"preset": "silk", "density": 0.1})
    assert silkier.density == 0.1
    assert silkier.bend_stiffness == MATERIAL_PRESETS["silk"].bend_stiffness
    assert len(silkier.to_vector()) == len(Material.names())


def test_an_exploding_frame_is_reported_with_its_index(skirt) -> None:  # type: ignore[no-untyped-def]
    edges = unique_edges(skirt.faces)
    x = np.zeros((skirt.n_vertices, 3)) + np.arange(skirt.n_vertices)[:, None] * 0.01
    rest_len = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    box = (np.full(3, -1.0), np.full(3, 10.0))
    _check_frame(x, 3, edges, rest_len, *box, "ok")
    bad = x.copy()
    bad[7] = np.nan
    with pytest.raises(SimulationExploded, match="frame 7|vertex 7") as info:
        _check_frame(bad, 7, edges, rest_len, *box, "nan")
    assert info.value.frame == 7
    stretched = x * 5.0
    with pytest.raises(SimulationExploded, match="stretched") as info:
        _check_frame(stretched, 2, edges, rest_len, np.full(3, -100.0), np.full(3, 100.0), "s")
    assert info.value.frame == 2 and info.value.field == "stretch"


def test_sizes_are_ratios_to_body_measurements(small_body, rest) -> None:  # type: ignore[no-untyped-def]
    short = skirt_fit(sized_skirt(small_body, rest, length=0.3, width=1.4,
                                  n_rings=N_RINGS, n_around=N_AROUND), small_body, rest,
                      N_AROUND)
    long = skirt_fit(sized_skirt(small_body, rest, length=0.6, width=2.0,
                                 n_rings=N_RINGS, n_around=N_AROUND), small_body, rest,
                     N_AROUND)
    assert short["length"] == pytest.approx(0.3, abs=0.02)
    assert long["length"] == pytest.approx(0.6, abs=0.02)
    assert 1.2 < short["width"] < long["width"] < 3.0
    with pytest.raises(ValidationError, match="fit.width"):
        sized_skirt(small_body, rest, width=0.5)


def _simulated(small_body, cases, motion, parameters, bundle):  # type: ignore[no-untyped-def]
    pose, translation = motion
    return simulate_dataset(small_body, cases, pose=pose, translation=translation, fps=FPS,
                            parameters=parameters, bundle=bundle, **SIM)


def _held_out_beats_nearest(sim, motion, held, config, bundle):  # type: ignore[no-untyped-def]
    pose, translation = motion
    assert bundle.stat().st_size > 0
    train = [s for s in sim.dataset.sequences if s.name != held]
    truth = next(s for s in sim.dataset.sequences if s.name == held)
    from clothlayer.sequence import Dataset

    model = train_model(Dataset(tuple(train)), config)
    pred = synthesize(model, pose=pose, translation=translation, fps=FPS,
                      parameters=truth.parameters).clothing.vertices
    error = mean_vertex_error_mm(pred, truth.clothing.vertices)
    nearest = min(mean_vertex_error_mm(s.clothing.vertices, truth.clothing.vertices)
                  for s in train)
    return error, nearest


def test_held_out_material_is_predicted_closer_than_the_nearest_training_sequence(
        material_sim, motion) -> None:  # type: ignore[no-untyped-def]
    sim, bundle = material_sim  # silk to denim in five steps (_material_cases)
    # the grid lies on a line in log-material space: one PCA component spans it
    config = TrainingConfig(n_components=20, test_fraction=0.0, reduce_parameters={"material": 1},
                            max_iterations=800, **NOISE)
    error, nearest = _held_out_beats_nearest(sim, motion, "mat_2", config, bundle)
    assert error < nearest, (error, nearest)


def test_held_out_size_is_predicted_closer_than_the_nearest_training_sequence(
        small_body, rest, motion, tmp_path) -> None:  # type: ignore[no-untyped-def]
    cases = []
    for i, (length, width) in enumerate([(0.35, 1.4), (0.40, 1.6), (0.45, 1.8), (0.50, 2.0),
                                         (0.55, 2.2)]):
        g = sized_skirt(small_body, rest, length=length, width=width, n_rings=N_RINGS,
                        n_around=N_AROUND)
        cases.append(SimulationCase(f"size_{i}", g, MATERIAL_PRESETS["cotton"],
                                    fit=skirt_fit(g, small_body, rest, N_AROUND)))
    config = TrainingConfig(n_components=20, test_fraction=0.0, max_iterations=800, **NOISE)
    sim = _simulated(small_body, cases, motion, ("fit",), tmp_path / "sim.zip")
    error, nearest = _held_out_beats_nearest(sim, motion, "size_2", config, tmp_path / "sim.zip")
    assert error < nearest, (error, nearest)


def test_simulate_command_writes_a_bundle_and_refuses_bad_materials(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import argparse
    import json

    from clothlayer.cli_simulate import add_simulate_command
    from clothlayer.formats import read_bundle

    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers())
    common = ["--topology", "notoes_collapse10pc", "--frames", "6", "--preroll", "2",
              "--rings", str(N_RINGS), "--around", str(N_AROUND)]
    args = parser.parse_args(["simulate", str(tmp_path / "out.zip"), "--material", "silk",
                              "--material", '{"preset": "denim", "density": 0.5}', *common,
                              "--report", str(tmp_path / "report.json")])
    assert args.func(args) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert len(report["sequences"]) == 2
    dataset = read_bundle(tmp_path / "out.zip")
    assert [len(s.parameters["material"]) for s in dataset.sequences] == [8, 8]
    assert dataset.sequences[0].clothing.n_frames == 6

    bad = parser.parse_args(["simulate", str(tmp_path / "bad.zip"), "--material",
                             '{"preset": "silk", "stiffness": 3}', *common])
    assert bad.func(bad) == 2
    assert "material.stiffness" in capsys.readouterr().err
    assert report["sequences"]["skirt_m0_l0.45_w1.6"]["pin_stiffness"] == 50.0

    kinematic = parser.parse_args(["simulate", str(tmp_path / "kinematic.zip"), *common,
                                   "--pin-stiffness", "kinematic", "--report",
                                   str(tmp_path / "kinematic.json")])
    assert kinematic.func(kinematic) == 0
    report = json.loads((tmp_path / "kinematic.json").read_text())
    assert [s["pin_stiffness"] for s in report["sequences"].values()] == [None]
    for value in ("0", "soft"):
        bad = parser.parse_args(["simulate", str(tmp_path / "bad.zip"), *common,
                                 "--pin-stiffness", value])
        assert bad.func(bad) == 2
        assert "pin_stiffness" in capsys.readouterr().err


def test_simulate_command_resamples_a_bvh_clip_to_its_frame_rate(tmp_path, shared_dir) -> None:  # type: ignore[no-untyped-def]
    import argparse

    from clothlayer.cli_simulate import add_simulate_command
    from clothlayer.formats import read_bundle

    clip = shared_dir / "data/motion/cmu/scaled_131_01.bvh"
    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers())
    args = parser.parse_args(["simulate", str(tmp_path / "cmu.zip"), "--bvh", str(clip),
                              "--fps", "30", "--topology", "notoes_collapse10pc", "--frames",
                              "4", "--preroll", "2", "--substeps", "4", "--iterations", "2",
                              "--rings", str(N_RINGS), "--around", str(N_AROUND)])
    assert args.func(args) == 0
    seq = read_bundle(tmp_path / "cmu.zip").sequences[0]
    # 120 fps mocap recorded at 30 fps: four frames span 0.1 s of the clip, not 0.025 s
    assert seq.clothing.fps == 30.0 and seq.clothing.n_frames == 4
    assert seq.body.translation is not None
    from clothlayer.body import load_body_model
    from clothlayer.bvh import read_bvh

    raw = read_bvh(clip, body=load_body_model("anny:notoes_collapse10pc"), units="cm")
    np.testing.assert_allclose(seq.body.translation, raw.translation[:16:4], atol=1e-9)


class _Stop(Exception):
    pass


def test_on_frame_reports_every_recorded_frame_and_a_raise_stops_the_simulation(
        small_body, skirt, motion) -> None:  # type: ignore[no-untyped-def]
    pose, translation = motion
    calls: list[tuple[int, int]] = []

    def stop_at_2(frame: int, n_frames: int) -> None:
        calls.append((frame, n_frames))
        if frame == 2:
            raise _Stop

    with pytest.raises(_Stop):
        simulate_garment(small_body, skirt, pose=pose[:8], translation=translation[:8], fps=FPS,
                         substeps=2, iterations=1, preroll_frames=3, on_frame=stop_at_2)
    # the preroll's frames first, negative: a caller can stop there too
    assert calls == [(-2, 8), (-1, 8), (0, 8), (1, 8), (2, 8)]
    calls.clear()

    def stop_in_preroll(frame: int, n_frames: int) -> None:
        calls.append((frame, n_frames))
        raise _Stop

    with pytest.raises(_Stop):
        simulate_garment(small_body, skirt, pose=pose[:8], translation=translation[:8], fps=FPS,
                         substeps=2, iterations=1, preroll_frames=3, on_frame=stop_in_preroll)
    assert calls == [(-2, 8)]

    # through simulate_dataset: the case's name in front; without a preroll frame 0 comes first
    seen: list[tuple[str, int, int]] = []
    cases = [SimulationCase(f"c{i}", skirt, MATERIAL_PRESETS["cotton"]) for i in range(2)]
    sim = simulate_dataset(small_body, cases, pose=pose[:3], translation=translation[:3],
                           fps=FPS, substeps=2, iterations=1, preroll_frames=0,
                           on_frame=lambda case, f, n: seen.append((case, f, n)))
    assert seen == [(c, f, 3) for c in ("c0", "c1") for f in range(3)]
    assert [s.clothing.n_frames for s in sim.dataset.sequences] == [3, 3]


def test_preroll_turns_the_body_rigidly_into_a_first_frame_turned_about_its_axis(
        small_body) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.body.skinning import skin
    from clothlayer.simulation import _from_rest, _preroll_motion

    rest = small_body.rest_vertices({})
    pose0 = np.zeros((small_body.n_joints, 3))
    pose0[0] = [0.0, 0.0, np.radians(120.0)]  # the root turned 120 degrees about the vertical
    blend = np.linspace(0.0, 1.0, 11)
    pose, translation = _preroll_motion(small_body, {}, pose0, np.zeros(3), blend)
    track = _from_rest(skin(small_body.skinning_weights,
                            small_body.joint_transforms({}, pose, translation), rest), rest,
                       blend)
    np.testing.assert_allclose(track[0], rest, atol=1e-9)
    end = skin(small_body.skinning_weights,
               small_body.joint_transforms({}, pose0[None], np.zeros((1, 3))), rest)[0]
    np.testing.assert_allclose(track[-1], end, atol=1e-9)
    # every preroll frame is the body turned, not squashed: half-way along straight lines
    # between rest and turned positions it is half as wide (cos 60 degrees)
    def width(frames: np.ndarray) -> np.ndarray:
        centre = frames[:, :, :2].mean(axis=1, keepdims=True)
        return np.linalg.norm(frames[..., :2] - centre, axis=-1).mean(axis=1)

    assert width(track).min() > 0.98 * width(rest[None])[0]
    straight = rest[None] * (1 - blend[:, None, None]) + end[None] * blend[:, None, None]
    assert width(straight).min() < 0.6 * width(rest[None])[0]


def test_a_window_that_starts_with_a_hand_at_the_skirt_starts_within_quality_limits(
        small_body, rest, shared_dir) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.cli_simulate import _clip_motions

    # CMU 006_10 (dribble with turns) from 3 s: the left hand hangs at the hip, the skirt's
    # default size and resolution (clothlayer simulate's). A preroll along straight lines from
    # rest positions drove the hand through the skirt: frame 0 stretched an edge 2.13x its
    # rest length and held cloth 2.7 mm inside the body
    clip = shared_dir / "data/motion/cmu-cc/006_10.bvh"
    _, pose, translation, _ = _clip_motions(f"{clip}:3s-6s", small_body, FPS, 2, "auto",
                                            False)[0]
    skirt = sized_skirt(small_body, rest, length=0.45, width=1.6, n_rings=16, n_around=48)
    result = simulate_garment(small_body, skirt, pose=pose, translation=translation, fps=FPS,
                              **SIM)
    assert result.stretch[:, 2].max() < 1.5
    assert result.penetration_mm.max() < 2.0


def test_a_soft_pin_lets_the_body_push_the_band_out_where_a_kinematic_one_stays_inside(
        small_body, rest, shared_dir) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.cli_simulate import _clip_motions
    from clothlayer.garment_sizes import DEFAULT_SIZES, sized_garment

    # CMU 002_04 (a jump) from 0.5 s: the arms come down against the chest, through the
    # dress's top band, which follows one blended transform of its anchors. Kinematic pins
    # cannot be moved by the contact and end 31.7 mm inside the upper arm; soft ones (the
    # default) are pushed out by it
    clip = shared_dir / "data/motion/cmu-cc/002_04.bvh"
    _, pose, translation, _ = _clip_motions(f"{clip}:0.5s-0.8s", small_body, FPS, 0, "auto",
                                            False)[0]
    dress = sized_garment("dress", small_body, rest, DEFAULT_SIZES["dress"], n_rings=16,
                          n_around=48)
    runs = {k: simulate_garment(small_body, dress, pose=pose, translation=translation, fps=FPS,
                                pin_stiffness=k, **SIM) for k in (None, 50.0)}
    kinematic, soft = runs[None], runs[50.0]
    assert kinematic.settings["pin_stiffness"] is None and soft.settings["pin_stiffness"] == 50.0
    assert kinematic.penetration_mm.max() > 20.0
    assert soft.penetration_mm.max() < 0.2 * kinematic.penetration_mm.max()
    assert soft.stretch[:, 2].max() < 1.5
    with pytest.raises(ValidationError, match="invalid simulation setting"):
        simulate_garment(small_body, dress, pose=pose[:2], translation=translation[:2], fps=FPS,
                         pin_stiffness=0.0)
