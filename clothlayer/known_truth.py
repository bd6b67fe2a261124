"""Clothed captures whose body is known: the test bed of body estimation.

A capture stage sees the whole dressed actor: garment where there is one, tight clothing or
skin elsewhere. :func:`dressed_capture` builds that surface from a generated sequence (its
garment plus the true body pushed out by a few millimetres wherever the garment does not
cover it), so an estimate can be scored against the body that made it.

A garment bound to the body by skinning (MakeHuman's ``.mhclo`` offsets, the procedural
garments) passes through the body where a pose folds it (under the CMU clips' poses up to 4 cm
of the true body poke through). Real cloth rests on the actor, never inside, so
:func:`resolve_penetration` pushes such garment vertices back out before the capture is
assembled; :func:`truth_outside` measures how much of the truth still lies outside (the
known-truth report prints it with and without the resolution: it helps on some sequences and
not on others).

A garment hides only skin of the body parts it is worn on (:func:`garment_bones`): a hand
hanging beside a skirt lies on the skirt, never inside its bell, and a thumb against a jacket
is seen; so that skin stays in the capture wherever the skinned garment passes through it
(under CMU clip 131_01 the skirt's bell held a hand, fingers and palm, on frame 0: 104 of the
small body's vertices that the estimate had to place unseen).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from clothlayer.body.anny_model import AnnyBody
from clothlayer.errors import ValidationError
from clothlayer.garments import GarmentBinding
from clothlayer.sequence import BodySequence, MeshSequence, Sequence
from clothlayer.typed import FloatArray, IntArray


@dataclass(frozen=True)
class DressedCapture:
    """A captured-looking clothed surface and the truth behind it.

    Attributes
    ----------
    clothing : MeshSequence
        Garment plus uncovered skin, one topology.
    truth : BodySequence
    truth_vertices : (T, V, 3) float64
    body_faces : (F, 3) int
        The body model's faces (of ``truth_vertices``).
    """

    clothing: MeshSequence
    truth: BodySequence
    truth_vertices: FloatArray
    body_faces: IntArray
    #: How a capture-like surface was made (:func:`capture_like`; empty otherwise): the
    #: hull's :class:`~clothlayer.capture_surface.HullReport` fields and seconds.
    made: dict[str, float] = field(default_factory=dict)


def resolve_penetration(garment: FloatArray, body_vertices: FloatArray,
                        body_normals: FloatArray, *, clearance: float = 0.004,
                        reach: float = 0.05, rounds: int = 3) -> FloatArray:
    """Push garment vertices that lie inside the body (or closer than ``clearance``) out.

    A garment vertex is tested against its nearest body vertex: its offset along that
    vertex's outward normal below ``clearance`` moves it out along the normal to
    ``clearance``. Only vertices within ``reach`` of the body are tested (the normal field of
    a limb says nothing far from it); a few rounds settle vertices whose nearest body vertex
    changes as they move. A body vertex merely outside the garment (an arm hanging beside a
    top) is left alone: it is skin the capture sees (:func:`dressed_capture`).

    Parameters
    ----------
    garment : (T, n, 3) float
        Garment vertices per frame.
    body_vertices, body_normals : (T, V, 3) float
        The body and its outward unit vertex normals.
    clearance, reach : float
        Metres.
    rounds : int

    Returns
    -------
    (T, n, 3) float64
        The garment, moved where it was inside the body.
    """
    out = np.array(garment, dtype=np.float64, copy=True)
    for t in range(len(out)):  # one KD-tree per frame
        tree = cKDTree(body_vertices[t])
        for _ in range(rounds):
            dist, idx = tree.query(out[t])
            n = body_normals[t][idx]
            depth = clearance - np.einsum("vk,vk->v", out[t] - body_vertices[t][idx], n)
            move = (depth > 0) & (dist < reach)
            if not move.any():
                break
            out[t][move] += depth[move, None] * n[move]
    return out


def garment_bones(binding: GarmentBinding, garment_body: AnnyBody,
                  share: float = 0.1) -> frozenset[str]:
    """The bones a garment is worn on: those carrying ``share`` or more of the skinning
    weight of at least one of its vertices.

    Not only the dominant bones: a shirt's shoulders are skinned mostly to the spine and the
    upper arms, yet cover the clavicles' and shoulders' skin (14 % of their weight), while a
    skirt's hem carries at most 3 % of a knee's weight and a short sleeve 6 % of a forearm's.

    Parameters
    ----------
    binding : GarmentBinding
    garment_body : AnnyBody
        The body topology the binding refers to (Anny's joint names are shared by every
        topology, so the names hold for the estimated body too).
    share : float

    Returns
    -------
    frozenset of str
        Joint names.
    """
    weights = binding.skinning_weights(garment_body.skinning_weights)
    most = np.asarray(weights.max(axis=0).todense()).ravel()
    return frozenset(garment_body.joint_names[j] for j in np.flatnonzero(most >= share))


def truth_outside(capture: DressedCapture, threshold: float = 0.005) -> FloatArray:
    """Per frame, the share of true-body vertices outside the capture's clothing, ``(T,)``.

    The estimator's own measure (:func:`clothlayer.estimation.outside_report` with its
    normal and winding checks): a body vertex whose normal disagrees with its nearest
    clothing vertex's found another surface, and one the clothing encloses is inside; neither
    is counted.
    """
    from clothlayer.estimation import outside_report, vertex_normals

    cloth = capture.clothing
    v = capture.truth_vertices
    frac, _ = outside_report(v, cloth.vertices, vertex_normals(cloth.vertices, cloth.faces),
                             threshold, body_normals=vertex_normals(v, capture.body_faces),
                             faces=cloth.faces)
    return frac


def dressed_capture(sequence: Sequence, body: AnnyBody, *, skin_offset: float = 0.004,
                    cover_radius: float = 0.03, resolve: bool = True,
                    covers: Collection[str] | None = None) -> DressedCapture:
    """Combine a generated garment with the uncovered part of its (known) body.

    Parameters
    ----------
    sequence : Sequence
        A generated sequence (:mod:`clothlayer.synthetic`) with pose and translation.
    body : AnnyBody
        The body model of ``sequence.body``.
    skin_offset : float
        Metres the visible skin (tight clothing) lies above the true body.
    cover_radius : float
        A body vertex inside the garment on frame 0 (by its nearest garment vertex's normal)
        is hidden by it when that vertex is closer than this, or within 25 cm and the body
        vertex is within the garment's height range (an open skirt's normal field extends
        far); skin merely near a garment stays in the capture.
    resolve : bool
        Push garment vertices inside the body out first (:func:`resolve_penetration`).
    covers : collection of str, optional
        The bones the garment is worn on (:func:`garment_bones`): only skin whose dominant
        skinning bone is one of them can be hidden. None lets the garment hide any skin.
    """
    from clothlayer.estimation import vertex_normals

    truth = sequence.body
    assert truth.pose is not None and truth.translation is not None
    verts = body.posed_vertices(truth.shape, truth.pose, truth.translation)
    normals = vertex_normals(verts, body.faces)
    skin = verts + skin_offset * normals
    garment = sequence.clothing
    if resolve:
        garment = replace(garment, vertices=resolve_penetration(
            garment.vertices, verts, normals, clearance=skin_offset))
    g_normals = vertex_normals(garment.vertices, garment.faces)
    dist, idx = cKDTree(garment.vertices[0]).query(verts[0])
    inside = np.einsum("vk,vk->v", verts[0] - garment.vertices[0][idx], g_normals[0][idx]) < 0
    # only skin inside the garment is hidden (a hand hanging beside the trousers stays
    # visible), and inside a garment's normal field only counts near it (an open skirt's
    # plane extends far)
    hidden = inside & ((dist < cover_radius)
                       | ((dist < 0.25)
                          & (verts[0, :, 2] <= garment.vertices[0, :, 2].max())
                          & (verts[0, :, 2] >= garment.vertices[0, :, 2].min())))
    if covers is not None:
        dominant = body.dominant_joints()
        worn_on = np.array([body.joint_names[j] in covers for j in range(body.n_joints)])
        hidden &= worn_on[dominant]
    keep_faces = ~hidden[body.faces].any(axis=1)
    used = np.unique(body.faces[keep_faces])
    remap = -np.ones(body.n_vertices, dtype=np.int64)
    remap[used] = np.arange(len(used))
    faces = np.concatenate([remap[body.faces[keep_faces]], garment.faces + len(used)])
    vertices = np.concatenate([skin[:, used], garment.vertices], axis=1)
    clothing = MeshSequence(vertices, faces, fps=garment.fps, source=f"{sequence.name}+skin")
    return DressedCapture(clothing, truth, verts, np.asarray(body.faces))


def joint_positions(body: AnnyBody, shape: dict[str, float], pose: FloatArray,
                    translation: FloatArray) -> FloatArray:
    """World positions of every bone head, ``(T, J, 3)``."""
    import torch

    m = body.torch_model()
    with torch.no_grad():
        out = m(pose_parameters=body.pose_matrices(pose, translation),
                phenotype_kwargs=dict(zip(body.shape_names, body.shape_vector(shape),
                                          strict=True)))
    return np.asarray(out["bone_poses"][:, :, :3, 3].numpy(), dtype=np.float64)


def capture_like(sequence: Sequence, body: AnnyBody, *, resolve: bool = True,
                 clearance: float = 0.004, n_vertices: int | None = None,
                 template_frame: int | None = 0) -> DressedCapture:
    """The surface a multi-view capture stage would record of a generated sequence.

    One watertight surface with one topology over all frames, as a real capture's template:
    the visual hull of one frame's body and garment, frame 0 by default
    (:func:`clothlayer.capture_surface.visual_hull`), closed at a skirt's hem and fused
    wherever no camera separates two parts, carried to every frame on the body and the
    garment (:func:`clothlayer.capture_surface.bind_template`). Works for any garment whose
    vertices are known on every frame (skinned or simulated).

    Parameters
    ----------
    sequence : Sequence
        A generated sequence with pose and translation; its clothing is the garment alone.
    body : AnnyBody
        The body model of ``sequence.body``.
    resolve : bool
        Push garment vertices inside the body out first (:func:`resolve_penetration`), so a
        template vertex over the garment does not ride on a part of it inside the body.
    clearance : float
        Metres, for ``resolve``.
    n_vertices : int, optional
        Template vertex count (default :data:`clothlayer.capture_surface.TEMPLATE_VERTICES`).
    template_frame : int or None
        The frame the template is carved on and bound to; None picks the frame whose arms
        touch the rest of the actor least (:func:`open_frame`). A real capture's template is
        a scan in a pose of the studio's choosing, arms apart; a hull fuses what touches on
        its frame (arms hanging against the torso, hands in a skinned skirt's bell) and
        cannot follow those parts once they separate, so a frame where they are apart gives
        a template that holds the body on more frames.

    Returns
    -------
    DressedCapture
        ``clothing`` the capture-like surface; ``made`` its hull report and the seconds the
        hull and the binding took.
    """
    import time

    from clothlayer.capture_surface import TEMPLATE_VERTICES, bind_template, visual_hull
    from clothlayer.estimation import vertex_normals

    truth = sequence.body
    assert truth.pose is not None and truth.translation is not None
    verts = body.posed_vertices(truth.shape, truth.pose, truth.translation)
    garment = sequence.clothing
    if resolve:
        garment = replace(garment, vertices=resolve_penetration(
            garment.vertices, verts, vertex_normals(verts, body.faces), clearance=clearance))
    source = np.concatenate([verts, garment.vertices], axis=1)
    source_faces = np.concatenate([np.asarray(body.faces), garment.faces + body.n_vertices])
    start = time.perf_counter()
    if template_frame is None:
        template_frame = open_frame(verts, garment.vertices, body)
    if not 0 <= template_frame < len(source):
        raise ValidationError(f"the template frame must be one of the {len(source)} frames",
                              field="template_frame", value=template_frame)
    template, faces, report = visual_hull(source[template_frame], source_faces,
                                          n_vertices=n_vertices or TEMPLATE_VERTICES)
    hull_s = time.perf_counter() - start
    start = time.perf_counter()
    surface = bind_template(template, faces, source[template_frame],
                            source_faces).pose(source)
    made = {"template_frame": float(template_frame), "cameras": float(report.cameras),
            "marching_cubes_vertices": float(report.marching_cubes_vertices),
            "dropped_share": report.dropped_share, "filled_share": report.filled_share,
            "hull_seconds": hull_s,
            "carry_seconds": time.perf_counter() - start}
    clothing = MeshSequence(surface, faces, fps=garment.fps, source=f"{sequence.name}+hull")
    return DressedCapture(clothing, truth, verts, np.asarray(body.faces), made)


#: Arm vertices closer than this to the rest of the actor count as touching it (a hull
#: fuses gaps of about its margin plus a voxel on either side).
TOUCH_M = 0.03
#: The body parts :func:`open_frame` keeps apart from the rest.
_ARM_PARTS = ("upperarm", "lowerarm", "wrist", "finger", "metacarpal")


def open_frame(body_vertices: FloatArray, garment_vertices: FloatArray, body: AnnyBody) -> int:
    """The frame whose arms touch the rest of the actor least: a template frame.

    Parameters
    ----------
    body_vertices : (T, V, 3) float
    garment_vertices : (T, n, 3) float
    body : AnnyBody

    Returns
    -------
    int
        The frame with the smallest share of arm and hand vertices within :data:`TOUCH_M`
        of the torso, the legs or the garment (the first such frame on a tie).
    """
    names = body.joint_names
    arm = np.array([names[j].startswith(_ARM_PARTS) for j in body.dominant_joints()])
    touching = np.empty(len(body_vertices))
    for t in range(len(body_vertices)):  # one KD-tree per frame
        rest = np.concatenate([body_vertices[t][~arm], garment_vertices[t]])
        dist, _ = cKDTree(rest).query(body_vertices[t][arm], distance_upper_bound=TOUCH_M)
        touching[t] = np.isfinite(dist).mean()
    return int(np.argmin(touching))
