"""Procedural body motion for Anny: walk-like cycles with controllable speed and style.

Used to generate training data with known ground truth and new motions for synthesis. The
bones and axes were read off Anny's ``local-ref`` rig: a rotation about a thigh's local X axis
swings the leg in the sagittal plane (negative = forward, Anny faces −Y), about a shin's X
axis bends the knee (positive = the calf goes back).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from clothlayer.errors import ValidationError
from clothlayer.typed import FloatArray


@dataclass(frozen=True)
class WalkParameters:
    """A walk cycle.

    Attributes
    ----------
    speed : float
        Forward speed, m/s.
    cadence : float
        Gait cycles per second.
    hip_amplitude : float
        Thigh swing amplitude, radians.
    knee_amplitude : float
        Peak knee bend, radians.
    arm_amplitude : float
        Arm swing amplitude, radians.
    twist : float
        Torso twist amplitude, radians.
    turn_rate : float
        Heading change, radians per second.
    phase : float
        Cycle phase at frame 0, radians.
    """

    speed: float = 1.0
    cadence: float = 0.9
    hip_amplitude: float = 0.45
    knee_amplitude: float = 0.7
    arm_amplitude: float = 0.35
    twist: float = 0.08
    turn_rate: float = 0.0
    phase: float = 0.0

    def to_dict(self) -> dict[str, float]:
        """As plain data."""
        return asdict(self)


def walk(
    joint_names: list[str], n_frames: int, fps: float = 30.0,
    params: WalkParameters | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Pose and root translation of a procedural walk.

    Parameters
    ----------
    joint_names : list of str
        The body model's joints (Anny's bone labels).
    n_frames : int
    fps : float
    params : WalkParameters, optional

    Returns
    -------
    pose : (T, J, 3) float64
        Rotation vectors.
    translation : (T, 3) float64
    """
    if n_frames < 1:
        raise ValidationError("a motion needs at least one frame", field="n_frames",
                              value=n_frames)
    p = params or WalkParameters()
    index = {name: i for i, name in enumerate(joint_names)}
    t = np.arange(n_frames) / fps
    w = 2 * np.pi * p.cadence * t + p.phase
    pose = np.zeros((n_frames, len(joint_names), 3))

    def rot(bone: str, axis: int, angle: FloatArray | float) -> None:
        if bone in index:
            pose[:, index[bone], axis] += angle

    swing = p.hip_amplitude * np.sin(w)
    rot("upperleg01.L", 0, -swing)
    rot("upperleg01.R", 0, swing)
    rot("lowerleg01.L", 0, p.knee_amplitude * np.clip(np.sin(w + np.pi / 2), 0, None))
    rot("lowerleg01.R", 0, p.knee_amplitude * np.clip(np.sin(w - np.pi / 2), 0, None))
    rot("upperarm01.L", 0, p.arm_amplitude * np.sin(w))
    rot("upperarm01.R", 0, -p.arm_amplitude * np.sin(w))
    rot("lowerarm01.L", 0, -0.3 * p.arm_amplitude * (1 + np.sin(w)))
    rot("lowerarm01.R", 0, -0.3 * p.arm_amplitude * (1 - np.sin(w)))
    rot("spine03", 2, p.twist * np.sin(w))
    rot("spine05", 0, -0.05 * p.speed)  # lean into the walk

    heading = p.turn_rate * t
    pose[:, 0, 2] = heading
    forward = np.stack([np.sin(heading), -np.cos(heading), np.zeros_like(t)], axis=1)
    step = forward * p.speed / fps
    translation = np.cumsum(step, axis=0) - step[0]
    translation[:, 2] = 0.015 * np.sin(2 * w) * min(p.speed, 2.0)
    return pose, translation


def mirror_joint_order(joint_names: list[str]) -> list[int]:
    """For every joint, the index of its left-right counterpart (``.L`` <-> ``.R``; itself
    for the joints on the midline)."""
    index = {name: i for i, name in enumerate(joint_names)}
    swap = {".L": ".R", ".R": ".L"}
    return [index.get(n[:-2] + swap[n[-2:]], i) if n[-2:] in swap else i
            for i, n in enumerate(joint_names)]


def mirror(
    joint_names: list[str], pose: FloatArray, translation: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The left-right mirror of a motion: the same motion reflected about the sagittal plane.

    Anny's rest pose is symmetric about ``x = 0`` (the actor's left is +X) and its pose
    parameters are rotations relative to that rest, so the reflection ``M = diag(-1, 1, 1)``
    turns a joint's rotation ``R`` into ``M R M`` (rotation vector ``(x, y, z) -> (x, -y,
    -z)``), moved to the counterpart joint, and the root path ``(x, y, z)`` into ``(-x, y,
    z)``. Mirroring twice gives the motion back.

    Parameters
    ----------
    joint_names : list of str
        The body's joints (Anny's ``.L`` / ``.R`` labels).
    pose : (T, J, 3) float
        Rotation vectors.
    translation : (T, 3) float

    Returns
    -------
    pose : (T, J, 3) float64
    translation : (T, 3) float64
    """
    p = np.asarray(pose, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(joint_names), 3) or t.shape != (len(p), 3):
        raise ValidationError("pose must be (frames, joints, 3) and translation (frames, 3)",
                              field="pose", value=(tuple(p.shape), tuple(t.shape)))
    flip = np.array([1.0, -1.0, -1.0])
    return p[:, mirror_joint_order(joint_names)] * flip, t * np.array([-1.0, 1.0, 1.0])


# BVH import lives in its own module; re-exported here because the service reads motions
# through ``clothlayer.motion``. Importing it does not import torch.
from clothlayer.bvh import Motion, motion_from_arrays, read_bvh, resample_motion  # noqa: E402

__all__ = ["Motion", "WalkParameters", "mirror", "mirror_joint_order", "motion_from_arrays",
           "read_bvh", "resample_motion", "walk"]
