"""The paper's pipeline end to end on the real Anny body (small topology for speed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clothlayer.body import load_body_model
from clothlayer.errors import ModelIntegrityError, ValidationError
from clothlayer.garments import load_mhclo
from clothlayer.metrics import mean_vertex_error_mm
from clothlayer.model import ClothingModel
from clothlayer.motion import WalkParameters, walk
from clothlayer.offsets import OffsetLayer
from clothlayer.sequence import BodySequence, Dataset, MeshSequence, Sequence
from clothlayer.synthesis import synthesize
from clothlayer.synthetic import (
    generate_dataset,
    generate_sequence,
    make_garment,
    training_motions,
)
from clothlayer.training import TrainingConfig, associate_dataset, train_model

from ..conftest import SMALL_TOPOLOGY

BODY = f"anny:{SMALL_TOPOLOGY}"


# walk_dataset and walk_model (four skirt walks, 20 components) are in conftest.py, shared
# with test_synthesis_collision.


def test_exact_offset_layer_reconstructs_and_error_falls_with_components() -> None:
    """A garment that is an exact offset layer over the posed body is rebuilt to 0.5 mm."""
    body = load_body_model(BODY)
    base = generate_dataset(n_sequences=1, n_frames=30, topology=SMALL_TOPOLOGY, dynamic=False)
    seq = base.sequences[0]
    layer = associate_dataset(base, body, TrainingConfig())
    rng = np.random.default_rng(0)
    # constant offsets from the fuzzy anchors plus a low-rank time-varying part
    rest = body.rest_vertices(seq.body.shape)
    offsets0 = seq.clothing.vertices[0] * 0 + (layer.anchors(rest) * 0.05)
    basis = rng.normal(size=(3, seq.clothing.n_vertices, 3)) * 0.004
    coeff = rng.normal(size=(30, 3))
    offsets = offsets0[None] + np.einsum("tk,knd->tnd", coeff, basis)
    assert seq.body.pose is not None and seq.body.translation is not None
    transforms = body.joint_transforms(seq.body.shape, seq.body.pose, seq.body.translation)
    clothing = layer.repose(offsets, transforms, rest)
    exact = Dataset((Sequence("exact", MeshSequence(clothing, seq.clothing.faces), seq.body),))
    model = train_model(exact, TrainingConfig(n_components=None, test_fraction=0.0,
                                              max_iterations=50))
    errors = model.manifest["metrics"]["pca_error_mm"]
    ks = sorted(int(k) for k in errors)
    curve = [errors[str(k)] for k in ks]
    assert curve[-1] < 0.5
    assert errors["1"] > 10 * errors[str(ks[-1])]
    assert all(b <= a + 1e-9 for a, b in zip(curve, curve[1:], strict=False))
    offset_curve = model.manifest["metrics"]["pca_offset_error_curve"]["mean_error_mm"]
    assert all(b <= a + 1e-9 for a, b in zip(offset_curve, offset_curve[1:], strict=False))


def test_held_out_frames_are_predicted_within_twice_the_training_error(
    walk_model: ClothingModel,
) -> None:
    metrics = walk_model.manifest["metrics"]
    assert metrics["n_test_frames"] > 0
    assert metrics["E_pred_mm"] <= 2.0 * metrics["E_train_mm"], metrics
    # and the regression learned something: far better than the mean offset
    assert metrics["E_train_mm"] < 0.2 * metrics["pca_error_mm"]["1"]


def test_model_round_trips_through_its_folder_and_refuses_tampering(
    walk_model: ClothingModel, walk_dataset: Dataset, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    manifest = walk_model.save(tmp_path / "m")
    assert set(manifest["files"]) == {"arrays.npz"}
    loaded = ClothingModel.load(tmp_path / "m")
    seq = walk_dataset.sequences[0]
    assert seq.body.pose is not None and seq.body.translation is not None
    a = synthesize(walk_model, pose=seq.body.pose, translation=seq.body.translation)
    b = synthesize(loaded, pose=seq.body.pose, translation=seq.body.translation)
    np.testing.assert_array_equal(a.clothing.vertices, b.clothing.vertices)
    with pytest.raises(FileExistsError):
        walk_model.save(tmp_path / "m")
    arrays = tmp_path / "m" / "arrays.npz"
    data = bytearray(arrays.read_bytes())
    data[len(data) // 2] ^= 0xFF
    arrays.write_bytes(bytes(data))
    with pytest.raises(ModelIntegrityError, match="checksum"):
        ClothingModel.load(tmp_path / "m")
    (tmp_path / "m" / "manifest.json").write_text("{not json")
    with pytest.raises(ModelIntegrityError, match="manifest"):
        ClothingModel.load(tmp_path / "m")


#: Shape B of the transfer tests: clearly another body (the skirt moves 8 cm on average).
#: With the larger change {"weight": 0.8, "height": 0.7, "gender": 0.2} (14 cm) the skirt and
#: three MakeHuman garments stay within 5 mm but male_worksuit01 reaches 6.1 mm: MakeHuman binds
#: it to helper geometry that scales with the body, which absolute offsets do not model.
SHAPE_B = {"weight": 0.7, "height": 0.62, "gender": 0.3}
NEW_MOTION = WalkParameters(speed=1.1, cadence=0.85, hip_amplitude=0.4, knee_amplitude=0.6,
                            arm_amplitude=0.3, twist=0.08, turn_rate=0.1, phase=1.0)


def _transfer_error(body_name: str, binding, garment_body=None) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Train on shape A (neutral), synthesize on SHAPE_B under a new motion; error vs truth."""
    body = load_body_model(body_name)
    gen = [generate_sequence(body, binding, name=f"w{i}", n_frames=40, motion=m,
                             garment_body=garment_body).sequence
           for i, m in enumerate(training_motions(6, seed=1))]
    model = train_model(Dataset(tuple(gen)), TrainingConfig(n_components=20))
    truth = generate_sequence(body, binding, name="b", n_frames=40, motion=NEW_MOTION,
                              shape=SHAPE_B, garment_body=garment_body).sequence
    assert truth.body.pose is not None and truth.body.translation is not None
    on_b = synthesize(model, pose=truth.body.pose, translation=truth.body.translation,
                      shape=SHAPE_B)
    on_a = synthesize(model, pose=truth.body.pose, translation=truth.body.translation)
    return (mean_vertex_error_mm(on_b.clothing.vertices, truth.clothing.vertices),
            mean_vertex_error_mm(on_a.clothing.vertices, truth.clothing.vertices))


