"""Anny's rig and shape parameters as plain data, for callers that must not load the model.

The web layer never imports torch (``docs/core-contract.md``), yet a synthesis caller needs the
joint order of a pose array and the shape parameters' names and ranges before it sends one:
:func:`describe_anny` answers from the tables below. They are Anny 0.6's ``bone_labels``,
``bone_parents`` and ``phenotype_labels``, the same for every topology;
``tests/clothlayer/test_body_rig.py`` loads the model and checks that they still are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: Anny's bones in pose order: ``pose[:, j]`` rotates ``JOINT_NAMES[j]``.
JOINT_NAMES: tuple[str, ...] = (
    "root", "pelvis.L", "upperleg01.L", "upperleg02.L", "lowerleg01.L", "lowerleg02.L", "foot.L",
    "toe1-1.L", "toe1-2.L", "toe2-1.L", "toe2-2.L", "toe2-3.L", "toe3-1.L", "toe3-2.L", "toe3-3.L",
    "toe4-1.L", "toe4-2.L", "toe4-3.L", "toe5-1.L", "toe5-2.L", "toe5-3.L", "pelvis.R",
    "upperleg01.R", "upperleg02.R", "lowerleg01.R", "lowerleg02.R", "foot.R", "toe1-1.R",
    "toe1-2.R", "toe2-1.R", "toe2-2.R", "toe2-3.R", "toe3-1.R", "toe3-2.R", "toe3-3.R", "toe4-1.R",
    "toe4-2.R", "toe4-3.R", "toe5-1.R", "toe5-2.R", "toe5-3.R", "spine05", "spine04", "spine03",
    "spine02", "spine01", "clavicle.L", "shoulder01.L", "upperarm01.L", "upperarm02.L",
    "lowerarm01.L", "lowerarm02.L", "wrist.L", "finger1-1.L", "finger1-2.L", "finger1-3.L",
    "metacarpal1.L", "finger2-1.L", "finger2-2.L", "finger2-3.L", "metacarpal2.L", "finger3-1.L",
    "finger3-2.L", "finger3-3.L", "metacarpal3.L", "finger4-1.L", "finger4-2.L", "finger4-3.L",
    "metacarpal4.L", "finger5-1.L", "finger5-2.L", "finger5-3.L", "clavicle.R", "shoulder01.R",
    "upperarm01.R", "upperarm02.R", "lowerarm01.R", "lowerarm02.R", "wrist.R", "finger1-1.R",
    "finger1-2.R", "finger1-3.R", "metacarpal1.R", "finger2-1.R", "finger2-2.R", "finger2-3.R",
    "metacarpal2.R", "finger3-1.R", "finger3-2.R", "finger3-3.R", "metacarpal3.R", "finger4-1.R",
    "finger4-2.R", "finger4-3.R", "metacarpal4.R", "finger5-1.R", "finger5-2.R", "finger5-3.R",
    "neck01", "neck02", "neck03", "head", "eye.L", "eye.R",
)
#: Parent of each bone (an index into :data:`JOINT_NAMES`; -1 for the root).
JOINT_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 4, 5, 6, 7, 6, 9, 10, 6, 12, 13, 6, 15, 16, 6, 18, 19, 0, 21, 22, 23, 24, 25,
    26, 27, 26, 29, 30, 26, 32, 33, 26, 35, 36, 26, 38, 39, 0, 41, 42, 43, 44, 45, 46, 47, 48, 49,
    50, 51, 52, 53, 54, 52, 56, 57, 58, 52, 60, 61, 62, 52, 64, 65, 66, 52, 68, 69, 70, 45, 72, 73,
    74, 75, 76, 77, 78, 79, 80, 78, 82, 83, 84, 78, 86, 87, 88, 78, 90, 91, 92, 78, 94, 95, 96, 45,
    98, 99, 100, 101, 101,
)
#: Every shape parameter lies in this range (``AnnyBody.shape_vector`` refuses the rest).
SHAPE_RANGE = (0.0, 1.0)
#: A shape parameter left out takes this value: Anny's neutral (average) phenotype.
SHAPE_DEFAULT = 0.5


@dataclass(frozen=True)
class ShapeParameter:
    """One Anny phenotype: its name, range, default and what its ends mean."""

    name: str
    description: str
    min: float = SHAPE_RANGE[0]
    max: float = SHAPE_RANGE[1]
    default: float = SHAPE_DEFAULT


#: Anny's phenotypes in its ``phenotype_labels`` order; the descriptions give Anny's blend
#: anchors (``anny.models.phenotype``): age's anchors are newborn -1/3, baby 0, child 1/3,
#: young 2/3, old 1, of which [0, 1] is accepted.
SHAPE_PARAMETERS: tuple[ShapeParameter, ...] = (
    ShapeParameter("gender", "0 male, 1 female"),
    ShapeParameter("age", "0 baby, 1/3 child, 2/3 young adult, 1 old"),
    ShapeParameter("muscle", "0 least muscle, 0.5 average, 1 most"),
    ShapeParameter("weight", "0 lightest, 0.5 average, 1 heaviest"),
    ShapeParameter("height", "0 shortest, 1 tallest (for the age and gender)"),
    ShapeParameter("proportions", "0 ideal proportions, 1 uncommon"),
)


def describe_body_model(name: str = "anny:anny") -> dict[str, Any]:
    """What a synthesis caller needs to build a motion and a shape for a body model.

    Answered from the tables of this module: no model is loaded, no torch imported.

    Parameters
    ----------
    name : str
        ``"anny:<topology>"`` (:data:`~clothlayer.body.anny_model.TOPOLOGIES`).

    Returns
    -------
    dict
        ``name``, ``kind``, ``topology``, ``topologies``; ``joint_names`` (J,) in pose order
        and ``joint_parents`` (J,) (-1 for the root); ``shape_parameters``, each ``name``,
        ``min``, ``max``, ``default`` and ``description``; ``pose`` and ``translation``: their
        array shapes (``"T"`` for the frame count) and conventions; ``frame``: units, up axis
        and facing of the body.

    Raises
    ------
    ValidationError
        ``field="body.model"``: not ``anny:<topology>`` with a known topology.
    """
    from clothlayer.body.anny_model import TOPOLOGIES, parse_body_model_name

    topology = parse_body_model_name(name)
    n_joints = len(JOINT_NAMES)
    return {
        "name": f"anny:{topology}",
        "kind": "anny",
        "topology": topology,
        "topologies": list(TOPOLOGIES),
        "joint_names": list(JOINT_NAMES),
        "joint_parents": list(JOINT_PARENTS),
        "shape_parameters": [
            {"name": p.name, "min": p.min, "max": p.max, "default": p.default,
             "description": p.description} for p in SHAPE_PARAMETERS],
        "pose": {
            "shape": ["T", n_joints, 3],
            "representation": "rotation_vector",
            "units": "radians",
            "description": (
                "per frame and joint (in joint_names order) the joint's local rotation, relative "
                "to its parent, as a rotation vector (axis times angle); all zeros is the rest "
                "pose; joint 0 (root) rotates the whole body"),
        },
        "translation": {
            "shape": ["T", 3],
            "units": "m",
            "description": ("per frame the root's translation (the body's global position), "
                            "metres, Z-up; zeros leave the body where its rest pose stands"),
        },
        "frame": {"units": "m", "up_axis": "z", "facing": "-y"},
    }
