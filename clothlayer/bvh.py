"""Motion import: BVH files retargeted onto Anny, and per-frame pose arrays for its rig.

A BVH file is parsed into a skeleton (joint tree, offsets, channels) and a frame table, and the
world rotation of every joint is computed for all frames at once with
:class:`scipy.spatial.transform.Rotation` (the loop runs over the ~30 joints, never over frames).

Retargeting aligns rest poses bone by bone. Anny's ``local-ref`` parameterisation composes,
for a bone ``c`` of parent ``p``, ``G_c = G_p D_c``, where ``G_c`` is the bone's world rotation
away from its reference orientation and ``D_c`` is the pose parameter. For a BVH joint ``b``
mapped onto ``c``, with world rotation ``Q_b(t)`` (expressed in Anny's axes), we set
``G_c(t) = Q_b(t) A_c`` with ``A_c = R_b^T S_c``: ``R_b`` is the joint's world rotation in
the BVH rig's rest pose and ``S_c`` the smallest rotation carrying Anny's reference bone
direction onto the BVH rest bone direction (down a limb, from where the previous bone's
``S`` left it), so at the BVH rest pose Anny takes the BVH rest pose, and every bone
direction follows the capture. Torso bones (root, spine, neck, head) are aligned as whole
frames (``S_c = I``): both skeletons stand upright facing the same way, and Anny keeps its
natural spine curve. Unmapped bones carry no rotation of their own (``D_c = I``), then
``D_c = G_p^T G_c`` for every bone.

The BVH rest pose is built from the rig (:func:`_reference_pose`): its zero pose, stood
upright, with every limb bone more than 60 degrees from its T-pose direction laid onto it.
A CMU file's zero pose is its rest (``R_b = I``); Character Creator writes its bind pose as
channel values, so its zero pose points every bone along +Y, and the built rest matches the
T-pose its converter writes at frame 0 within 4.8 degrees of twist per bone.

The CMU clips (and MotionBuilder-style names such as Anny's ``cmu_mb`` rig, or Mixamo's after
its ``mixamorig:`` prefix) share one 31-joint tree; both naming schemes are recognised, and so
is Reallusion Character Creator's ``CC_Base_*`` rig (:data:`CC_TO_ANNY`: its twist, finger,
toe, face and breast bones drive nothing). Units and up axis are detected from the file
unless declared, and a rest pose prepended at frame 0 (a T-pose its joints jump away from)
is dropped.

The actor's rotations on Anny's proportions can put a hand inside Anny's hips or belly
(CMU 131_01 on the small body: 91 mm, the dance 005_02: 78 mm), which no garment can be
outside of: cloth caught on the hand is dragged into the body and stretched to 3x. The
retarget therefore ends with :func:`clear_arms`, the smallest extra shoulder rotation that
keeps each forearm and hand ``ARM_CLEARANCE_M`` outside the trunk and legs, eased in time and
exactly nothing where the arms already clear. It lives here, not in the simulation job,
because the error is the retarget's (the same rotations on the actor cleared) and every user of
a retargeted clip needs a body that does not pass through itself: the simulations, the
synthesis driven by a clip, and the known-truth bodies.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from clothlayer.constants import UNIT_SCALE
from clothlayer.errors import FormatError, ValidationError
from clothlayer.typed import FloatArray, IntArray

if TYPE_CHECKING:
    from clothlayer.body.anny_model import AnnyBody

#: BVH joint name (CMU ASF-derived or MotionBuilder/``cmu_mb`` style) -> Anny default-rig bone.
CMU_TO_ANNY: dict[str, str] = {
    "Hips": "root",
    "LeftHip": "upperleg01.L", "LeftUpLeg": "upperleg01.L",
    "LeftKnee": "lowerleg01.L", "LeftLeg": "lowerleg01.L",
    "LeftAnkle": "foot.L", "LeftFoot": "foot.L",
    "RightHip": "upperleg01.R", "RightUpLeg": "upperleg01.R",
    "RightKnee": "lowerleg01.R", "RightLeg": "lowerleg01.R",
    "RightAnkle": "foot.R", "RightFoot": "foot.R",
    "lowerback": "spine05", "LowerBack": "spine05",
    "Chest": "spine03", "Spine": "spine03",
    "Chest2": "spine01", "Spine1": "spine01",
    "lowerneck": "neck01", "Neck": "neck01",  # CMU "Neck" is cmu_mb "Neck1": see _CMU_SHIFT
    "Neck1": "neck02",
    "Head": "head",
    "LeftCollar": "clavicle.L", "LeftShoulder": "clavicle.L",
    "LeftArm": "upperarm01.L", "LeftElbow": "lowerarm01.L", "LeftForeArm": "lowerarm01.L",
    "LeftWrist": "wrist.L", "LeftHand": "wrist.L",
    "RightCollar": "clavicle.R", "RightShoulder": "clavicle.R",
    "RightArm": "upperarm01.R", "RightElbow": "lowerarm01.R", "RightForeArm": "lowerarm01.R",
    "RightWrist": "wrist.R", "RightHand": "wrist.R",
}

#: Reallusion Character Creator (``CC_Base_*``) joint -> Anny bone. The spine is matched by
#: height above the hips (Waist 7.7 cm, Spine01 11.7, Spine02 26.1 on the CC rig; Anny's
#: spine04 6.8, spine03 13.6, spine02 21.1). Twist, share, finger, toe, face, eye and breast
#: bones drive nothing: the elbow and knee are pure hinges relative to the limb bone (the
#: forearm's twist relative to the upper arm has a 0.0 deg spread over every clip of
#: ``cmu-cc``, the calf's relative to the thigh 0.2-0.4 deg), so the limb bone carries the whole
#: rotation; composing a twist bone into it would add 3-20 deg of false twist at the elbow.
CC_TO_ANNY: dict[str, str] = {
    "CC_Base_Hip": "root", "CC_Base_Waist": "spine04", "CC_Base_Spine01": "spine03",
    "CC_Base_Spine02": "spine02", "CC_Base_NeckTwist01": "neck01",
    "CC_Base_NeckTwist02": "neck02", "CC_Base_Head": "head",
    **{f"CC_Base_{s}_{cc}": f"{anny}.{s}" for s in "LR" for cc, anny in (
        ("Thigh", "upperleg01"), ("Calf", "lowerleg01"), ("Foot", "foot"),
        ("Clavicle", "clavicle"), ("Upperarm", "upperarm01"), ("Forearm", "lowerarm01"),
        ("Hand", "wrist"))},
}

#: In CMU (ASF-derived) files these names mean the next joint down the chain:
#: CMU ``Neck`` is cmu_mb ``Neck1``, CMU ``LeftShoulder`` is cmu_mb ``LeftArm``.
_CMU_SHIFT: dict[str, str] = {
    "Neck": "neck02", "LeftShoulder": "upperarm01.L", "RightShoulder": "upperarm01.R",
}

#: Anny bones whose rest alignment is the whole frame (A = I) rather than a bone direction.
_FRAME_ALIGNED = ("root", "spine05", "spine04", "spine03", "spine02", "spine01",
                  "neck01", "neck02", "neck03", "head")

#: The Anny joint whose head ends each aligned bone (its direction is head -> this head).
_ANNY_BONE_END: dict[str, str] = {
    "upperleg01.L": "lowerleg01.L", "lowerleg01.L": "foot.L", "foot.L": "toe3-1.L",
    "upperleg01.R": "lowerleg01.R", "lowerleg01.R": "foot.R", "foot.R": "toe3-1.R",
    "clavicle.L": "upperarm01.L", "upperarm01.L": "lowerarm01.L",
    "lowerarm01.L": "wrist.L", "wrist.L": "finger3-1.L",
    "clavicle.R": "upperarm01.R", "upperarm01.R": "lowerarm01.R",
    "lowerarm01.R": "wrist.R", "wrist.R": "finger3-1.R",
}

#: T-pose direction of each direction-aligned bone in Anny's axes (Z up, facing -Y, the
#: actor's left +X): the reference a rig is laid onto when its zero pose is no rest pose.
_TPOSE_DIRECTION: dict[str, tuple[float, float, float]] = {
    **{f"{b}.{s}": (0.0, 0.0, -1.0) for b in ("upperleg01", "lowerleg01") for s in "LR"},
    **{f"foot.{s}": (0.0, -1.0, 0.0) for s in "LR"},
    **{f"{b}.L": (1.0, 0.0, 0.0) for b in ("clavicle", "upperarm01", "lowerarm01", "wrist")},
    **{f"{b}.R": (-1.0, 0.0, 0.0) for b in ("clavicle", "upperarm01", "lowerarm01", "wrist")},
}
#: A bone of the zero pose within this angle of its T-pose direction is taken as it is (the
#: CMU rest pose, a T-pose, keeps its rest exactly); past it the bone is laid onto it.
_REST_KEEP_DEG = 60.0
#: Past this angle a bone is turned over about the facing axis, not by the (ill-defined)
#: smallest rotation: a rig whose bones all point up at zero (Character Creator) brings its
#: legs down that way, as its own T-pose does (thighs at 180 deg about the facing axis).
_REST_FLIP_DEG = 150.0

#: The previous direction-aligned bone down each limb.
_CHAIN_PARENT: dict[str, str] = {
    f"{b}.{s}": f"{p}.{s}" for s in "LR" for p, b in (
        ("upperleg01", "lowerleg01"), ("lowerleg01", "foot"), ("clavicle", "upperarm01"),
        ("upperarm01", "lowerarm01"), ("lowerarm01", "wrist"))}

#: Without these the motion cannot drive a walking body.
_REQUIRED_BONES = ("root", "upperleg01.L", "upperleg01.R", "lowerleg01.L", "lowerleg01.R")

#: Rotation carrying Y-up coordinates to Z-up, (x, y, z) -> (x, -z, y); det +1, no mirroring.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class BvhSkeleton:
    """The HIERARCHY block of a BVH file.

    Attributes
    ----------
    names : list of str
        Joint names in file order (End Sites excluded).
    parents : (J,) int64
        Parent index of every joint, -1 for the root.
    offsets : (J, 3) float64
        Offset of each joint from its parent, file units and axes.
    channels : list of list of str
        Channel names per joint, in file order (``Xposition``, ``Zrotation``...).
    end_offsets : (J, 3) float64
        Offset of a joint's End Site, zero where it has none.
    """

    names: list[str]
    parents: IntArray
    offsets: FloatArray
    channels: list[list[str]]
    end_offsets: FloatArray

    @property
    def n_channels(self) -> int:
        """Number of values per frame."""
        return sum(len(c) for c in self.channels)

    def children(self, j: int) -> list[int]:
        """Indices of joint ``j``'s children."""
        return [int(c) for c in np.flatnonzero(self.parents == j)]


