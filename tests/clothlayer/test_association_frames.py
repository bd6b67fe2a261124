"""The association made on several frames: each clothing vertex keeps the body region whose
motion explains its own (issue 20: a hand near a skirt on the reference frame tied skirt
vertices to the hand, and they followed it under every new motion)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from clothlayer import training
from clothlayer.association import Association, associate, most_consistent, vertex_normals
from clothlayer.body import load_body_model
from clothlayer.body.skinning import skin
from clothlayer.errors import ValidationError
from clothlayer.motion import walk
from clothlayer.offsets import OffsetLayer, offset_spread
from clothlayer.sequence import Dataset
from clothlayer.training import (
    ASSOCIATION_SCORE_FRAMES,
    TrainingConfig,
    associate_dataset,
    association_frames,
    score_frames,
)

from ..conftest import SMALL_TOPOLOGY

N_FRAMES = 40


@pytest.fixture(scope="module")
def walking() -> dict[str, Any]:
    """The small Anny body walking, its arms swung wider so that a hand moves far from the
    thigh: the rest body, its per-frame joint transforms and posed vertices."""
    body = load_body_model(f"anny:{SMALL_TOPOLOGY}")
    pose, translation = walk(body.joint_names, N_FRAMES)
    phase = np.sin(np.linspace(0, 4 * np.pi, N_FRAMES))
    for side in ("L", "R"):
        pose[:, body.joint_names.index(f"upperarm01.{side}"), 0] += 0.6 * phase
    rest = body.rest_vertices({})
    transforms = body.joint_transforms({}, pose, translation)
    return {"body": body, "rest": rest, "transforms": transforms,
            "posed": skin(body.skinning_weights, transforms, rest)}


def _region_garment(walking: dict[str, Any], joints: tuple[str, ...]) -> dict[str, Any]:
    """A tight garment over the body vertices that ``joints`` dominate, 1.5 cm out, moving
    exactly with those vertices' own skinning (a sleeve on the arm, a leg on the thigh)."""
    body = walking["body"]
    names = np.array(body.joint_names)
    region = np.isin(names[body.dominant_joints()], joints)
    faces = body.faces[region[body.faces].all(axis=1)]
    source = np.unique(faces)
    remap = np.full(len(region), -1)
    remap[source] = np.arange(len(source))
    normals = vertex_normals(walking["rest"], body.faces)
    cloth_rest = walking["rest"][source] + 0.015 * normals[source]
    clothing = skin(body.skinning_weights[source], walking["transforms"], cloth_rest)
    return {"faces": remap[faces], "clothing": clothing, "source": source}


def _spread(body: Any, walking: dict[str, Any], clothing: np.ndarray,
            candidate: Association) -> np.ndarray:
    layer = OffsetLayer(candidate.indices, candidate.weights, body.skinning_weights)
    return offset_spread(layer.extract(clothing, walking["transforms"], walking["rest"]))


def _fixed(n_c: int, body_vertices: np.ndarray) -> Association:
    """Every clothing vertex tied to the same four body vertices, equally."""
    n_f = len(body_vertices)
    return Association(indices=np.broadcast_to(body_vertices, (n_c, n_f)).copy(),
                       weights=np.full((n_c, n_f), 1.0 / n_f), sparse_clothing=np.zeros(0, int),
                       sparse_body=np.zeros(0, int), reached=np.ones(n_c, bool))


def _dominated_by(walking: dict[str, Any], association: Association, joints: tuple[str, ...]
                  ) -> np.ndarray:
    """Share of each clothing vertex's association weight on body vertices ``joints`` rule."""
    body = walking["body"]
    on = np.isin(np.array(body.joint_names)[body.dominant_joints()], joints)
    share: np.ndarray = (on[association.indices] * association.weights).sum(axis=1)
    return share