def test_new_shape_and_motion_match_the_skirt_bound_to_that_shape() -> None:
    """Paper §5.1: the skirt learned on shape A, synthesized on B, vs. bound directly to B.

    Runs on Anny's default topology: on the 1,229-vertex one the coarse body alone costs
    4 mm of transfer error in the rest pose (measured), most of the 5 mm budget.
    """
    body = load_body_model("anny:anny")
    binding = make_garment(body, "skirt")  # built on shape A (neutral), as in training
    error, unchanged = _transfer_error("anny:anny", binding)
    assert error < 5.0, error
    assert unchanged > 3 * error, (error, unchanged)  # shape B really is another body


@pytest.mark.shared
@pytest.mark.parametrize("garment", ["female_casualsuit01", "female_elegantsuit01",
                                     "male_casualsuit01", "male_worksuit01"])
def test_new_shape_matches_the_makehuman_garment_bound_to_that_shape(
    garment: str, shared_dir
) -> None:  # type: ignore[no-untyped-def]
    binding = load_mhclo(shared_dir / "data/garments/makehuman" / garment / f"{garment}.mhclo")
    error, unchanged = _transfer_error("anny:anny", binding,
                                       garment_body=load_body_model("anny:anny-full"))
    assert error < 5.0, error
    assert unchanged > 3 * error, (error, unchanged)


