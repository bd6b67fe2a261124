"""The generalization benchmark's leave-one-clip-out split: a model is never trained on the clip
it is judged on, nor on another window of the same file (no simulation is run)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.imports import bench_module

report = bench_module("generalization_report")


def test_folds_never_train_on_the_held_out_file(tmp_path: Path) -> None:
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    library = {"a_early": f"{a}:0s-2s", "a_late": f"{a}:2s-4s", "b": str(b),
               "c": f"{tmp_path / 'c.bvh'}:120-360"}
    split = dict(report.folds(library, ["a_late", "b", "c"]))
    assert split == {"a_late": ["b", "c"], "b": ["a_early", "a_late", "c"],
                     "c": ["a_early", "a_late", "b"]}


def test_the_library_split_holds_out_what_the_issue_asks() -> None:
    held = report.HELD_OUT
    assert len(held) >= 6 and {"jump_002_04", "dance_005_02"} <= set(held)
    assert any(h.startswith("dribble") for h in held)
    for h, train in report.folds(report.LIBRARY, held):
        assert train and h not in train
        assert all(report.source_of(report.LIBRARY[t]) != report.source_of(report.LIBRARY[h])
                   for t in train)
    for h, train in report.folds(report.LIBRARY, report.QUICK_HELD_OUT):
        assert h not in train


def test_aligned_frames_cycle_a_shorter_clip() -> None:
    np.testing.assert_array_equal(report.aligned(5, 3), [0, 1, 2, 0, 1])
    np.testing.assert_array_equal(report.aligned(3, 5), [0, 1, 2])