@pytest.mark.parametrize(
    ("garment_joints", "wrong_joint"),
    [
        # a skirt-like piece on the thigh, wrongly tied to the hand on the reference frame
        (("upperleg01.L", "upperleg02.L"), "wrist.L"),
        # a sleeve on the arm, wrongly tied to the chest: the arm must win here
        (("upperarm01.L", "upperarm02.L", "lowerarm01.L", "lowerarm02.L"), "spine03"),
    ],
)
def test_the_region_that_moves_the_garment_beats_the_one_near_it_on_one_frame(
    walking: dict[str, Any], garment_joints: tuple[str, ...], wrong_joint: str
) -> None:
    body = walking["body"]
    g = _region_garment(walking, garment_joints)
    n_c = len(g["source"])
    right = associate(g["clothing"][0], g["faces"], walking["posed"][0], body.faces, n_f=4)
    assert _dominated_by(walking, right, garment_joints).mean() > 0.8  # the honest candidate
    wrong_vertices = np.flatnonzero(
        body.dominant_joints() == body.joint_names.index(wrong_joint))[:4]
    wrong = _fixed(n_c, wrong_vertices)
    spreads = {id(c): _spread(body, walking, g["clothing"], c) for c in (right, wrong)}
    # garment vertices that move mostly with the region's bones (a shoulder-top vertex of the
    # "sleeve" moves with the trunk: there the chest may explain it better, and may win)
    columns = [body.joint_names.index(j) for j in garment_joints]
    moved = np.asarray(body.skinning_weights[g["source"]][:, columns].sum(axis=1)).ravel() > 0.5
    assert moved.mean() > 0.85
    for order in ([wrong, right], [right, wrong]):  # whichever frame came first
        chosen = most_consistent(order, np.stack([spreads[id(c)] for c in order]))
        same = (chosen.indices == right.indices).all(axis=1)
        assert same[moved].all()
        assert_array_equal(chosen.weights[same], right.weights[same])


def test_identical_candidates_give_the_first_back_and_spread_ranks_each_vertex() -> None:
    rng = np.random.default_rng(0)
    n_c, n_f = 6, 3
    a = Association(indices=rng.integers(0, 50, (n_c, n_f)), weights=np.full((n_c, n_f), 1 / 3),
                    sparse_clothing=np.arange(2), sparse_body=np.arange(2),
                    reached=np.ones(n_c, bool))
    b = Association(indices=a.indices + 50, weights=a.weights, sparse_clothing=np.arange(1),
                    sparse_body=np.arange(1), reached=np.zeros(n_c, bool))
    same = most_consistent([a, a], np.ones((2, n_c)))
    assert_array_equal(same.indices, a.indices)
    spread = np.array([[1.0, 0.0, 1.0, np.nan, 2.0, 1.0], [0.5, 1.0, 1.0, 1.0, np.inf, 1.0]])
    mixed = most_consistent([a, b], spread)
    pick_b = np.array([True, False, False, True, False, False])  # ties and inf: the first
    assert_array_equal(mixed.indices, np.where(pick_b[:, None], b.indices, a.indices))
    assert_array_equal(mixed.reached, ~pick_b)
    assert_array_equal(mixed.sparse_clothing, a.sparse_clothing)


def test_smoothing_removes_a_lone_choice_and_keeps_a_clear_region() -> None:
    # a strip of 8 triangles, vertices 0-9 along it
    faces = np.array([[i, i + 1, i + 2] for i in range(8)])
    a, b = _fixed(10, np.arange(4)), _fixed(10, np.arange(4, 8))
    spread = np.ones((2, 10))
    spread[1, :5] = 0.2  # b clearly steadier on the left half
    spread[1, 5:] = 1.5  # and clearly worse on the right, but for vertex 8 (barely better)
    spread[1, 8] = 0.98
    raw = most_consistent([a, b], spread)
    assert_array_equal(raw.indices[:, 0] >= 4, [1, 1, 1, 1, 1, 0, 0, 0, 1, 0])
    smooth = most_consistent([a, b], spread, cloth_faces=faces, smoothing=2)
    picks_b = smooth.indices[:, 0] >= 4
    assert picks_b[:4].all() and not picks_b[6:].any()
    with pytest.raises(ValidationError) as err:
        most_consistent([a, b], spread, smoothing=1)
    assert err.value.field == "cloth_faces"
    with pytest.raises(ValidationError) as err:
        most_consistent([a, b], spread, cloth_faces=faces, smoothing=-1)
    assert err.value.field == "smoothing"