def test_synthesis_warns_outside_the_training_range_and_refuses_unknown_names(
    walk_model: ClothingModel,
) -> None:
    body = load_body_model(BODY)
    pose, translation = walk(body.joint_names, 20, 30.0, WalkParameters(speed=4.0))
    result = synthesize(walk_model, pose=pose, translation=translation)
    assert any(w.startswith("speed ") for w in result.warnings), result.warnings
    with pytest.raises(ValidationError, match="parameters.stiffness"):
        synthesize(walk_model, pose=pose, translation=translation, parameters={"stiffness": 1})
    with pytest.raises(ValidationError, match="translation"):
        synthesize(walk_model, pose=pose, translation=translation[:3])


def test_per_sequence_parameters_drive_the_garment() -> None:
    """A fit-like parameter that scales the skirt's flare is learned and interpolated."""
    body = load_body_model(BODY)
    binding = make_garment(body, "skirt")
    seqs, truths = [], {}
    for i, fit in enumerate([0.8, 0.9, 1.0, 1.1, 1.2]):
        scaled = type(binding)(binding.triangles, binding.barycentric, binding.offsets * fit,
                               binding.faces, binding.hang)
        gen = generate_sequence(body, scaled, name=f"fit{i}", n_frames=40,
                                motion=WalkParameters(phase=0.3 * i), parameters={"fit": fit})
        if fit == 1.0:
            truths["held"] = gen.sequence
            continue
        seqs.append(gen.sequence)
    model = train_model(Dataset(tuple(seqs)), TrainingConfig(n_components=20))
    held = truths["held"]
    assert held.body.pose is not None and held.body.translation is not None
    pred = synthesize(model, pose=held.body.pose, translation=held.body.translation,
                      parameters={"fit": 1.0})
    err = mean_vertex_error_mm(pred.clothing.vertices, held.clothing.vertices)
    nearest = min(mean_vertex_error_mm(s.clothing.vertices, held.clothing.vertices)
                  for s in seqs if s.parameters["fit"] in (0.9, 1.1))
    assert err < nearest, (err, nearest)
    assert json.dumps(model.manifest)  # the manifest is plain JSON


def test_offset_layer_is_exactly_invertible(walk_dataset: Dataset) -> None:
    body = load_body_model(BODY)
    layer = associate_dataset(walk_dataset, body, TrainingConfig())
    assert isinstance(layer, OffsetLayer)
    seq = walk_dataset.sequences[1]
    assert seq.body.pose is not None and seq.body.translation is not None
    transforms = body.joint_transforms(seq.body.shape, seq.body.pose, seq.body.translation)
    rest = body.rest_vertices(seq.body.shape)
    offsets = layer.extract(seq.clothing.vertices, transforms, rest)
    back = layer.repose(offsets, transforms, rest)
    assert np.abs(back - seq.clothing.vertices).max() < 1e-6


def test_body_without_pose_is_refused_with_a_clear_error(walk_dataset: Dataset) -> None:
    seq = walk_dataset.sequences[0]
    meshes_only = BodySequence(shape={}, pose=None, translation=None,
                               vertices=np.zeros((seq.clothing.n_frames, 10, 3)), model=BODY,
                               source="body.zip")
    ds = Dataset((Sequence("x", seq.clothing, meshes_only),))
    with pytest.raises(ValidationError, match="no pose"):
        train_model(ds)


# --- issue 20: bounded extrapolation, collisions, quality --------------------------------------

#: A turning, twisting walk the four training walks never made (six input columns leave their
#: range): the bare network moves the skirt 3.8 m/s, faster than any training vertex (2.7 m/s).
TURNING_WALK = WalkParameters(speed=0.5, cadence=0.6, twist=0.5, turn_rate=1.0)


