"""Generated training data with known ground truth, for tests, the demo and benchmarks.

A garment bound to an Anny body (:mod:`clothlayer.garments`) is posed by procedural motion
(:mod:`clothlayer.motion`). On top of rigid skinning it deforms with the motion, in the rest
frame, so the regression has something to learn:

- the free part of a skirt trails behind the body's velocity and swings with the torso twist;
- it flares out as the thighs open (the hem widens with the angle between the legs);
- every garment gets shallow wrinkles whose amplitude follows the spine's bend.

The deformation is a smooth function of the current frame's motion, so a perfect learner could
reproduce it exactly; the learned model never sees this formula, only the meshes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from clothlayer.body.anny_model import AnnyBody, load_body_model
from clothlayer.body.skinning import skin
from clothlayer.errors import ValidationError
from clothlayer.features import MotionFeatures
from clothlayer.garments import GarmentBinding, procedural_shirt, procedural_skirt
from clothlayer.motion import WalkParameters, walk
from clothlayer.sequence import BodySequence, Dataset, MeshSequence, Sequence
from clothlayer.typed import FloatArray

GARMENTS = ("skirt", "shirt")

#: Trailing of a free hem behind the body velocity, metres per (m/s).
TRAIL_PER_SPEED = 0.04
#: Outward flare of a free hem per radian between the thighs.
FLARE_PER_RAD = 0.05
#: Swing of a free hem per rad/s of torso twist velocity, metres.
SWING_PER_TWIST = 0.03
#: Wrinkle amplitude per radian of spine bend, metres.
WRINKLE_PER_RAD = 0.02


def make_garment(body: AnnyBody, garment: str, shape: Mapping[str, float] | None = None,
                 resolution: tuple[int, int] | None = None) -> GarmentBinding:
    """A procedural garment built on (and bound to) a body shape.

    Parameters
    ----------
    body : AnnyBody
    garment : {"skirt", "shirt"}
    shape : mapping, optional
        The shape it is built on (neutral if omitted).
    resolution : (int, int), optional
        Skirt rings and vertices per ring (default 16 x 48); ``(100, 100)`` gives the
        10k-vertex garment of the benchmarks. The shirt follows the body's resolution.
    """
    rest = body.rest_vertices(shape or {})
    if garment == "skirt":
        rings, around = resolution or (16, 48)
        return procedural_skirt(rest, body.faces, body.joint_names, body.skinning_weights,
                                n_rings=rings, n_around=around)
    if garment == "shirt":
        return procedural_shirt(rest, body.faces)
    raise ValidationError(f"unknown garment; expected one of {GARMENTS}", field="garment",
                          value=garment)


def garment_dynamics(binding: GarmentBinding, rest: FloatArray, joint_names: list[str],
                     pose: FloatArray, translation: FloatArray, fps: float) -> FloatArray:
    """Rest-frame deformation of a garment for every frame (see the module docstring).

    Parameters
    ----------
    binding : GarmentBinding
    rest : (n, 3) float
        The garment in the standard pose.
    joint_names : list of str
    pose : (T, J, 3) float
    translation : (T, 3) float
    fps : float

    Returns
    -------
    (T, n, 3) float64
    """
    watched = tuple(j for j in ("upperleg01.L", "upperleg01.R", "spine03", "spine05")
                    if j in joint_names)
    feats = MotionFeatures(watched, tuple(joint_names))
    f = feats.compute(pose, translation, fps)
    names = feats.names
    col = {n: i for i, n in enumerate(names)}
    velocity = f[:, [col["velocity.x"], col["velocity.y"], col["velocity.z"]]]
    hip_l = f[:, col["upperleg01.L.angle.x"]] if "upperleg01.L" in watched else 0.0
    hip_r = f[:, col["upperleg01.R.angle.x"]] if "upperleg01.R" in watched else 0.0
    twist_rate = f[:, col["spine03.angular_velocity.z"]] if "spine03" in watched else 0.0
    bend = f[:, col["spine05.angle.x"]] if "spine05" in watched else 0.0
    hang = binding.hang[None, :, None] ** 1.5
    centre = rest.mean(axis=0)
    radial = rest - centre
    radial[:, 2] = 0.0
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
    tangent = np.stack([-radial[:, 1], radial[:, 0], np.zeros(len(rest))], axis=1)
    opening = np.abs(np.asarray(hip_l) - np.asarray(hip_r)).reshape(-1, 1, 1)
    out = -TRAIL_PER_SPEED * hang * velocity[:, None, :]
    out = out + FLARE_PER_RAD * hang * opening * radial[None]
    out = out + SWING_PER_TWIST * hang * np.asarray(twist_rate).reshape(-1, 1, 1) * tangent[None]
    wrinkle = np.sin(rest[:, 2] * 60.0 + rest[:, 0] * 20.0)[None, :, None] * radial[None]
    out = out + WRINKLE_PER_RAD * np.asarray(bend).reshape(-1, 1, 1) * wrinkle * (1 - 0.5 * hang)
    return out


@dataclass(frozen=True)
class GeneratedSequence:
    """A generated sequence and the truth behind it."""

    sequence: Sequence
    binding: GarmentBinding
    motion: WalkParameters


def generate_sequence(
    body: AnnyBody, binding: GarmentBinding, *, name: str, n_frames: int, fps: float = 30.0,
    motion: WalkParameters | None = None, shape: Mapping[str, float] | None = None,
    parameters: Mapping[str, float | list[float]] | None = None, dynamic: bool = True,
    garment_body: AnnyBody | None = None,
) -> GeneratedSequence:
    """Pose a bound garment on a body under a walk; ground truth by construction.

    Parameters
    ----------
    body : AnnyBody
    binding : GarmentBinding
        The garment, evaluated on ``shape`` (so a garment built on shape A and evaluated on
        shape B is "bound directly to B").
    name : str
    n_frames : int
    fps : float
    motion : WalkParameters, optional
    shape : mapping, optional
    parameters : mapping, optional
        Per-sequence semantic parameters to record.
    dynamic : bool
        Add the motion-dependent deformation; False gives plain skinning of the binding.
    garment_body : AnnyBody, optional
        The body topology the binding refers to, when it differs from the recorded body
        (MakeHuman garments bind to ``anny-full``; both share Anny's skeleton).
    """
    shape = dict(shape or {})
    motion = motion or WalkParameters()
    gbody = garment_body or body
    pose, translation = walk(body.joint_names, n_frames, fps, motion)
    garment_rest = binding.rest_vertices(gbody.rest_vertices(shape))
    transforms = gbody.joint_transforms(shape, pose, translation)
    deformed = np.broadcast_to(garment_rest, (n_frames,) + garment_rest.shape)
    if dynamic:
        deformed = deformed + garment_dynamics(binding, garment_rest, body.joint_names, pose,
                                               translation, fps)
    clothing = skin(binding.skinning_weights(gbody.skinning_weights), transforms, deformed)
    seq = Sequence(
        name=name,
        clothing=MeshSequence(clothing, binding.faces, fps=fps, uvs=binding.uvs,
                              face_uvs=binding.face_uvs, source=name),
        body=BodySequence(shape=shape, pose=pose, translation=translation, model=body.name,
                          source=name),
        parameters=dict(parameters or {}),
    )
    return GeneratedSequence(seq, binding, motion)


def training_motions(n: int, seed: int = 0) -> list[WalkParameters]:
    """``n`` walks that differ in speed, cadence and style (seeded)."""
    rng = np.random.default_rng(seed)
    return [
        WalkParameters(
            speed=float(rng.uniform(0.5, 1.6)), cadence=float(rng.uniform(0.7, 1.1)),
            hip_amplitude=float(rng.uniform(0.3, 0.55)),
            knee_amplitude=float(rng.uniform(0.4, 0.8)),
            arm_amplitude=float(rng.uniform(0.2, 0.45)), twist=float(rng.uniform(0.04, 0.12)),
            turn_rate=float(rng.uniform(-0.3, 0.3)), phase=float(rng.uniform(0, 2 * np.pi)),
        )
        for _ in range(n)
    ]


def generate_dataset(
    n_sequences: int = 2, n_frames: int = 40, topology: str = "notoes_collapse10pc",
    garment: str = "skirt", seed: int = 0, *, fps: float = 30.0,
    shape: Mapping[str, float] | None = None, dynamic: bool = True,
    resolution: tuple[int, int] | None = None,
) -> Dataset:
    """A small dataset: one garment on one Anny body under ``n_sequences`` different walks.

    Parameters
    ----------
    n_sequences, n_frames : int
    topology : str
        Anny topology of the body.
    garment : {"skirt", "shirt"}
    seed : int
    fps : float
    shape : mapping, optional
        Body shape (neutral by default).
    dynamic : bool
        Motion-dependent deformation on top of skinning.
    resolution : (int, int), optional
        Skirt resolution, see :func:`make_garment`.
    """
    body = load_body_model(f"anny:{topology}")
    binding = make_garment(body, garment, shape, resolution)
    sequences = tuple(
        generate_sequence(body, binding, name=f"walk_{i:02d}", n_frames=n_frames, fps=fps,
                          motion=m, shape=shape, dynamic=dynamic).sequence
        for i, m in enumerate(training_motions(n_sequences, seed))
    )
    return Dataset(sequences, name=f"generated-{garment}-{topology}")