@dataclass(frozen=True)
class BvhClip:
    """A parsed BVH file in its own units and axes.

    Attributes
    ----------
    skeleton : BvhSkeleton
    frames : (T, C) float64
        The MOTION table, one row per frame.
    frame_time : float
        Seconds per frame.
    source : str
    """

    skeleton: BvhSkeleton
    frames: FloatArray
    frame_time: float
    source: str = ""

    @property
    def fps(self) -> float:
        """Frames per second."""
        return 1.0 / self.frame_time

    def local_transforms(self) -> tuple[Rotation, FloatArray]:
        """Local rotations and translations of every joint for every frame.

        Returns
        -------
        rotations : Rotation of shape (J, T)
            Flattened joint-major: entry ``j * T + t``.
        translations : (J, T, 3) float64
            The joint's offset, or its position channels where it has them.
        """
        sk = self.skeleton
        n_t = self.frames.shape[0]
        rots = []
        trans = np.broadcast_to(sk.offsets[:, None, :], (len(sk.names), n_t, 3)).copy()
        col = 0
        for j, chans in enumerate(sk.channels):
            seq = ""
            cols: list[int] = []
            for c in chans:
                kind = c[1:]
                if kind == "position":
                    trans[j, :, _AXIS[c[0]]] = self.frames[:, col]
                else:
                    seq += c[0]
                    cols.append(col)
                col += 1
            if seq:
                # BVH composes its rotation channels in file order about the moving axes:
                # R = R_1 R_2 R_3, an intrinsic sequence (scipy's upper-case letters).
                rots.append(Rotation.from_euler(seq, self.frames[:, cols], degrees=True))
            else:
                rots.append(Rotation.identity(n_t))
        return Rotation.concatenate(rots), trans

    def world_transforms(self) -> tuple[FloatArray, FloatArray]:
        """World rotation matrices and positions of every joint, all frames at once.

        Returns
        -------
        rotations : (T, J, 3, 3) float64
        positions : (T, J, 3) float64
            File units and axes.
        """
        sk = self.skeleton
        n_t, n_j = self.frames.shape[0], len(sk.names)
        local_rot, local_t = self.local_transforms()
        local = local_rot.as_matrix().reshape(n_j, n_t, 3, 3)
        world = np.empty((n_j, n_t, 3, 3))
        pos = np.empty((n_j, n_t, 3))
        for j in range(n_j):  # parents come first in a BVH file; vectorised over frames
            p = sk.parents[j]
            if p < 0:
                world[j] = local[j]
                pos[j] = local_t[j]
            else:
                world[j] = world[p] @ local[j]
                pos[j] = pos[p] + np.einsum("tab,tb->ta", world[p], local_t[j])
        return world.transpose(1, 0, 2, 3), pos.transpose(1, 0, 2)


def _read_text(path_or_bytes: str | Path | bytes) -> tuple[str, str]:
    if isinstance(path_or_bytes, bytes | bytearray):
        data, source = bytes(path_or_bytes), "<bytes>"
    else:
        source = str(path_or_bytes)
        try:
            data = Path(path_or_bytes).read_bytes()
        except OSError as exc:
            raise FormatError(f"cannot read BVH file: {exc}", file=source) from exc
    try:
        return data.decode("utf-8"), source
    except UnicodeDecodeError:
        return data.decode("latin-1"), source


