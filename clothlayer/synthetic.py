"""Generated training data with known ground truth, for tests, the demo and benchmarks.

A garment bound to an Anny body (:mod:`clothlayer.garments`) is posed by procedural motion
(:mod:`clothlayer.motion`) or by a given one (pose and translation arrays, for example a BVH clip
retargeted by :func:`clothlayer.bvh.read_bvh`). On top of rigid skinning it deforms with the
motion, in the rest frame, so the regression has something to learn:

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


def _explicit_motion(body: AnnyBody, motion: WalkParameters | None, pose: FloatArray | None,
                    translation: FloatArray | None, n_frames: int | None,
                    ) -> tuple[FloatArray, FloatArray]:
    """Validated ``pose (T, J, 3)`` and ``translation (T, 3)`` of an explicit motion."""
    if motion is not None:
        raise ValidationError("give either motion= (a walk) or pose=/translation=, not both",
                              field="motion")
    if pose is None or translation is None:
        raise ValidationError("pose= and translation= go together",
                              field="pose" if pose is None else "translation")
    p = np.asarray(pose, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (body.n_joints, 3) or p.shape[0] == 0:
        raise ValidationError(f"pose must have shape (frames, {body.n_joints}, 3)",
                              field="pose", value=tuple(p.shape))
    if t.shape != (p.shape[0], 3):
        raise ValidationError(f"translation must have shape ({p.shape[0]}, 3)",
                              field="translation", value=tuple(t.shape))
    if n_frames is not None and n_frames != p.shape[0]:
        raise ValidationError(f"n_frames {n_frames} differs from the pose's {p.shape[0]} frames",
                              field="n_frames", value=n_frames)
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        raise ValidationError("pose and translation must be finite", field="pose")
    return p, t


@dataclass(frozen=True)
class GeneratedSequence:
    """A generated sequence and the truth behind it.

    Attributes
    ----------
    sequence : Sequence
    binding : GarmentBinding
    motion : WalkParameters or None
        The procedural walk, or None when the motion was given as pose arrays.
    """

    sequence: Sequence
    binding: GarmentBinding
    motion: WalkParameters | None


def generate_sequence(
    body: AnnyBody, binding: GarmentBinding, *, name: str, n_frames: int | None = None,
    fps: float = 30.0, motion: WalkParameters | None = None,
    shape: Mapping[str, float] | None = None,
    parameters: Mapping[str, float | list[float]] | None = None, dynamic: bool = True,
    garment_body: AnnyBody | None = None, pose: FloatArray | None = None,
    translation: FloatArray | None = None,
) -> GeneratedSequence:
    """Pose a bound garment on a body under a walk or a given motion; truth by construction.

    Parameters
    ----------
    body : AnnyBody
    binding : GarmentBinding
        The garment, evaluated on ``shape`` (so a garment built on shape A and evaluated on
        shape B is "bound directly to B").
    name : str
    n_frames : int, optional
        Frames of the walk (required with a walk); with ``pose`` it must equal ``len(pose)``
        when given.
    fps : float
        Frame rate (also of a given ``pose``: the dynamics use velocities).
    motion : WalkParameters, optional
        The procedural walk (default ``WalkParameters()``); exclusive with ``pose``.
    shape : mapping, optional
    parameters : mapping, optional
        Per-sequence semantic parameters to record.
    dynamic : bool
        Add the motion-dependent deformation; False gives plain skinning of the binding.
    garment_body : AnnyBody, optional
        The body topology the binding refers to, when it differs from the recorded body
        (MakeHuman garments bind to ``anny-full``; both share Anny's skeleton).
    pose : (T, J, 3) float, optional
        An explicit motion (for example :func:`clothlayer.bvh.read_bvh`'s ``Motion.pose``):
        rotation vectors in the body's joint order. Exclusive with ``motion``; needs
        ``translation``.
    translation : (T, 3) float, optional
        Root translation of the explicit motion, metres, Z-up.

    Raises
    ------
    ValidationError
        ``pose`` together with ``motion``, ``pose`` without ``translation`` (or the
        reverse), wrong shapes, or a walk without ``n_frames``.
    """
    shape = dict(shape or {})
    gbody = garment_body or body
    walk_motion: WalkParameters | None = None
    if pose is None and translation is None:
        if n_frames is None:
            raise ValidationError("n_frames is required for a walk", field="n_frames")
        walk_motion = motion or WalkParameters()
        pose, translation = walk(body.joint_names, n_frames, fps, walk_motion)
    else:
        pose, translation = _explicit_motion(body, motion, pose, translation, n_frames)
        n_frames = int(pose.shape[0])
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
    return GeneratedSequence(seq, binding, walk_motion)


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