def test_most_consistent_refuses_malformed_candidates() -> None:
    a = _fixed(5, np.arange(4))
    with pytest.raises(ValidationError, match="at least one"):
        most_consistent([], np.zeros((0, 5)))
    with pytest.raises(ValidationError, match="alike"):
        most_consistent([a, _fixed(5, np.arange(3))], np.zeros((2, 5)))
    with pytest.raises(ValidationError) as err:
        most_consistent([a, a], np.zeros((2, 4)))
    assert err.value.field == "spread"


def test_offset_spread_is_zero_for_constant_offsets_and_the_rms_otherwise() -> None:
    d = np.zeros((4, 2, 3))
    d[:, 1, 0] = [1.0, -1.0, 1.0, -1.0]
    assert_array_equal(offset_spread(d), [0.0, 1.0])


def test_frames_start_at_the_reference_spread_over_every_sequence_and_skip_held_out(
    walk_dataset: Dataset,
) -> None:
    lengths = [s.clothing.n_frames for s in walk_dataset.sequences]
    assert association_frames(walk_dataset, (2, 5), 1) == [(2, 5)]
    frames = association_frames(walk_dataset, (2, 5), 8)
    assert frames[0] == (2, 5) and len(set(frames)) == len(frames) == 8
    assert {i for i, _ in frames} == set(range(len(lengths)))
    assert all(0 <= k < lengths[i] for i, k in frames)
    usable = [np.arange(n) % 3 != 0 for n in lengths]
    picked = score_frames(walk_dataset, 30, usable)
    assert sum(len(p) for p in picked) <= 30
    assert all(len(p) and u[p].all() for p, u in zip(picked, usable, strict=True))
    every = score_frames(walk_dataset, 10**6)
    assert [len(p) for p in every] == lengths


def test_training_association_is_steadier_than_the_reference_frame_alone(
    walk_dataset: Dataset, monkeypatch: pytest.MonkeyPatch,
) -> None:
    body = load_body_model(walk_dataset.sequences[0].body.model)
    single = associate_dataset(walk_dataset, body, TrainingConfig(association_frames=1))
    several = associate_dataset(walk_dataset, body, TrainingConfig())
    monkeypatch.setattr(training, "ASSOCIATION_SMOOTHING", 0)
    unsmoothed = associate_dataset(walk_dataset, body, TrainingConfig())
    # the single frame is the paper's association of frame 0 of the first sequence
    seq = walk_dataset.sequences[0]
    assert seq.body.pose is not None and seq.body.translation is not None
    t = body.joint_transforms(seq.body.shape, seq.body.pose[:1], seq.body.translation[:1])
    paper = associate(seq.clothing.vertices[0], seq.clothing.faces,
                      skin(body.skinning_weights, t, body.rest_vertices(seq.body.shape))[0],
                      body.faces)
    assert_array_equal(single.indices, paper.indices)
    picked = score_frames(walk_dataset, ASSOCIATION_SCORE_FRAMES)

    def spread(layer: OffsetLayer) -> np.ndarray:
        parts = []
        for s, idx in zip(walk_dataset.sequences, picked, strict=True):
            assert s.body.pose is not None and s.body.translation is not None
            tr = body.joint_transforms(s.body.shape, s.body.pose[idx], s.body.translation[idx])
            parts.append(layer.extract(s.clothing.vertices[idx], tr,
                                       body.rest_vertices(s.body.shape)))
        return offset_spread(np.concatenate(parts))

    before, after, per_vertex = spread(single), spread(several), spread(unsmoothed)
    # each vertex's own best: never less steady than the reference frame's association
    assert np.all(per_vertex <= before + 1e-12)
    assert per_vertex.mean() < before.mean()
    # smoothed choices give a little of that up for neighbours that agree, not all of it
    assert per_vertex.mean() <= after.mean() < before.mean()
    assert np.allclose(several.weights.sum(axis=1), 1.0)


def test_association_frames_is_validated() -> None:
    for bad in (0, 65, 2.5):
        with pytest.raises(ValidationError) as err:
            TrainingConfig(association_frames=bad).validate()  # type: ignore[arg-type]
        assert err.value.field == "config.association_frames"