def _floats(tokens: list[str], line_no: int, source: str, what: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise FormatError(f"line {line_no}: {what} holds a non-number", file=source,
                          field=what, value=" ".join(tokens)) from None
    if not np.isfinite(values).all():
        raise FormatError(f"line {line_no}: {what} is not finite", file=source, field=what,
                          value=" ".join(tokens))
    return values


def parse_bvh(path_or_bytes: str | Path | bytes) -> BvhClip:
    """Parse a BVH file (any channel order, position channels on any joint).

    Parameters
    ----------
    path_or_bytes : str, Path or bytes

    Returns
    -------
    BvhClip

    Raises
    ------
    FormatError
        For a malformed hierarchy or motion block, naming the line and field.
    """
    text, source = _read_text(path_or_bytes)
    lines = text.splitlines()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_offsets: list[list[float]] = []
    stack: list[int] = []  # joint indices; -2 marks an End Site
    pending: str | None = None
    i = 0
    if not lines or lines[0].strip().upper() != "HIERARCHY":
        raise FormatError("line 1: a BVH file starts with HIERARCHY", file=source,
                          field="HIERARCHY", value=lines[0][:40] if lines else "")
    i = 1
    while i < len(lines):
        line_no = i + 1
        tok = lines[i].split()
        i += 1
        if not tok:
            continue
        key = tok[0].upper()
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                raise FormatError(f"line {line_no}: {tok[0]} without a name", file=source,
                                  field=tok[0])
            if key == "ROOT" and names:
                raise FormatError(f"line {line_no}: only one ROOT is supported", file=source,
                                  field="ROOT", value=tok[1])
            if key == "JOINT" and not stack:
                raise FormatError(f"line {line_no}: JOINT outside the ROOT", file=source,
                                  field="JOINT", value=tok[1])
            pending = " ".join(tok[1:])
        elif key == "END":
            pending = "<end>"
        elif key == "{":
            if pending is None:
                raise FormatError(f"line {line_no}: '{{' without a joint", file=source,
                                  field="{")
            if pending == "<end>":
                stack.append(-2)
            else:
                parent = next((s for s in reversed(stack) if s >= 0), -1)
                if pending in names:
                    raise FormatError(f"line {line_no}: joint name used twice", file=source,
                                      field="JOINT", value=pending)
                names.append(pending)
                parents.append(parent)
                offsets.append([0.0, 0.0, 0.0])
                channels.append([])
                end_offsets.append([0.0, 0.0, 0.0])
                stack.append(len(names) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise FormatError(f"line {line_no}: unbalanced '}}'", file=source, field="}")
            stack.pop()
        elif key == "OFFSET":
            if not stack or len(tok) != 4:
                raise FormatError(f"line {line_no}: OFFSET needs 3 numbers inside a joint",
                                  file=source, field="OFFSET", value=lines[i - 1].strip())
            values = _floats(tok[1:], line_no, source, "OFFSET")
            if stack[-1] == -2:
                owner = next((s for s in reversed(stack) if s >= 0), -1)
                if owner >= 0:
                    end_offsets[owner] = values
            else:
                offsets[stack[-1]] = values
        elif key == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise FormatError(f"line {line_no}: CHANNELS outside a joint", file=source,
                                  field="CHANNELS")
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise FormatError(f"line {line_no}: CHANNELS needs a count", file=source,
                                  field="CHANNELS", value=lines[i - 1].strip()) from None
            chans = tok[2:]
            if len(chans) != n:
                raise FormatError(f"line {line_no}: CHANNELS says {n} but lists {len(chans)}",
                                  file=source, field="CHANNELS", value=lines[i - 1].strip())
            for c in chans:
                if not re.fullmatch(r"[XYZ](position|rotation)", c, flags=re.IGNORECASE):
                    raise FormatError(f"line {line_no}: unknown channel", file=source,
                                      field="CHANNELS", value=c)
            channels[stack[-1]] = [c[0].upper() + c[1:].lower() for c in chans]
        elif key == "MOTION":
            break
        else:
            raise FormatError(f"line {line_no}: unexpected keyword in HIERARCHY", file=source,
                              field="HIERARCHY", value=tok[0])
    else:
        raise FormatError("the file has no MOTION block", file=source, field="MOTION")
    if stack:
        raise FormatError("the HIERARCHY is not closed (missing '}')", file=source,
                          field="HIERARCHY")
    if not names:
        raise FormatError("the HIERARCHY has no ROOT", file=source, field="ROOT")
    skeleton = BvhSkeleton(names, np.asarray(parents, dtype=np.int64),
                           np.asarray(offsets, dtype=np.float64), channels,
                           np.asarray(end_offsets, dtype=np.float64))

    def header(prefix: str) -> tuple[int, str]:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or not lines[i].strip().lower().startswith(prefix.lower()):
            raise FormatError(f"line {i + 1}: expected '{prefix}'", file=source, field=prefix,
                              value=lines[i].strip()[:40] if i < len(lines) else "<eof>")
        i += 1
        return i, lines[i - 1].split(":", 1)[1].strip()

    line_no, value = header("Frames:")
    try:
        n_frames = int(value)
    except ValueError:
        raise FormatError(f"line {line_no}: Frames is not an integer", file=source,
                          field="Frames", value=value) from None
    line_no, value = header("Frame Time:")
    try:
        frame_time = float(value)
    except ValueError:
        frame_time = float("nan")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise FormatError(f"line {line_no}: Frame Time must be a positive number",
                          file=source, field="Frame Time", value=value)
    first_row = i
    n_ch = skeleton.n_channels
    numbered = [(k + 1, ln.split()) for k, ln in enumerate(lines[first_row:], start=first_row)]
    numbered = [(k, row) for k, row in numbered if row]
    lengths = np.fromiter((len(row) for _, row in numbered), dtype=np.int64, count=len(numbered))
    wrong = np.flatnonzero(lengths != n_ch)
    if wrong.size:
        k = int(wrong[0])
        raise FormatError(
            f"line {numbered[k][0]}: a frame has {lengths[k]} values but the hierarchy "
            f"declares {n_ch} channels", file=source, frame=k, field="MOTION",
            value=int(lengths[k]))
    if len(numbered) != n_frames or n_frames == 0:
        raise FormatError(f"Frames says {n_frames} but the file holds {len(numbered)} rows",
                          file=source, field="Frames", value=n_frames)
    try:
        table = np.array([row for _, row in numbered], dtype=np.float64).reshape(n_frames, n_ch)
    except ValueError:
        for k, (line_no, row) in enumerate(numbered):  # error path only: find the bad row
            try:
                [float(x) for x in row]
            except ValueError:
                raise FormatError(f"line {line_no}: a frame holds a non-number", file=source,
                                  frame=k, field="MOTION") from None
        raise
    if not np.isfinite(table).all():
        row, colm = np.argwhere(~np.isfinite(table))[0]
        raise FormatError(f"line {numbered[int(row)][0]}: value is not finite",
                          file=source, frame=int(row), field=_channel_name(skeleton, int(colm)))
    return BvhClip(skeleton, table, frame_time, source)


def _channel_name(skeleton: BvhSkeleton, column: int) -> str:
    col = 0
    for name, chans in zip(skeleton.names, skeleton.channels, strict=True):
        if column < col + len(chans):
            return f"{name}.{chans[column - col]}"
        col += len(chans)
    return f"column {column}"


@dataclass(frozen=True)
class Motion:
    """A motion for an Anny body: one pose and root translation per frame.

    Attributes
    ----------
    pose : (T, J, 3) float64
        Local rotations (rotation vectors, Anny ``local-ref``) for the body's J joints.
    translation : (T, 3) float64
        Root translation, metres, Z-up.
    fps : float
    joint_map : dict of str to str
        Source joint -> Anny bone actually used (empty for pose arrays).
    body_model : str
        The body the pose was made for (``"anny:<topology>"``).
    source : str
    source_units, source_up_axis : str
        The BVH file's units and up axis, declared or detected (empty for pose arrays).
    dropped_frames : int
        Leading frames of the file left out (a prepended rest pose), 0 or 1.
    """

    pose: FloatArray
    translation: FloatArray
    fps: float
    joint_map: dict[str, str] = field(default_factory=dict)
    body_model: str = "anny:anny"
    source: str = ""
    source_units: str = ""
    source_up_axis: str = ""
    dropped_frames: int = 0

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.pose.shape[0])


def motion_from_arrays(
    pose: FloatArray, translation: FloatArray, *, fps: float = 30.0,
    body: AnnyBody | None = None, source: str = "",
) -> Motion:
    """Wrap per-frame pose arrays for the rig as a :class:`Motion`, validated.

    Parameters
    ----------
    pose : (T, J, 3) float
        Rotation vectors in the body's joint order.
    translation : (T, 3) float
        Root translation, metres, Z-up.
    fps : float
    body : AnnyBody, optional
        Only its joint count is checked; default ``anny:anny`` (104 joints).

    Raises
    ------
    ValidationError
        For wrong shapes, non-finite values or a non-positive frame rate.
    """
    n_joints = body.n_joints if body is not None else 104
    p = np.asarray(pose, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    src = source or None
    if p.ndim != 3 or p.shape[1:] != (n_joints, 3) or p.shape[0] == 0:
        raise ValidationError(f"pose must have shape (frames, {n_joints}, 3)", file=src,
                              field="pose", value=tuple(p.shape))
    if t.shape != (p.shape[0], 3):
        raise ValidationError(f"translation must have shape ({p.shape[0]}, 3)", file=src,
                              field="translation", value=tuple(t.shape))
    for name, arr in (("pose", p), ("translation", t)):
        if not np.isfinite(arr).all():
            frame = int(np.argwhere(~np.isfinite(arr.reshape(len(arr), -1)))[0, 0])
            raise ValidationError("value is not finite", file=src, frame=frame, field=name)
    if not (np.isfinite(fps) and fps > 0):
        raise ValidationError("fps must be positive", file=src, field="fps", value=fps)
    name = body.name if body is not None else "anny:anny"
    return Motion(p, t, float(fps), {}, name, source)


def _source_rate(fps: float) -> float:
    """A BVH frame rate as the data means it: frame times are written to a few decimals
    (0.008333 s is 120.005 fps), so a rate within 1e-4 of an integer is that integer and
    120 -> 30 fps keeps every 4th frame."""
    src = float(round(fps))
    return fps if src == 0 or abs(fps - src) > 1e-4 * fps else src


def resampled_length(n_frames: int, source_fps: float, fps: float) -> int:
    """Frames :func:`resample_motion` gives for ``n_frames`` at ``source_fps`` resampled to
    ``fps``: ``floor((n_frames - 1) * fps / source_fps) + 1`` (the source's duration from
    its first frame); ``n_frames`` when the rates agree or there is a single frame."""
    if abs(fps - source_fps) < 1e-9 * source_fps or n_frames < 2:
        return n_frames
    return int(np.floor((n_frames - 1) * fps / _source_rate(source_fps) + 1e-6)) + 1


def resample_motion(motion: Motion, fps: float) -> Motion:
    """The same motion sampled at another frame rate (mocap at 120 fps -> a model's 30).

    Rotations are interpolated on the rotation group (slerp between the two neighbouring
    source frames, joint by joint) and the root translation linearly; the output covers the
    source's duration, from its first frame, at ``fps``. Vectorised over output frames and
    joints.

    Parameters
    ----------
    motion : Motion
        ``pose (T, J, 3)``, ``translation (T, 3)`` at ``motion.fps``.
    fps : float
        Target frame rate.

    Returns
    -------
    Motion
        ``pose (T', J, 3)``, ``translation (T', 3)`` with
        ``T' = floor((T - 1) * fps / motion.fps) + 1``; the motion itself when the rates agree.

    Raises
    ------
    ValidationError
        For a non-positive or non-finite ``fps``.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValidationError("fps must be positive", file=motion.source or None, field="fps",
                              value=fps)
    if abs(fps - motion.fps) < 1e-9 * motion.fps or motion.n_frames < 2:
        return replace(motion, fps=float(fps), joint_map=dict(motion.joint_map))
    n_t, n_j = motion.pose.shape[:2]
    src = _source_rate(motion.fps)
    n_out = resampled_length(n_t, motion.fps, fps)
    at = np.minimum(np.arange(n_out) * (src / fps), n_t - 1)  # output times, source frames
    lo = np.minimum(np.floor(at).astype(np.int64), n_t - 2)
    alpha = (at - lo)[:, None]  # (T', 1)
    r0 = Rotation.from_rotvec(motion.pose[lo].reshape(-1, 3))
    r1 = Rotation.from_rotvec(motion.pose[lo + 1].reshape(-1, 3))
    step = (r0.inv() * r1).as_rotvec().reshape(n_out, n_j, 3)
    rot = r0 * Rotation.from_rotvec((step * alpha[:, :, None]).reshape(-1, 3))
    pose = continuous_rotvecs(rot.as_matrix().reshape(n_out, n_j, 3, 3))
    trans = (1 - alpha) * motion.translation[lo] + alpha * motion.translation[lo + 1]
    return replace(motion, pose=pose, translation=trans, fps=float(fps),
                   joint_map=dict(motion.joint_map))


def _resolve_joint_map(skeleton: BvhSkeleton, joint_map: Mapping[str, str] | None,
                       anny_joints: list[str], source: str) -> dict[str, str]:
    """BVH joint -> Anny bone for the joints of this file that can drive a bone."""
    names = [n.split(":")[-1] for n in skeleton.names]  # mixamorig:Hips -> Hips
    if joint_map is not None:
        bad = sorted(set(joint_map.values()) - set(anny_joints))
        if bad:
            raise FormatError("joint_map names a bone Anny does not have", file=source,
                              field="joint_map", value=bad[0])
        unknown = sorted(set(joint_map) - set(names) - set(skeleton.names))
        if unknown:
            raise FormatError("joint_map names a joint the BVH file does not have",
                              file=source, field="joint_map", value=unknown[0])
        mapping = {k.split(":")[-1]: v for k, v in joint_map.items()}
    else:
        # CMU ASF-derived files name their arm and neck joints one step off the cmu_mb names:
        # a "LeftShoulder" without a "LeftArm" is the upper arm, a "Neck" below "lowerneck"
        # the upper neck.
        shifted = {"Neck": "lowerneck" in names, "LeftShoulder": "LeftArm" not in names,
                   "RightShoulder": "RightArm" not in names}
        mapping = {}
        for n in names:
            if shifted.get(n, False):
                mapping[n] = _CMU_SHIFT[n]
            elif n in CMU_TO_ANNY:
                mapping[n] = CMU_TO_ANNY[n]
            elif n in CC_TO_ANNY:
                mapping[n] = CC_TO_ANNY[n]
    used: dict[str, str] = {}
    for n in names:
        bone = mapping.get(n)
        if bone is not None and bone in anny_joints and bone not in used.values():
            used[n] = bone
    missing = [b for b in _REQUIRED_BONES if b not in used.values()]
    if missing:
        raise FormatError(
            f"the BVH skeleton has no joint for Anny's {missing}; known joint names are the "
            "CMU, MotionBuilder and Character Creator ones (Hips, LeftUpLeg/LeftHip, "
            "LeftLeg/LeftKnee, CC_Base_L_Thigh, ...); pass "
            "joint_map= for other skeletons", file=source, field="HIERARCHY",
            value=skeleton.names[:8])
    return used


def _align(a: FloatArray, b: FloatArray) -> FloatArray:
    """Smallest rotation matrices carrying directions ``a`` onto ``b``, (n, 3) -> (n, 3, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    rotvec = np.where(s > 1e-12, axis / np.maximum(s, 1e-12) * angle, 0.0)
    return np.asarray(Rotation.from_rotvec(rotvec).as_matrix())


def continuous_rotvecs(matrices: FloatArray) -> FloatArray:
    """Rotation vectors that vary continuously over frames.

    A rotation of angle near π has two nearby rotation vectors (``r`` and
    ``r - 2π r/|r|``); picking the one closer to the previous frame's keeps the pose
    parameters free of jumps. The loop runs over frames (each step depends on the previous
    one) and is vectorised over joints.

    Parameters
    ----------
    matrices : (T, J, 3, 3) float

    Returns
    -------
    (T, J, 3) float64
    """
    n_t, n_j = matrices.shape[:2]
    rv = Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_rotvec().reshape(n_t, n_j, 3)
    angle = np.linalg.norm(rv, axis=-1, keepdims=True)
    alt = rv - 2 * np.pi * rv / np.maximum(angle, 1e-12)
    for t in range(1, n_t):
        prev = rv[t - 1]
        closer = (np.linalg.norm(alt[t] - prev, axis=-1) < np.linalg.norm(rv[t] - prev, axis=-1))
        rv[t] = np.where(closer[:, None], alt[t], rv[t])
        alt[t] = rv[t] - 2 * np.pi * rv[t] / np.maximum(
            np.linalg.norm(rv[t], axis=-1, keepdims=True), 1e-12)
    return rv


def _reference_skeleton(body: AnnyBody, shape: Mapping[str, float]) -> FloatArray:
    """World head positions of Anny's bones in the zero pose, ``(J, 3)``."""
    import torch

    m = body.torch_model()
    identity = torch.eye(4, dtype=torch.float64).repeat(1, body.n_joints, 1, 1)
    with torch.no_grad():
        out = m(pose_parameters=identity,
                phenotype_kwargs=dict(zip(body.shape_names, body.shape_vector(shape),
                                          strict=True)))
    return np.asarray(out["bone_poses"][0, :, :3, 3].cpu().numpy(), dtype=np.float64)


def _reference_root_orientation(body: AnnyBody) -> FloatArray:
    ref = body.torch_model().reference_bone_orientations
    if ref is None:
        return np.eye(3)
    return np.asarray(ref[0].detach().cpu().numpy(), dtype=np.float64)


#: A leg (hip to ankle joint) of a child to a tall adult, metres: what tells the units apart.
LEG_LENGTH_RANGE_M = (0.25, 1.3)
#: Frame 0 is a prepended rest pose when its joints jump this many times further (to frame
#: 1) than the largest step between any later pair of frames (99th percentile)...
_REST_JUMP_RATIO = 3.0
#: ... and its legs and arms lie within this angle of a T-pose (or all its rotations are 0).
_TPOSE_TOLERANCE_DEG = 25.0


def _ancestors(skeleton: BvhSkeleton, j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = int(skeleton.parents[j])
    return out


def _local_direction(skeleton: BvhSkeleton, offsets: FloatArray, j: int,
                     end: int | None) -> FloatArray:
    """Direction of joint ``j``'s segment in its own frame: towards the joint ``end`` when
    it lies below ``j`` (offsets summed along the path, in-between joints at zero rotation),
    else the first non-zero offset down its first child."""
    if end is not None:
        path = _ancestors(skeleton, end)
        if j in path[1:]:
            d = offsets[path[: path.index(j)]].sum(axis=0)
            if np.linalg.norm(d) > 1e-9:
                return np.asarray(d)
    k = j
    while True:
        kids = skeleton.children(k)
        if not kids:
            return np.asarray(skeleton.end_offsets[k])
        k = kids[0]
        if np.linalg.norm(offsets[k]) > 1e-9:
            return np.asarray(offsets[k])


def _detect_up_axis(positions: FloatArray, top: int, feet: list[int], source: str) -> str:
    """``"y"`` or ``"z"``: the axis the actor's head stands above its feet along (median
    over frames), from joint positions ``(T, J, 3)`` in the file's axes."""
    v = np.median(positions[:, top] - positions[:, feet].mean(axis=1), axis=0)
    k = int(np.argmax(np.abs(v)))
    if k == 0 or v[k] <= 0 or abs(v[k]) < 0.7 * np.linalg.norm(v):
        raise FormatError(
            "cannot tell the up axis from the motion (the head is not above the feet along "
            "+Y or +Z); declare up_axis", file=source, field="up_axis",
            value=[round(float(x), 3) for x in v])
    return "xyz"[k]


def _detect_units(leg: float, source: str) -> str:
    """The unit in which a leg ``leg`` long (file units) is person-sized."""
    for unit, scale in UNIT_SCALE.items():
        if LEG_LENGTH_RANGE_M[0] <= leg * scale <= LEG_LENGTH_RANGE_M[1]:
            return unit
    raise FormatError(f"a leg {leg:g} units long is not {LEG_LENGTH_RANGE_M[0]}-"
                      f"{LEG_LENGTH_RANGE_M[1]} m in metres, centimetres or millimetres; "
                      "declare units", file=source, field="units", value=round(leg, 4))


def _turn(a: FloatArray, b: FloatArray) -> FloatArray:
    """Rotation laying direction ``a`` onto ``b``: the smallest one, or past
    ``_REST_FLIP_DEG`` a half turn about the facing axis (Anny's -Y) and then the smallest."""
    cos = float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
    if cos > np.cos(np.radians(_REST_FLIP_DEG)):
        return _align(a[None], b[None])[0]
    flip = np.diag([-1.0, 1.0, -1.0])  # 180 deg about Y
    return _align((flip @ a)[None], b[None])[0] @ flip


def _frame(up: FloatArray, left: FloatArray) -> FloatArray:
    """Orthonormal frame ``(3, 3)`` with columns (left, up, left x up), ``left`` made
    perpendicular to ``up``."""
    u = up / np.linalg.norm(up)
    lft = left - (left @ u) * u
    lft = lft / np.linalg.norm(lft)
    return np.stack([lft, u, np.cross(lft, u)], axis=1)


def _reference_pose(skeleton: BvhSkeleton, offsets: FloatArray, root: int, top: int,
                    sides: tuple[int, int],
                    directions: Mapping[int, tuple[FloatArray, FloatArray]]
                    ) -> tuple[FloatArray, FloatArray]:
    """World rotations ``(J, 3, 3)`` and positions ``(J, 3)`` of the skeleton's rest pose.

    The zero pose, stood upright (the mapped ``root``'s frame turned so that ``top`` is
    above it and the left joint of ``sides`` to its left, Anny's +Z and +X, when either is
    more than ``_REST_KEEP_DEG`` off), with every direction-aligned bone whose direction is
    more than ``_REST_KEEP_DEG`` from its T-pose direction laid onto it (``directions``:
    joint -> (local direction, T-pose direction), Anny's axes). A CMU file's zero pose is its
    T-pose and stays as it is; Character Creator's points every bone along +Y (its bind pose
    is written as channel values) and becomes the T-pose its converter writes at frame 0.
    """
    n = len(skeleton.names)
    zero = np.empty((n, 3))
    for j in range(n):
        p = int(skeleton.parents[j])
        zero[j] = offsets[j] if p < 0 else zero[p] + offsets[j]
    up, left = zero[top] - zero[root], zero[sides[0]] - zero[sides[1]]
    keep = np.cos(np.radians(_REST_KEEP_DEG))
    upright = np.eye(3)
    if up @ [0, 0, 1] < keep * np.linalg.norm(up) or left @ [1, 0, 0] < keep * np.linalg.norm(
            left):
        upright = _frame(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])) @ _frame(
            up, left).T
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    for j in range(n):
        p = int(skeleton.parents[j])
        parent = np.eye(3) if p < 0 else rot[p]
        rot[j] = upright @ parent if j == root else parent
        pos[j] = offsets[j] if p < 0 else pos[p] + parent @ offsets[j]
        if j in directions:
            local, target = directions[j]
            current = parent @ local
            cos = current @ target / np.linalg.norm(current) / np.linalg.norm(target)
            if cos < keep:
                rot[j] = _turn(current, target) @ parent
    return rot, pos


def _rest_frame_0(world: FloatArray, positions: FloatArray, frames: FloatArray,
                  skeleton: BvhSkeleton, tpose: Mapping[int, tuple[FloatArray, FloatArray]],
                  leg: float) -> bool:
    """Whether frame 0 is a rest pose prepended to the motion: a T-pose (or all-zero
    rotations) that its joints leave by a jump far larger than any later step.

    ``world (T, J, 3, 3)`` and ``positions (T, J, 3)`` in Anny's axes; ``tpose`` maps the
    legs' and arms' joints to (local direction, T-pose direction).
    """
    if len(frames) < 3:
        return False
    rel = positions - positions[:, :1]
    steps = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=1)  # (T-1,)
    later = float(np.percentile(steps[1:], 99))
    if not (steps[0] > _REST_JUMP_RATIO * later and steps[0] > 0.05 * leg):
        return False
    rot_cols = [c for c, name in enumerate(
        ch for chans in skeleton.channels for ch in chans) if name.endswith("rotation")]
    if np.abs(frames[0, rot_cols]).max() < 1e-6:
        return True
    tol = np.cos(np.radians(_TPOSE_TOLERANCE_DEG))
    for j, (local, target) in tpose.items():
        d = world[0, j] @ local
        if d @ target / np.linalg.norm(d) / np.linalg.norm(target) < tol:
            return False
    return bool(tpose)


def retarget(
    clip: BvhClip, body: AnnyBody, *, units: str = "auto", up_axis: str = "auto",
    joint_map: Mapping[str, str] | None = None, shape: Mapping[str, float] | None = None,
    drop_rest_frame: bool = True, keep_arms_clear: bool = True,
) -> Motion:
    """Retarget a parsed BVH clip onto an Anny body (see the module docstring).

    Parameters
    ----------
    clip : BvhClip
    body : AnnyBody
    units : {"auto", "m", "cm", "mm"}
        Units of the file; ``"auto"`` tells them from the leg's length (a person's leg is
        0.25-1.3 m in exactly one of them).
    up_axis : {"auto", "y", "z"}
        Up axis of the file; ``"auto"`` takes the axis the head stands above the feet along
        (median over frames). Y-up files are turned Z-up by (x, y, z) -> (x, -z, y), which
        takes a BVH actor facing +Z to Anny's facing (−Y).
    joint_map : mapping, optional
        BVH joint -> Anny bone, for skeletons with other names.
    shape : mapping, optional
        The Anny shape the translation is scaled for (neutral by default).
    drop_rest_frame : bool
        Drop frame 0 when it is a rest pose prepended to the motion (a T-pose or all-zero
        rotations its joints jump away from, as converters write it), detected from the
        pose itself.
    keep_arms_clear : bool
        Turn the shoulders where a forearm or hand would lie inside Anny's trunk or legs
        (:func:`clear_arms`, for ``shape``); off only to see the raw retarget.

    Returns
    -------
    Motion
        Translation: the hips path scaled by Anny's leg length over the BVH skeleton's,
        starting at the horizontal origin, with Anny's feet on its rest-pose floor when the
        BVH hips are at their rest height. ``source_units``, ``source_up_axis`` and
        ``dropped_frames`` say what was detected or declared and dropped.
    """
    if units != "auto" and units not in UNIT_SCALE:
        raise ValidationError("unknown length unit", field="units", value=units)
    if up_axis not in ("auto", "y", "z"):
        raise ValidationError("up axis must be 'auto', 'y' or 'z'", field="up_axis",
                              value=up_axis)
    sk = clip.skeleton
    mapping = _resolve_joint_map(sk, joint_map, body.joint_names, clip.source)
    bvh_index = {n.split(":")[-1]: j for j, n in enumerate(sk.names)}
    anny_index = {n: j for j, n in enumerate(body.joint_names)}
    by_bone = {bone: bvh_index[name] for name, bone in mapping.items()}
    root_b = by_bone["root"]
    foot_bones: list[str] = [b for b in ("foot.L", "foot.R") if b in by_bone] or \
        ["lowerleg01.L", "lowerleg01.R"]
    feet_b = [by_bone[b] for b in foot_bones if b in by_bone]
    world, positions = clip.world_transforms()
    top = next(by_bone[b] for b in ("head", "neck02", "neck01", "spine01", "spine02",
                                    "spine03", "spine04", "spine05", "upperarm01.L", "root")
               if b in by_bone)
    if up_axis == "auto":
        up_axis = _detect_up_axis(positions, top, feet_b, clip.source)
    conv = Y_UP_TO_Z_UP if up_axis == "y" else np.eye(3)
    world = conv @ world @ conv.T  # (T, Jb, 3, 3) in Anny's axes
    positions = positions @ conv.T
    offsets = sk.offsets @ conv.T
    ends = sk.end_offsets @ conv.T
    sk_c = BvhSkeleton(sk.names, sk.parents, offsets, sk.channels, ends)
    heads = _reference_skeleton(body, shape or {})

    directions: dict[int, tuple[FloatArray, FloatArray]] = {}  # jb -> (local, T-pose)
    local_dir: dict[str, FloatArray] = {}
    for bone, jb in by_bone.items():
        if bone in _FRAME_ALIGNED or bone not in _ANNY_BONE_END:
            continue
        local_dir[bone] = _local_direction(sk_c, offsets, jb,
                                           by_bone.get(_ANNY_BONE_END[bone]))
        if bone in _TPOSE_DIRECTION and np.linalg.norm(local_dir[bone]) > 1e-9:
            directions[jb] = (local_dir[bone], np.asarray(_TPOSE_DIRECTION[bone]))
    ref_rot, ref_pos = _reference_pose(
        sk_c, offsets, root_b, top, (by_bone["upperleg01.L"], by_bone["upperleg01.R"]),
        directions)
    bvh_leg = float(ref_pos[root_b, 2] - ref_pos[feet_b, 2].mean())
    if not bvh_leg > 1e-9:
        raise FormatError("the BVH rest pose does not stand upright (hips not above the feet);"
                          " check up_axis", file=clip.source, field="up_axis", value=up_axis)
    if units == "auto":
        units = _detect_units(bvh_leg, clip.source)
    frames = clip.frames
    dropped = 0
    limbs = {jb: d for jb, d in directions.items()
             if sk.names[jb].split(":")[-1] in mapping
             and mapping[sk.names[jb].split(":")[-1]].startswith(
                 ("upperleg", "lowerleg", "upperarm", "lowerarm"))}
    if drop_rest_frame and _rest_frame_0(world, positions, frames, sk, limbs, bvh_leg):
        world, positions, frames, dropped = world[1:], positions[1:], frames[1:], 1
    positions = positions * UNIT_SCALE[units]
    ref_pos = ref_pos * UNIT_SCALE[units]

    n_t, n_j = frames.shape[0], body.n_joints
    targets: dict[int, FloatArray] = {}
    swing: dict[str, FloatArray] = {}
    for bone in body.joint_names:  # parents first, so a chain's swings compose down it
        if bone not in by_bone:
            continue
        jb, ja = by_bone[bone], anny_index[bone]
        if bone in local_dir and np.linalg.norm(local_dir[bone]) > 1e-9:
            d_anny = heads[anny_index[_ANNY_BONE_END[bone]]] - heads[ja]
            up_chain = _CHAIN_PARENT.get(bone)
            before = swing.get(up_chain, np.eye(3)) if up_chain else np.eye(3)
            # S_c lays Anny's rest bone on the BVH rest bone, from where the limb's previous
            # bone's swing left it (so a bent rest elbow keeps its hinge); A_c = Q_ref^T S_c
            swing[bone] = _align((before @ d_anny)[None],
                                 (ref_rot[jb] @ local_dir[bone])[None])[0] @ before
            align = ref_rot[jb].T @ swing[bone]
        else:
            align = ref_rot[jb].T  # frame-aligned: Anny's rest frame is the BVH rest frame
        targets[ja] = world[:, jb] @ align  # G_c(t) = Q_b(t) A_c
    g = np.empty((n_t, n_j, 3, 3))
    local = np.empty((n_t, n_j, 3, 3))
    parents = body.joint_parents
    for j in range(n_j):  # Anny lists parents before children
        p = parents[j]
        g_parent = np.broadcast_to(np.eye(3), (n_t, 3, 3)) if p < 0 else g[:, p]
        g[:, j] = targets.get(j, g_parent)
        local[:, j] = np.swapaxes(g_parent, -1, -2) @ g[:, j]  # D_c = G_p^T G_c
    u0 = _reference_root_orientation(body)
    local[:, 0] = u0 @ g[:, 0]  # root: G_0 = U_0^T D_0
    pose = continuous_rotvecs(local)

    # translation: the hips path scaled by Anny's leg length over the BVH skeleton's (both
    # in their rest poses). The BVH floor is where its lowest foot joint goes (1st percentile
    # over frames and both feet); a BVH foot joint on its floor puts Anny's foot joint at its
    # zero-pose height.
    end_bone = "foot.L" if foot_bones[0].startswith("foot") else "lowerleg01.L"
    anny_leg = float(heads[0, 2] - heads[anny_index[end_bone], 2])
    scale = anny_leg / (bvh_leg * UNIT_SCALE[units])
    floor = float(np.percentile(positions[:, feet_b, 2], 1.0))
    hips = positions[:, root_b]
    translation = scale * hips
    translation[:, :2] -= translation[0, :2]
    translation[:, 2] = scale * (hips[:, 2] - floor) - anny_leg + heads[0, 2]
    if keep_arms_clear:
        pose = clear_arms(body, pose, shape, clip.fps).pose
    return Motion(pose, translation, clip.fps, dict(mapping), body.name, clip.source,
                  source_units=units, source_up_axis=up_axis, dropped_frames=dropped)


def read_bvh(
    path_or_bytes: str | Path | bytes, *, body: AnnyBody | None = None, units: str = "auto",
    up_axis: str = "auto", joint_map: Mapping[str, str] | None = None,
    drop_rest_frame: bool = True, keep_arms_clear: bool = True,
) -> Motion:
    """Read a BVH file and retarget it onto an Anny body.

    Parameters
    ----------
    path_or_bytes : str, Path or bytes
    body : AnnyBody, optional
        Default ``load_body_model("anny:anny")``.
    units : {"auto", "m", "cm", "mm"}
    up_axis : {"auto", "y", "z"}
    joint_map : mapping, optional
        BVH joint -> Anny bone for skeletons whose names are neither CMU's, MotionBuilder's
        nor Character Creator's.
    drop_rest_frame, keep_arms_clear : bool
        See :func:`retarget`.

    Returns
    -------
    Motion
        ``.pose (T, J, 3)``, ``.translation (T, 3)`` metres Z-up, ``.fps``, ``.joint_map``.

    Raises
    ------
    FormatError
        Malformed file, missing required joints, non-finite values, units or up axis that
        cannot be told from the file.
    """
    clip = parse_bvh(path_or_bytes)
    if body is None:
        from clothlayer.body.anny_model import load_body_model

        body = load_body_model("anny:anny")
    return retarget(clip, body, units=units, up_axis=up_axis, joint_map=joint_map,
                    drop_rest_frame=drop_rest_frame, keep_arms_clear=keep_arms_clear)


#: Forearm and hand vertices are kept this far outside the trunk and legs, metres: two cloth
#: contact thicknesses (``Material.thickness``, 5 mm: the cloth keeps it from the hip and from
#: the hand) and 2 mm to spare, so a sheet caught between a hand and a hip has room.
ARM_CLEARANCE_M = 0.012
#: Gauss-Newton rounds of the shoulder correction (each linearises the rotation and queries
#: again the frames with a vertex still within the clearance).
_ARM_ROUNDS = 25
#: The largest rotation a round takes, radians (a trust region for the linearisation).
_ARM_STEP = 0.15
#: Weight of the correction's own size against the vertices' clearance (m^2 per rad^2): the
#: correction minimises sum(max(0, clearance - d)^3) / clearance + prior |ω|^2, smooth in ω,
#: so it is 0 where nothing is within the clearance and follows the motion continuously.
_ARM_PRIOR = 1e-3
#: A frame whose last round turned the arm by less than this has settled (radians).
_ARM_CONVERGED = 1e-3
#: The correction eases in and out over this long (seconds, each side): a fast hand passes
#: through a thigh in two frames at 30 fps (CMU 131_01 from 2.5 s), and a correction switched
#: on for those two only would jerk the arm (28 degrees of second difference).
_ARM_RAMP_S = 0.1
#: The Anny topology :func:`clear_arms` solves on when given a larger one. Anny's topologies
#: share one skeleton and one shape space, so the correction (a pose parameter) is the same
#: on every one of them; this one's surface lies within 1.9 mm of the full body's on average
#: (5.8 mm p95, fingers and toes most), inside :data:`ARM_CLEARANCE_M`, at a cost about 4
#: times lower than on ``anny`` (CMU 131_01, 995 frames: 3.8 s here, 15 s on ``anny``).
ARM_SOLVE_TOPOLOGY = "anny:notoes_collapse10pc"
#: Forearm and hand vertices queried per arm at most (every k-th by index): the full Anny mesh
#: has thousands on the fingers, and the correction is one rotation per frame.
_ARM_SAMPLE = 300
#: A forearm vertex farther than this from the trunk's surface is outside (metres): no part of
#: Anny's trunk or legs is thicker than twice this.
_ARM_QUERY_M = 0.25
#: Every bone of an arm (their vertices are no obstacle), and those that carry the forearm and
#: hand (the vertices kept out).
_ARM_PARTS = ("clavicle", "shoulder", "upperarm", "lowerarm", "wrist", "finger", "metacarpal")
_FOREARM_PARTS = ("lowerarm", "wrist", "finger", "metacarpal")


@dataclass(frozen=True)
class ArmCorrection:
    """What :func:`clear_arms` changed.

    Attributes
    ----------
    pose : (T, J, 3) float64
        The corrected pose (the input's values, bit for bit, where nothing changed).
    angle : (T, 2) float64
        The extra rotation of the left and right upper arm, radians (exactly 0 where its pose
        is the input's).
    depth_before, depth_after : (T, 2) float64
        Deepest sampled forearm or hand vertex of each arm inside the trunk and legs, metres
        (0 outside).
    """

    pose: FloatArray
    angle: FloatArray
    depth_before: FloatArray
    depth_after: FloatArray


@functools.lru_cache(maxsize=1)
def _trunk_kernel() -> Any:
    """The warp kernel: closest trunk point within ``max_dist`` and the winding-number inside
    test (the trunk without its arms is open at the shoulders, where a pseudo-normal sign is
    meaningless; the winding number is not fooled by a hole away from the point)."""
    from clothlayer.body.anny_model import configure_warp

    configure_warp()

    import warp as wp

    @wp.kernel
    def trunk_query(  # type: ignore[no-untyped-def]
        mesh: wp.uint64,  # type: ignore[name-defined]
        points: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        offset: int,
        max_dist: float,
        nearest: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        inside: wp.array(dtype=float),  # type: ignore[valid-type]
    ):
        tid = wp.tid() + offset  # type: ignore[operator]
        p = points[tid]
        q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
        if q.result:  # type: ignore[attr-defined]
            nearest[tid] = wp.mesh_eval_position(mesh, q.face, q.u, q.v)  # type: ignore[attr-defined]
            inside[tid] = wp.where(q.sign < 0.0, 1.0, 0.0)  # type: ignore[attr-defined]
        else:
            nearest[tid] = p
            inside[tid] = -1.0

    return trunk_query


class _Trunk:
    """The posed trunk and legs of every frame (one warp mesh refitted per frame queried)."""

    def __init__(self, vertices: FloatArray, faces: IntArray) -> None:
        import warp as wp

        _trunk_kernel()  # configures warp's caches before the first mesh
        self._v = np.ascontiguousarray(vertices, dtype=np.float32)
        self._mesh = wp.Mesh(points=wp.array(self._v[0], dtype=wp.vec3, device="cpu"),
                             indices=wp.array(np.ascontiguousarray(faces, dtype=np.int32).ravel(),
                                              dtype=wp.int32, device="cpu"))

    def signed(self, points: FloatArray, frames: IntArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance ``(F, n)`` (negative inside; ``_ARM_QUERY_M`` where the trunk is
        farther) and outward unit direction ``(F, n, 3)`` of points ``(F, n, 3)`` on frames
        ``(F,)``."""
        import warp as wp

        f, n = points.shape[:2]
        pts: Any = wp.array(np.ascontiguousarray(points.reshape(-1, 3), dtype=np.float32),
                            dtype=wp.vec3, device="cpu")
        nearest: Any = wp.zeros(f * n, dtype=wp.vec3, device="cpu")
        inside: Any = wp.zeros(f * n, dtype=float, device="cpu")
        for k, frame in enumerate(frames):  # one refit and launch per frame
            self._mesh.points.assign(self._v[frame])
            self._mesh.refit()
            wp.launch(_trunk_kernel(), dim=n, device="cpu",
                      inputs=[self._mesh.id, pts, k * n, _ARM_QUERY_M, nearest, inside])
        gap = points - nearest.numpy().astype(np.float64).reshape(f, n, 3)
        dist = np.linalg.norm(gap, axis=-1)
        flag = inside.numpy().reshape(f, n)
        sign = np.where(flag > 0.5, -1.0, 1.0)
        outward = sign[..., None] * gap / np.maximum(dist, 1e-9)[..., None]
        return np.where(flag < -0.5, _ARM_QUERY_M, sign * dist), outward


def _arm_vertices(body: AnnyBody) -> tuple[IntArray, list[IntArray]]:
    """The trunk-and-legs triangles ``(F, 3)`` (none touching an arm vertex) and, per side
    (left, right), the sampled forearm and hand vertices."""
    names = body.joint_names
    dominant = body.dominant_joints()
    arm = np.array([n.startswith(_ARM_PARTS) for n in names])[dominant]
    faces = np.asarray(body.faces)[~arm[np.asarray(body.faces)].any(axis=1)]
    sides: list[IntArray] = []
    for side in ("L", "R"):
        fore = np.array([n.startswith(_FOREARM_PARTS) and n.endswith(f".{side}")
                         for n in names])
        idx = np.flatnonzero(fore[dominant])
        sides.append(idx[::max(1, -(-len(idx) // _ARM_SAMPLE))])
    return faces, sides


def clear_arms(body: AnnyBody, pose: FloatArray, shape: Mapping[str, float] | None = None,
               fps: float = 30.0, clearance: float = ARM_CLEARANCE_M) -> ArmCorrection:
    """Turn each shoulder by the smallest extra rotation that brings its forearm and hand out
    of the trunk and legs, on the frames where they are inside or within ``clearance``.

    A clip retargeted onto Anny keeps the actor's joint rotations, not the actor's
    proportions: a hand that brushes the actor's hip lies inside a wider hip (CMU 131_01 on
    the small Anny body: 91 mm), and cloth caught on it is dragged into the body.

    Per frame and arm, the correction is the rotation ``ω`` of the upper arm about its
    shoulder joint minimising ``sum(max(0, clearance - d_i)^3) / clearance + prior |ω|^2``
    over the forearm and hand vertices ``i`` (``d_i`` their signed distance to the trunk and
    legs, negative inside): smooth in ``ω``, so it is exactly 0 where no vertex comes within
    ``clearance`` (the frame is returned bit for bit) and follows the motion continuously
    where one does (a vertex entering the band pulls from nothing). It is found by
    Gauss-Newton rounds (point-to-plane, a trust region of ``_ARM_STEP``), vectorised over
    frames. The rotation goes into the upper arm's own pose parameter: the elbow, wrist and
    fingers keep theirs, so the arm keeps its shape. It is solved on frames ``1 / 30`` s
    apart, eased in and out over ``_ARM_RAMP_S`` (:func:`_ramped`: never smaller than
    solved, so no pop where a fast hand needs it for two frames) and interpolated between
    them in the shoulder's parent frame (a 120 fps clip costs what its 30 fps resampling
    does; interpolating zeros gives exact zeros). A second pass takes what the easing's
    averaged direction left within the clearance. Frames farther than twice
    ``_ARM_RAMP_S`` from every frame with a forearm or hand within the clearance are
    returned bit for bit, and so is a whole motion whose arms clear the body.

    Measured by ``bench/simulation_quality.py`` (the small body at 30 fps; columns ``raw``,
    ``arm mm``, ``turn`` and ``jerk``): the deepest forearm or hand vertex inside the trunk
    and legs goes from 23-91 mm to 0.0 on CMU-CC 002_03, 002_04, 005_02 and CMU 131_01,
    131_02, with at most 30.3 degrees of extra shoulder rotation and the upper arms' largest
    second difference within 0.7 degrees of the raw clip's.

    Parameters
    ----------
    body : AnnyBody
        Solved on :data:`ARM_SOLVE_TOPOLOGY` if it is a larger Anny topology (the same pose
        parameters on both).
    pose : (T, J, 3) float
        Anny's local rotation vectors.
    shape : mapping, optional
        The body shape the arms are kept clear of (neutral by default).
    fps : float
        The pose's frame rate.
    clearance : float
        Metres.

    Returns
    -------
    ArmCorrection
        ``depth_before`` (of the first pass) and ``depth_after`` (of the second), measured on
        the body solved on, on the solved frames only (0 on the frames in between);
        ``angle`` on every frame.
    """
    pose = np.asarray(pose, dtype=np.float64)
    body = _solving_body(body)
    first = _clear_arms_once(body, pose, shape or {}, fps, clearance)
    second = _clear_arms_once(body, first.pose, shape or {}, fps, clearance)
    angle = np.zeros((len(pose), 2))
    for s, side in enumerate("LR"):
        j = body.joint_names.index(f"upperarm01.{side}") if f"upperarm01.{side}" in \
            body.joint_names else None
        if j is None:
            continue
        moved = np.flatnonzero((second.pose[:, j] != pose[:, j]).any(axis=1))
        angle[moved, s] = (Rotation.from_rotvec(second.pose[moved, j])
                           * Rotation.from_rotvec(pose[moved, j]).inv()).magnitude()
    return ArmCorrection(second.pose, angle, first.depth_before, second.depth_after)


def _solving_body(body: AnnyBody) -> AnnyBody:
    """The body :func:`clear_arms` solves on: :data:`ARM_SOLVE_TOPOLOGY` for a larger Anny
    topology of the same skeleton, else ``body`` itself."""
    if not body.name.startswith("anny:") or body.name == ARM_SOLVE_TOPOLOGY:
        return body
    from clothlayer.body.anny_model import load_body_model

    small = load_body_model(ARM_SOLVE_TOPOLOGY)
    same_rig = list(small.joint_names) == list(body.joint_names)
    return small if same_rig and small.n_vertices < body.n_vertices else body


def _clear_arms_once(body: AnnyBody, pose: FloatArray, shape: Mapping[str, float], fps: float,
                     clearance: float) -> ArmCorrection:
    """One pass of :func:`clear_arms`: solved, eased and applied (the second pass takes what
    the easing's averaged direction left inside)."""
    from clothlayer.body.skinning import skin

    pose = np.asarray(pose, dtype=np.float64)
    n_t = len(pose)
    every = max(1, int(round(fps / 30.0)))
    solved = np.unique(np.r_[np.arange(0, n_t, every), n_t - 1])
    sub = pose[solved]
    n_s = len(solved)
    transforms = body.joint_transforms(shape or {}, sub, np.zeros((n_s, 3)))
    posed = skin(body.skinning_weights, transforms, body.rest_vertices(shape or {}))
    faces, sides = _arm_vertices(body)
    trunk = _Trunk(posed, faces)
    heads = _reference_skeleton(body, shape or {})
    # G_c = T_c C_c^T: a bone's world rotation away from its reference is its skinning
    # rotation times the inverse of that rotation at the zero pose (module docstring)
    zero = body.joint_transforms(shape or {}, np.zeros((1, *pose.shape[1:])), np.zeros((1, 3)))
    c_ref = zero[0, :, :3, :3]
    out = pose.copy()
    angle = np.zeros((n_t, 2))
    before = np.zeros((n_t, 2))
    after = np.zeros((n_t, 2))
    index = {n: j for j, n in enumerate(body.joint_names)}
    for s, (side, verts) in enumerate(zip(("L", "R"), sides, strict=True)):
        j = index.get(f"upperarm01.{side}")
        if j is None or not len(verts):
            continue
        turn, depth0, depth1 = _shoulder_turn(trunk, transforms, heads, j, posed[:, verts],
                                              clearance)
        before[solved, s], after[solved, s] = depth0, depth1
        if not np.any(turn != np.eye(3)):
            continue
        angle[solved, s] = Rotation.from_matrix(turn).magnitude()
        g_parent = transforms[:, int(body.joint_parents[j]), :3, :3] @ c_ref[
            int(body.joint_parents[j])].T
        # D' = G_p^T R G_p D: the world turn R as a turn in the parent's frame
        in_parent = Rotation.from_matrix(
            np.swapaxes(g_parent, -1, -2) @ turn @ g_parent).as_rotvec()
        in_parent[(turn == np.eye(3)).all(axis=(1, 2))] = 0.0
        in_parent = _ramped(in_parent, _ARM_RAMP_S * fps / every)
        full = np.stack([np.interp(np.arange(n_t), solved, in_parent[:, i]) for i in range(3)],
                        axis=1)
        changed = np.flatnonzero(np.abs(full).max(axis=1) > 0)
        new = (Rotation.from_rotvec(full[changed])
               * Rotation.from_rotvec(pose[changed, j])).as_rotvec()
        norm = np.linalg.norm(new, axis=-1, keepdims=True)
        alt = new - 2 * np.pi * new / np.maximum(norm, 1e-12)
        closer = (np.linalg.norm(alt - pose[changed, j], axis=-1)
                  < np.linalg.norm(new - pose[changed, j], axis=-1))
        out[changed, j] = np.where(closer[:, None], alt, new)
    return ArmCorrection(out, angle, before, after)


def _ramped(turns: FloatArray, radius: float) -> FloatArray:
    """Corrections ``(T, 3)`` (rotation vectors) eased in and out over ``radius`` frames.

    The size is the largest within ``radius`` frames (a maximum filter) averaged over
    ``radius`` frames (a Hann window), which is at least the size at every frame (each frame
    the window averages holds that frame's size or more), so the arm clears where it did,
    and a correction that a fast hand needs for two frames starts and ends over ``2 radius``
    instead of in one. The direction is the windowed average's (the frame's own where that
    cancels): the frame's own direction instead put the jerk back (CMU 131_01 from 2.5 s: 33
    degrees of second difference on the upper arm, against the clip's 8). Frames more than
    ``2 radius`` from every correction stay exactly 0.
    """
    from scipy.ndimage import convolve1d, maximum_filter1d

    r = int(round(radius))
    if r < 1 or not np.any(turns):
        return turns
    window = np.hanning(2 * r + 1)  # zero at both ends: the correction starts smoothly
    window /= window.sum()
    size = np.linalg.norm(turns, axis=1)
    size = convolve1d(maximum_filter1d(size, 2 * r + 1, mode="nearest"), window,
                      mode="nearest")
    # over twice the radius: the size reaches that far (the maximum filter's, then the window's)
    direction = convolve1d(turns, np.hanning(4 * r + 3), axis=0, mode="nearest")
    length = np.linalg.norm(direction, axis=1, keepdims=True)
    own = np.linalg.norm(turns, axis=1, keepdims=True)
    unit = np.where(length > 1e-9, direction / np.maximum(length, 1e-300),
                    turns / np.maximum(own, 1e-300))
    out = np.where(size[:, None] > 0, unit * size[:, None], 0.0)
    return np.asarray(out)


def _shoulder_turn(trunk: _Trunk, transforms: FloatArray, heads: FloatArray, j: int,
                   rest_points: FloatArray, clearance: float
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`clear_arms`'s rounds for one arm: the world rotation ``(T, 3, 3)`` about the
    upper arm's joint ``j`` and the deepest vertex ``(T,)`` before and after it, metres."""
    n_t = len(transforms)
    centre = transforms[:, j, :3, :3] @ heads[j] + transforms[:, j, :3, 3]  # (T, 3)
    lever0 = rest_points - centre[:, None]
    points = rest_points.copy()
    turn = np.broadcast_to(np.eye(3), (n_t, 3, 3)).copy()
    total = np.zeros((n_t, 3))  # the correction's rotation vector
    before = np.zeros(n_t)
    after = np.zeros(n_t)
    frames = np.arange(n_t)
    for k in range(_ARM_ROUNDS + 1):
        dist, outward = trunk.signed(points[frames], frames)
        depth = np.maximum(-dist, 0.0).max(axis=1)
        if k == 0:
            before[frames] = depth
        after[frames] = depth
        if k == _ARM_ROUNDS:
            break
        need = np.clip(clearance - dist, 0.0, None)  # (F, n)
        keep = need.any(axis=1)  # clear: done (the prior alone would undo the turn at once)
        frames, outward, need = frames[keep], outward[keep], need[keep]
        if not len(frames):
            break
        lever = points[frames] - centre[frames, None]
        a = np.cross(lever, outward)  # d(normal offset)/dω of each vertex
        w = need / clearance
        h = np.einsum("fn,fni,fnj->fij", w, a, a) + _ARM_PRIOR * np.eye(3)
        g = np.einsum("fn,fni,fn->fi", w, a, need) - _ARM_PRIOR * total[frames]
        delta = np.linalg.solve(h, g[..., None])[..., 0]
        size = np.linalg.norm(delta, axis=1)
        delta *= np.minimum(1.0, _ARM_STEP / np.maximum(size, 1e-300))[:, None]
        turn[frames] = Rotation.from_rotvec(delta).as_matrix() @ turn[frames]
        total[frames] = Rotation.from_matrix(turn[frames]).as_rotvec()
        points[frames] = centre[frames, None] + np.einsum("fij,fnj->fni", turn[frames],
                                                          lever0[frames])
        frames = frames[size > _ARM_CONVERGED]  # the others have settled: measured below
    done = np.flatnonzero(np.abs(total).max(axis=1) > 0)
    if len(done):
        dist, _ = trunk.signed(points[done], done)
        after[done] = np.maximum(-dist, 0.0).max(axis=1)
    return turn, before, after
