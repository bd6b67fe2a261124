"""Semantic parameters γ per frame (paper §3.3, §4): body motion plus per-sequence parameters.

Body motion is parameterised, as in the paper, by global speed, joint angles and joint angular
speeds. Two additions keep the regression honest about what drives cloth: the root velocity and
the direction of gravity expressed in the root's frame (the offset layer is unposed, so a skirt
that trails behind a walker or hangs from a bent torso sees those only through its inputs).

Per-sequence parameters (material vectors, fit ratios) are appended to every frame of their
sequence; a long material vector can be reduced by PCA first (the paper reduces 39 to 4).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from clothlayer.errors import ValidationError
from clothlayer.typed import FloatArray

#: A joint whose rotation varies less than this (radians, std over all training frames) carries
#: no information and is left out of γ.
MOVING_JOINT_STD_RAD = 1e-3


def select_moving_joints(
    poses: Sequence[FloatArray], joint_names: Sequence[str], min_std: float = MOVING_JOINT_STD_RAD
) -> list[str]:
    """Names of the joints that move in the training poses (root excluded: handled apart).

    Parameters
    ----------
    poses : sequence of (T_i, J, 3) float
    joint_names : sequence of str, length J
    """
    stacked = np.concatenate([np.asarray(p) for p in poses], axis=0)
    moving = stacked.std(axis=0).max(axis=-1) > min_std
    moving[0] = False
    return [name for name, keep in zip(joint_names, moving, strict=True) if keep]


def _angular_velocity(rotvecs: FloatArray, fps: float) -> FloatArray:
    """Local angular velocity by central differences, (T, K, 3) rotvecs -> (T, K, 3) rad/s."""
    t, k, _ = rotvecs.shape
    if t < 2:
        return np.zeros_like(rotvecs)
    rot = Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_matrix().reshape(t, k, 3, 3)
    nxt = np.concatenate([rot[1:], rot[-1:]], axis=0)
    prv = np.concatenate([rot[:1], rot[:-1]], axis=0)
    span = np.full(t, 2.0)
    span[0] = span[-1] = 1.0
    rel = np.einsum("tkji,tkjl->tkil", prv, nxt)  # prvᵀ nxt, in the joint's frame
    omega = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(t, k, 3)
    return omega * (fps / span)[:, None, None]


@dataclass(frozen=True)
class MotionFeatures:
    """Which motion features make up γ, fixed at training time.

    Attributes
    ----------
    joint_names : tuple of str
        Joints whose local angles and angular velocities are inputs.
    all_joint_names : tuple of str
        The body model's joint order (to find them in a pose array).
    smoothing : int
        Window, in frames, of a centred moving average over every feature column (1: off).
        A body estimated from captures jitters from frame to frame more than the clothing
        (crane: 11 mm against 9 mm mean second difference), and finite-difference velocities
        amplify it; the same filter runs at training and at synthesis.
    """

    joint_names: tuple[str, ...]
    all_joint_names: tuple[str, ...]
    smoothing: int = 1

    @property
    def names(self) -> list[str]:
        """Feature names, in column order."""
        out = ["speed", "velocity.x", "velocity.y", "velocity.z", "up.x", "up.y", "up.z"]
        for kind in ("angle", "angular_velocity"):
            for joint in self.joint_names:
                out.extend(f"{joint}.{kind}.{axis}" for axis in "xyz")
        return out

    def compute(self, pose: FloatArray, translation: FloatArray, fps: float) -> FloatArray:
        """Motion features of every frame.

        Parameters
        ----------
        pose : (T, J, 3) float
            Local rotation vectors, root first.
        translation : (T, 3) float
        fps : float

        Returns
        -------
        (T, F) float64
            Columns as in :attr:`names`.
        """
        pose = np.asarray(pose, dtype=np.float64)
        translation = np.asarray(translation, dtype=np.float64)
        if pose.ndim != 3 or pose.shape[1] != len(self.all_joint_names):
            raise ValidationError(
                f"pose must have shape (frames, {len(self.all_joint_names)}, 3)", field="pose",
                value=tuple(pose.shape),
            )
        t = pose.shape[0]
        velocity = (np.gradient(translation, axis=0) * fps if t > 1
                    else np.zeros_like(translation))
        root = Rotation.from_rotvec(pose[:, 0]).as_matrix()  # (T, 3, 3)
        local_velocity = np.einsum("tji,tj->ti", root, velocity)
        up = root[:, 2, :]  # Rᵀ ẑ: world up in the root's frame
        index = [self.all_joint_names.index(j) for j in self.joint_names]
        angles = pose[:, index]
        omega = _angular_velocity(angles, fps)
        out = np.concatenate(
            [np.linalg.norm(velocity, axis=1, keepdims=True), local_velocity, up,
             angles.reshape(t, -1), omega.reshape(t, -1)],
            axis=1,
        )
        return moving_average(out, self.smoothing) if self.smoothing > 1 else out


def moving_average(values: FloatArray, window: int) -> FloatArray:
    """Centred moving average over the first axis; near the ends the window shrinks and stays
    centred (the first and last frames are kept as they are).

    An end frame averaged with its neighbours on one side only lags the motion: the last
    frame of a body turning or stepping moves back toward the frames before it (the body's
    low-pass then pushed the last frame of a tracked shirt 4 % out of the clothing).

    Parameters
    ----------
    values : (T, ...) float
    window : int
        Frames (an even window is centred one frame late).

    Returns
    -------
    (T, ...) float64
    """
    v = np.asarray(values, dtype=np.float64)
    csum = np.concatenate([np.zeros((1, *v.shape[1:])), np.cumsum(v, axis=0)])
    half = window // 2
    idx = np.arange(len(v))
    reach = np.minimum(np.minimum(idx, len(v) - 1 - idx), half)
    lo = idx - reach
    # a full even window ends one frame early (centred one frame late); shrunk ones are odd
    hi = idx + reach + 1 - ((window % 2 == 0) & (reach == half))
    shape = (-1,) + (1,) * (v.ndim - 1)
    return np.asarray((csum[hi] - csum[lo]) / (hi - lo).reshape(shape))


def flatten_parameters(
    parameters: Mapping[str, float | list[float]], names: Sequence[str]
) -> FloatArray:
    """Flatten per-sequence parameters in a fixed name order into one vector.

    Parameters
    ----------
    parameters : mapping of str to float or list of float
    names : sequence of str
        The order (and the complete set) expected.

    Returns
    -------
    (P,) float64
    """
    missing = [n for n in names if n not in parameters]
    if missing:
        raise ValidationError("a semantic parameter is missing", field=f"parameters.{missing[0]}")
    unknown = sorted(set(parameters) - set(names))
    if unknown:
        raise ValidationError(f"unknown semantic parameter; this model knows {list(names)}",
                              field=f"parameters.{unknown[0]}", value=unknown[0])
    parts = [np.atleast_1d(np.asarray(parameters[n], dtype=np.float64)) for n in names]
    return np.concatenate(parts) if parts else np.zeros(0)


def parameter_columns(
    parameters: Mapping[str, float | list[float]], names: Sequence[str]
) -> list[str]:
    """Column names of :func:`flatten_parameters` (``material[2]`` for vector entries)."""
    out: list[str] = []
    for n in names:
        value = np.asarray(parameters[n])
        out.extend([n] if value.ndim == 0 else [f"{n}[{i}]" for i in range(value.size)])
    return out