def test_bounded_extrapolation_moves_no_vertex_faster_than_training(
    walk_model: ClothingModel,
) -> None:
    body = load_body_model(BODY)
    pose, translation = walk(body.joint_names, 40, 30.0, TURNING_WALK)
    envelope = walk_model.training_envelope()
    assert envelope.stored and envelope.max_vertex_speed is not None
    free = synthesize(walk_model, pose=pose, translation=translation, extrapolation="free")
    bounded = synthesize(walk_model, pose=pose, translation=translation)
    assert free.quality is not None and bounded.quality is not None
    # the bound changes the answer: the free network moves the garment faster. Whether it also
    # passes the training's fastest vertex depends on the trained weights, which differ between
    # machines (float rounding in training): 3.8 against 2.70 m/s where this test was written,
    # 2.0 against 2.70 on another machine, so the test asks only that bounding slows it
    assert free.quality.max_vertex_speed > bounded.quality.max_vertex_speed, free.quality
    assert bounded.quality.max_vertex_speed <= envelope.max_vertex_speed, bounded.quality
    # the coefficients stay inside the training range (plus the soft margin)
    span = envelope.coef_max - envelope.coef_min
    assert (bounded.coefficients >= envelope.coef_min - 0.051 * span).all()
    assert (bounded.coefficients <= envelope.coef_max + 0.051 * span).all()
    # the range warnings stay, and the report names the same columns
    assert bounded.warnings and len(bounded.warnings) == len(bounded.quality.inputs_out_of_range)
    assert bounded.quality.verdict in ("warning", "poor")
    with pytest.raises(ValidationError, match="extrapolation"):
        synthesize(walk_model, pose=pose, translation=translation, extrapolation="wild")  # type: ignore[arg-type]


def test_inside_the_training_range_bounding_changes_nothing(
    walk_model: ClothingModel, walk_dataset: Dataset,
) -> None:
    seq = walk_dataset.sequences[2]
    assert seq.body.pose is not None and seq.body.translation is not None
    free = synthesize(walk_model, pose=seq.body.pose, translation=seq.body.translation,
                      extrapolation="free", resolve_collisions=False)
    bounded = synthesize(walk_model, pose=seq.body.pose, translation=seq.body.translation,
                         resolve_collisions=False)
    assert not bounded.warnings
    # under a millimetre: only the network's guesses of the smallest components (noise, ranges
    # of 1e-3) pass their training range, and are pulled back
    np.testing.assert_allclose(bounded.clothing.vertices, free.clothing.vertices, atol=1e-3)
    q = synthesize(walk_model, pose=seq.body.pose, translation=seq.body.translation).quality
    assert q is not None and q.verdict == "ok", q
    assert q.penetration_max_mm == 0.0 and not q.inputs_out_of_range
    assert q.training_jitter_mm is not None and q.jitter_mm <= 1.5 * q.training_jitter_mm
    assert 0.9 < q.stretch_mean < 1.1
    assert json.dumps(q.to_dict())


def _strip_envelope(folder) -> None:  # type: ignore[no-untyped-def]
    """Make a saved model look like one saved before the training envelope existed."""
    from clothlayer.model import sha256_file

    arrays_path, manifest_path = folder / "arrays.npz", folder / "manifest.json"
    with np.load(arrays_path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if not k.startswith("envelope_")}
    with open(arrays_path, "wb") as fh:
        np.savez(fh, allow_pickle=False, **arrays)
    manifest = json.loads(manifest_path.read_text())
    manifest.pop("envelope")
    manifest["files"]["arrays.npz"] = sha256_file(arrays_path)
    manifest_path.write_text(json.dumps(manifest))


def test_a_model_saved_without_the_envelope_still_synthesizes_bounded(
    walk_model: ClothingModel, tmp_path,
) -> None:  # type: ignore[no-untyped-def]
    walk_model.save(tmp_path / "m")
    loaded = ClothingModel.load(tmp_path / "m")
    assert loaded.envelope is not None
    np.testing.assert_array_equal(loaded.envelope.coef_max, walk_model.training_envelope().coef_max)
    _strip_envelope(tmp_path / "m")
    old = ClothingModel.load(tmp_path / "m")
    assert old.envelope is None and not old.training_envelope().stored
    body = load_body_model(BODY)
    pose, translation = walk(body.joint_names, 40, 30.0, TURNING_WALK)
    free = synthesize(old, pose=pose, translation=translation, extrapolation="free")
    result = synthesize(old, pose=pose, translation=translation)
    assert result.quality is not None and free.quality is not None
    assert result.quality.training_jitter_mm is None
    assert result.quality.training_max_vertex_speed is None
    assert any("saved before" in r for r in result.quality.reasons)
    # the bounds derived from the PCA (3 sigma) still tame the network
    assert result.quality.max_vertex_speed < free.quality.max_vertex_speed
