"""The pose prior's centre: where the arms are when the surface does not show them
(:data:`RELAXED_ARMS`, :func:`prior_centre`), and how it was measured (:func:`arm_medians`).

The prior pulls every fitted bone towards a centre. For the spine, neck and legs that is
Anny's rest pose (zero). For the arms it is the median pose of people moving: Anny's rest
pose holds the arms out in an A, which no one in motion does, and on a capture whose arms are
fused into the rest of the surface (a multi-view reconstruction of arms against a dress or a
torso) the data barely see the arms, so the prior decides where they go. Centred on the A it
decided wrongly: on the known-truth capture-like skirt under CMU clip 131_02, frame 0's
objective scored the true pose 1.19 against the estimate's 1.13, of which the prior 0.24
against 0.11 (the true upper arms rolled 1.2-1.3 rad down from the A and twisted 0.5-0.8).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from clothlayer.body.anny_model import AnnyBody
from clothlayer.typed import FloatArray

#: The arm bones whose prior is centred on :data:`RELAXED_ARMS` (the fitted arm bones).
ARM_BONES = ("clavicle", "upperarm01", "lowerarm01", "wrist")
#: Per bone of :data:`ARM_BONES`, the left side's rotation vector (Anny's 'local-ref'
#: parameterisation, radians): the per-component median over every frame of the seven
#: Character Creator clips of the motion library that the known-truth report does not use
#: (run 002_03, 002_06, 005_01, 006_02, dribble 006_10, 007_04, 007_12: 5,552 frames with
#: their left-right mirrors), retargeted onto Anny with the arms kept out of the trunk
#: (:func:`arm_medians`, :func:`clothlayer.bvh.clear_arms`; regenerate with
#: ``python -m clothlayer.estimation.prior``). The right side is the mirror
#: (:func:`clothlayer.motion.mirror`: ``(x, y, z) -> (x, -y, -z)``). Measured by the
#: known-truth report's frame 0 on its capture-like cases (``bench/estimation_frame0.py``),
#: held out from these clips.
RELAXED_ARMS: dict[str, tuple[float, float, float]] = {
    "clavicle": (0.1386, -0.1577, 0.1726),
    "upperarm01": (0.2748, 0.7107, -0.4786),
    "lowerarm01": (-0.0737, -0.3266, 0.1078),
    "wrist": (-0.3122, -0.0199, 0.4145),
}
#: The clips :data:`RELAXED_ARMS` was measured on, under ``data/motion/cmu-cc`` of the
#: shared data folder.
PRIOR_CLIPS = ("002_03", "002_06", "005_01", "006_02", "006_10", "007_04", "007_12")


def prior_centre(bone_names: Sequence[str]) -> FloatArray:
    """The pose prior's centre for the fitted bones ``bone_names``: :data:`RELAXED_ARMS` on
    the arms (mirrored on the right), zero elsewhere.

    Parameters
    ----------
    bone_names : sequence of str
        The fitted bones, Anny's names (``.L`` / ``.R`` on the sides).

    Returns
    -------
    (J', 3) float64
        Rotation vectors.
    """
    out = np.zeros((len(bone_names), 3))
    for k, name in enumerate(bone_names):
        bone, _, side = name.partition(".")
        if bone in RELAXED_ARMS:
            left = np.asarray(RELAXED_ARMS[bone])
            out[k] = left if side == "L" else left * np.array([1.0, -1.0, -1.0])
    return out


def arm_medians(paths: Sequence[str | Path], body: AnnyBody) -> dict[str, FloatArray]:
    """Per bone of :data:`ARM_BONES`, the left side's median rotation vector over every frame
    of the BVH clips ``paths`` and of their left-right mirrors, retargeted onto ``body``.

    Parameters
    ----------
    paths : sequence of path
        BVH files of any rig :func:`clothlayer.motion.read_bvh` retargets.
    body : AnnyBody

    Returns
    -------
    dict of str to (3,) float64
    """
    from clothlayer.motion import mirror, read_bvh

    poses = []
    for path in paths:  # a few clips: inherent
        motion = read_bvh(path, body=body)
        poses += [motion.pose, mirror(body.joint_names, motion.pose, motion.translation)[0]]
    pose = np.concatenate(poses)
    return {bone: np.median(pose[:, body.joint_names.index(f"{bone}.L")], axis=0)
            for bone in ARM_BONES}


if __name__ == "__main__":  # prints RELAXED_ARMS from the shared data folder
    import sys

    from clothlayer.body.anny_model import load_body_model

    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/data/motion/cmu-cc")
    medians = arm_medians([folder / f"{clip}.bvh" for clip in PRIOR_CLIPS],
                          load_body_model("anny:notoes_collapse10pc"))
    for bone, value in medians.items():
        print(f'    "{bone}": ({", ".join(f"{x:.4f}" for x in value)}),')
