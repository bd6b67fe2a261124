"""Body estimation under clothing: fit Anny inside a clothed mesh sequence (no markers).

A capture stage delivers tracked meshes of a dressed actor and nothing else; the paper needs a
body B_i,k for every frame. This module fits one Anny shape per sequence and a pose and root
translation per frame, by gradient descent through Anny's own forward pass (torch):

- **Initialisation** (automatic): the clothing is expected in the library frame (metres, Z-up:
  see :mod:`clothlayer.units`); the facing comes from the horizontal PCA of the first frame
  (its widest axis is the shoulders, Anny's X): both facings along that axis, each also
  turned by ±20° (:func:`facing_candidates`), upright, and those on the better facing also
  tilted forward by 10°, get a global and a first pose fit without the arms, and the lowest
  loss wins; the root starts at the clothing's horizontal centre with the soles on the
  clothing's lowest point. The winner is refitted from bent legs too (``leg_starts``).
  Then both arms are moved onto the clothing the rest of the body (the straight-legged
  winner's) leaves unexplained, from several start poses (:func:`_place_arms`), and frame
  0's fit keeps them on it, from that winner and from a bent-legged start that scored
  lower, the lower loss winning.
- **Objective** per frame (``_Objective``):

  * *outside*: body vertices outside the clothing, by the signed distance to the nearest
    clothing vertex along its outward normal, with a margin (strong, quadratic); a body
    vertex whose normal disagrees with that clothing vertex's has found the wrong surface
    and is left out of this term and the next, and one the clothing encloses by its
    generalized winding number (libigl) is never outside (under a wide skirt the nearest
    capture vertex can be the hand beside it);
  * *tight*: a saturating (Geman-McClure, σ = 1.5 cm) pull of every body vertex onto the
    nearest clothing point — it touches where the clothing is tight and saturates, so gives
    nothing, under wide clothing;
  * *clothing→body*: a Geman-McClure (σ = 3 cm) distance of every clothing vertex to the
    nearest body vertex — centres limbs in loose sleeves and skirts without inflating them;
  * a pose prior (stiffer for spine and neck), joint limits (bounds on rotation-vector
    components per bone), a weak pull of the phenotypes to Anny's mean, and across frames a
    penalty on the second difference of pose and translation (temporal smoothness).
  * *carry* (after frame 0): a pseudo-Huber pull of every body vertex towards frame 0's fit
    carried by the local rigid motion of the clothing around it (:func:`carry_targets`),
    weighted down where the body is far from the clothing or the fabric does not move
    rigidly.
- **Schedule**: frame 0 (the facing candidates, then the full pose); tracking frame by
  frame from the previous frame with constant-velocity extrapolation and an L-BFGS step
  onto the carried body; then the shape fitted jointly on key
  frames spread over the sequence, a whole-sequence smoothing pass over chunks of frames
  with the temporal term, and a containment pass that refits the chunks whose worst frame
  still pokes out with a stronger outside penalty (and the temporal term as much stronger,
  ``contain_temporal_scale``). Every Adam stage hands on the lowest-loss
  iterate it saw, not its last one (the objective is piecewise in its correspondences, and
  Adam started at a good point can climb out of it).

The loops here run over optimisation iterations and over tracked frames (each frame starts
from the last): both inherent. Everything inside an iteration is batched over frames and
vertices.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from clothlayer.body.anny_model import AnnyBody
from clothlayer.errors import ValidationError
from clothlayer.features import moving_average
from clothlayer.sequence import BodySequence, MeshSequence
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: Bones fitted (the rest keep Anny's standard pose): the ones that move a body's silhouette.
FITTED_BONES = (
    "root", "spine05", "spine03", "spine01", "neck01", "neck02", "head",
    "upperleg01.L", "lowerleg01.L", "foot.L", "upperleg01.R", "lowerleg01.R", "foot.R",
    "clavicle.L", "upperarm01.L", "lowerarm01.L", "wrist.L",
    "clavicle.R", "upperarm01.R", "lowerarm01.R", "wrist.R",
)

#: Rotation-vector component bounds (radians) per bone: (low xyz, high xyz). Read off Anny's
#: local-ref axes (world-aligned): X bends in the sagittal plane (negative swings a thigh
#: forward, positive bends a knee), Y rolls about the forward axis, Z twists about the vertical.
#: They admit every frame of the CMU clips in ``../shared/data/motion`` retargeted onto Anny
#: (tested): real motion reaches clavicles at ±0.59 rad (the clips' rest offset) and forearm
#: rolls past ±1.2 rad.
JOINT_LIMITS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "spine05": ((-0.5, -0.3, -0.4), (0.75, 0.3, 0.4)),
    "spine03": ((-0.5, -0.3, -0.4), (0.4, 0.3, 0.4)),
    "spine01": ((-0.5, -0.3, -0.4), (0.4, 0.3, 0.4)),
    "neck01": ((-0.6, -0.4, -0.8), (0.6, 0.4, 0.8)),
    "neck02": ((-0.9, -0.4, -0.8), (0.9, 0.4, 0.8)),
    "head": ((-0.6, -0.4, -0.8), (0.6, 0.4, 0.8)),
    "upperleg01.L": ((-2.0, -0.65, -0.7), (0.8, 0.9, 0.7)),
    "upperleg01.R": ((-2.0, -0.9, -0.7), (0.8, 0.65, 0.7)),
    "lowerleg01.L": ((-0.2, -0.15, -0.3), (2.5, 0.15, 0.3)),
    "lowerleg01.R": ((-0.2, -0.15, -0.3), (2.5, 0.15, 0.3)),
    "foot.L": ((-1.1, -0.6, -1.1), (0.9, 0.6, 0.7)),
    "foot.R": ((-1.1, -0.6, -1.1), (0.9, 0.6, 0.7)),
    "clavicle.L": ((-0.4, -0.75, -0.4), (0.4, 0.4, 0.4)),
    "clavicle.R": ((-0.4, -0.4, -0.4), (0.4, 0.75, 0.4)),
    "upperarm01.L": ((-2.0, -1.5, -1.7), (2.0, 1.75, 1.5)),
    "upperarm01.R": ((-2.0, -1.75, -1.5), (2.0, 1.5, 1.7)),
    "lowerarm01.L": ((-2.5, -1.5, -1.5), (0.6, 0.6, 1.5)),
    "lowerarm01.R": ((-2.5, -0.6, -1.5), (0.6, 1.5, 1.5)),
    "wrist.L": ((-1.4, -1.4, -1.4), (1.4, 1.4, 1.4)),
    "wrist.R": ((-1.4, -1.4, -1.4), (1.4, 1.4, 1.4)),
}

#: Pose-prior weight per bone (spine and neck stiffer: they otherwise absorb fitting error).
_PRIOR_WEIGHT = {"spine05": 4.0, "spine03": 4.0, "spine01": 4.0, "neck01": 3.0, "neck02": 3.0,
                 "head": 3.0,
                 "clavicle.L": 4.0, "clavicle.R": 4.0, "wrist.L": 1.0, "wrist.R": 1.0}

#: Vertices whose dominant skinning bone starts with one of these belong to an arm (its side
#: is the bone name's last letter); :func:`_place_arms` fits them apart from the rest.
_ARM_BONES = ("clavicle", "shoulder", "upperarm", "lowerarm", "wrist", "finger", "metacarpal")
#: The arm placement covers clothing above the hips less this share of the body's height
#: (mid-thigh: a hanging hand, not a skirt's hem).
_ARM_FLOOR = 0.15
#: The bones :func:`_place_arms` moves, per side.
_ARM_FITTED = ("clavicle", "upperarm01", "lowerarm01", "wrist")
#: Starts of the arm placement (``arm_starts``): the direction of the upper arm and of the
#: forearm in the chest's frame, (outward, forward, up), both arms alike; None keeps the
#: arms as the facing fit left them (the rest pose's A).
_ARM_STARTS: dict[str, tuple[tuple[float, float, float], ...] | None] = {
    "as fitted": None,
    "hanging": ((0.2, 0.0, -1.0), (0.1, 0.1, -1.0)),
    "forearm forward": ((0.15, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "forearm across": ((0.15, 0.2, -1.0), (-1.0, 1.0, 0.0)),
    "reaching": ((0.0, 1.0, 0.0), (0.0, 1.0, 0.0)),
    "out": ((1.0, 0.0, 0.3), (1.0, 0.0, 0.3)),
}
#: Starts of the legs (``leg_starts``): the X component (a bend about the hip's and the
#: knee's sideways axis) of each thigh's and shin's rotation vector, (left, right); a
#: negative thigh value swings the knee forward, a positive shin value bends the knee.
_LEG_STARTS: dict[str, dict[str, tuple[float, float]]] = {
    "knees bent": {"upperleg01": (-0.3, -0.3), "lowerleg01": (0.4, 0.4)},
    "left stride": {"upperleg01": (-0.4, 0.2), "lowerleg01": (0.3, 0.2)},
    "right stride": {"upperleg01": (0.2, -0.4), "lowerleg01": (0.2, 0.3)},
}

#: A body vertex further than this outside the clothing counts as "outside" in the report.
OUTSIDE_REPORT_M = 0.005
#: A point whose generalized winding number with respect to the clothing exceeds this is
#: enclosed by it (:func:`winding_inside`; ``EstimationOptions.winding_inside``).
WINDING_INSIDE = 0.5


@dataclass(frozen=True)
class EstimationOptions:
    """Hyper-parameters of :func:`estimate_body` (stored untouched).

    Attributes
    ----------
    init_iterations : int
        Adam steps on frame 0 per yaw candidate (global pose and shape), then the full pose.
    track_iterations : int
        Adam steps per tracked frame.
    refine_iterations : int
        Adam steps of the key-frame shape fit and of each smoothing chunk.
    key_frames : int
        Frames the shape is fitted on jointly.
    chunk : int
        Frames per chunk of the smoothing pass.
    learning_rate : float
    margin : float
        Metres the body keeps inside the clothing.
    weights : dict of str to float
        Weights of the terms ``outside``, ``tight``, ``cloth``, ``prior``, ``limits``,
        ``temporal``, ``shape``, ``carry`` (see ``carry_neighbours``).
    threads : int
        torch threads (the machines are shared).
    hand_weight : float
        Weight of hand vertices in the body-side terms: captured hands are blobs that
        Anny's spread fingers poke out of (FACTS), so they count 10 % by default; 1 for
        data whose hands are modelled (synthetic captures).
    nn_every : int
        Iterations between refreshes of the nearest-neighbour correspondences (1: every
        iteration). The KD-tree queries dominate an iteration at 13.7k body vertices, and
        the correspondences barely move within a few Adam steps.
    anchor_iterations : int
        L-BFGS steps per tracked frame before the Adam steps (0: off), onto the carried body
        (``carry_neighbours``) or, with the carry term off, onto *anchors*: at frame 0 every
        body vertex near the clothing is embedded in it (nearest clothing vertex and the
        offset along its normal). The capture keeps the same vertices on the same fabric, so
        either follows fast limbs that Adam alone loses (FACTS: crane's knee lift).
    anchor_sigma : float
        Metres: body vertices within about this distance of the clothing at frame 0 carry
        the anchors (Gaussian weight), so loose regions do not drag the body (carry off).
    track_learning_rate : float, optional
        Adam rate of the tracked frames (None: ``learning_rate``). After the anchor step a
        frame is already placed: Adam's first steps move every parameter by about the rate
        whatever its gradient, so a few steps at the full rate add pose jitter.
    smooth_learning_rate : float, optional
        Adam rate of the smoothing pass (default ``learning_rate / 2``).
    extent_gap : float
        Metres the body may stay below the clothing's top and above its bottom, for the
        optional ``extent`` weight (off unless ``weights["extent"]`` > 0): without it the
        outside penalty shrinks the shape (crane: a 1.57 m body in a 1.81 m capture).
    contain_iterations : int
        Adam steps of the containment pass (0: off): after smoothing, every chunk holding a
        frame with more than ``contain_target`` of its body outside is refitted with the
        outside penalty ``contain_scale`` times stronger (the temporal term kept), for up to
        ``contain_rounds`` rounds. Tracking drifts a little over a sequence (the head and the
        feet under a skirt); this pulls the worst frames back in.
    contain_target : float
        Fraction of non-hand body vertices more than 5 mm outside that triggers the pass.
    contain_scale : float
    contain_rounds : int
    contain_temporal_scale : float
        Multiplier of the temporal term's weight during the containment pass. At 1 the pass
        weighs the outside penalty ``contain_scale`` times as much against an unchanged
        smoothness term, and each frame of a refitted chunk moves on its own again: on crane
        the pass refits every chunk and undid most of ``lowpass_frames``' smoothing. At
        ``contain_scale`` the two keep their balance.
    init_yaw_offsets : tuple of float
        Degrees: each of the two facings is tried turned by each of these
        (:func:`facing_candidates`); every candidate costs a frame-0 global and pose fit.
        The clothing's widest axis sits 10-25 degrees off the root's facing in a walk or a
        motion-capture pose (arms, spine twist), and a fit started that far off can stay
        there (known-truth report).
    init_pitches : tuple of float
        Degrees: the facing candidates are started with the root tilted forward by the
        first of these (0: upright) on both facings, and by each further one on the facing
        that won so far only (``2 * len(init_yaw_offsets)`` candidates, then
        ``len(init_yaw_offsets)`` per further pitch; in the known-truth report the losing
        facing's candidates scored 7.6-30.7 against the winning one's 0.9-11.9, separated on
        every sequence). The pose fit that follows frees the root, but the
        start decides the basin the arms end in: motion-capture retargets stand with the
        pelvis tilted forward and the spine bent back (CMU 131: root pitch 0.18 rad), and
        from an upright start the fit bends the spine instead.
    normal_check : bool
        Drop a body vertex from the outside and tight terms while its outward normal and its
        nearest clothing vertex's disagree (it found the wrong surface, e.g. the inner side
        of a forearm held against the chest, and would count as outside).
    arm_iterations : int
        Adam steps of the arm placement at frame 0, from each start (0: off, and the facing
        candidates are
        fitted with the arms). On: the facing candidates are fitted without the arm vertices
        in the body-side terms, then both arms are moved together to cover the clothing the
        rest of the body leaves unexplained (:func:`_place_arms`). From the rest pose's A the
        outside penalty pushes hanging or bent arms into the torso, where nothing sees them
        (known-truth report, the shirt under CMU clip 131_01: 82.8 mm before the placement
        and the capture fix that came with it, 29.9 with one arm per side of the body, 16.5
        with both arms together, 9.6 from several starts with ``arm_inside`` and
        ``arm_keep``).
    arm_sigma : float
        Metres: scale of the saturating distance the arm placement minimises.
    arm_back : float
        Weight of the arm placement's pull of every arm vertex towards the clothing it is
        placed on (0: off, the arm only has to reach it; see :func:`_place_arms`).
    arm_starts : bool
        Run the arm placement from several start poses (hanging, forearm forward or across
        the belly, reaching, out to the side, and as fitted) and keep for each arm the best
        (:func:`_place_arms`); off: from the pose the facing fit left, only. Each start costs
        one placement.
    arm_inside : float
        Weight of a last placement stage (half the steps) that also pulls the arm vertices
        inside the clothing they are placed on (0: no such stage). The placed arms reached
        their clothing but stuck out of it, and the next stage's outside penalty pulled them
        into the torso rather than back into their sleeves.
    arm_keep : float
        Weight, in frame 0's fit after the placement, of the placement's cover term (the
        placed clothing's distance to the nearest arm vertex): the outside penalty may push
        the arms in, but not off the clothing they were placed on (0: off).
    arm_shrugs : tuple of float
        Degrees: every start of the arm placement is also run with both clavicles turned so
        that the shoulder joint lies this far above the clavicle's head, straight out in the
        chest's frame, and each arm keeps the start that scores lowest (each costs one
        placement per start; empty: the clavicles as the facing fit left them). That fit
        leaves the arm vertices out, so the clavicles end wherever the clothing term dragged
        them, and the placement does not lift a dropped shoulder by 7 cm (known truth,
        male_worksuit01 under CMU clip 131_01: Anny's rest clavicle falls 8 degrees, the
        retargeted clip's rises 25, the facing fit's fell further; the right upper arm ended
        71 mm from the truth from every arm start, 15 mm from a shrug of 25 degrees, which
        the placement's own score preferred, 0.276 against 0.329).
    carry_neighbours : int
        Clothing vertices per body vertex whose rigid motion carries it (the *carry* term,
        weight ``weights["carry"]``, 0: off): after frame 0's fit every body vertex is
        moved, frame by frame, by the rigid motion (Kabsch) of its nearest clothing vertices
        at frame 0, and the later stages pull it towards that target
        (:func:`carry_targets`); the tracking's L-BFGS step fits the pose to these targets.
        The capture keeps its vertices on the same fabric, so frame 0's fit travels with the
        clothing instead of each frame being found again from the last (known-truth report,
        female_casualsuit01 / 131_01: frame 0 17.4 mm, frames 1.. 33.0 with the anchors alone,
        14.6 / 15.9 with this; the tight sequences under the CMU clips 28.1 -> 22.1 mm).
    carry_sigma : float
        Metres: a body vertex's carry weight falls off as ``exp(-(d / sigma)^2)`` with its
        distance d to the clothing at frame 0 (a leg under a skirt does not move with it).
    carry_rigid : float
        Metres: ... and as ``exp(-(r / carry_rigid)^2)`` with the RMS residual r of its
        neighbours' rigid fit on that frame (fabric that folds or slides carries nothing).
    frame0_learning_rate : float
        Adam rate of frame 0's pose in the fit that follows the facing and the arm
        placement; half of it while the shape is fitted after that (the shape keeps
        ``learning_rate``). Adam moves every parameter by about its rate per step whatever
        its gradient, so at the full rate a placed forearm and hand, whose terms weigh
        little, wander off for a small drop in loss (known truth, female_casualsuit01 under
        131_01, frame 0: hands 40 mm from the truth after the placement, 63 mm after this
        fit at the full rate, 25 mm at 0.01; with 200 placement steps 30 -> 294 mm). At 0.01
        the right forearm and hand of male_worksuit01 under 131_01 still went from 6 and 29
        mm after the placement to 54 and 66 (33 and 27 at 0.004), although the true pose
        scores lower than where the fit ended (0.96 against 1.15): the sequence 20.0 -> 13.8
        mm at 0.005, the tight known-truth sequences 12.7 -> 11.6 mm on average.
    winding_inside : float
        A body vertex whose generalized winding number with respect to the clothing mesh
        (libigl's fast winding number, at every correspondence refresh) exceeds this is
        inside the clothing whatever its nearest clothing vertex's normal says: it never
        counts as outside, in the objective and in the report. Under a wide skirt the
        nearest capture vertex of a hidden thigh can be a fingertip of the hand beside the
        skirt, 5-17 cm away, whose outward normal puts the thigh outside the hand (known
        truth, skirt under CMU clip 131_01: every one of the true body's 19-46 vertices
        outside by that test). 0 turns the check off.
    leg_twist_prior : float
        Multiplier of the pose prior's weight on the legs' twist (the Z component of the
        thighs', shins' and feet's rotation vectors, about the vertical at rest). A leg's
        silhouette looks the same however it is twisted, so the data barely see it: the fit
        twisted a stepping leg by 1.2 rad in all and bent its knee sideways instead of
        lifting the thigh (known truth, male_casualsuit01 under CMU clip 131_02: feet 94 mm
        from the truth, the left one's toes 18 cm).
    lowpass_frames : int
        Frames of a centred moving average of every pose and translation after the
        smoothing pass (0 or 1: off); the containment pass then pulls back in what it
        moved out. On a real capture the per-frame fits jitter more than the clothing does
        (crane: 13.2 against 9.0 mm mean second difference), and the regression from motion
        learns the jitter: with the body averaged over 5 frames after the fact crane's
        E_pred fell from 5.79 to 4.31 mm, PCA-40 from 2.90 to 2.45 (crane report, 00444d4).
        Here, before the containment pass, most of it is undone on crane: the averaged body
        poked out (worst frame 19.0 % outside), the pass refitted every chunk, and the
        body's jitter went 13.24 -> 13.04 mm only (E_pred 5.47 with this and
        ``frame0_learning_rate``'s change together; 28bb2e0). It blurs real motion too: on
        the known-truth captures, which have no capture noise, the tight sequences' mean
        body error rose from 11.6 to 12.4 mm.
    leg_starts : bool
        Refit the winning facing candidate from a few bent-leg starts (knees bent, a stride
        either way, :data:`_LEG_STARTS`); when one scores lower, frame 0's fit also runs from
        it (its root, torso and legs with the arms placed on the straight-legged winner) and
        the lower loss of the two wins. CMU's walks step with bent knees, and from straight
        legs male_worksuit01 / 131_02 kept its legs 43 mm and its feet 77 mm from the truth
        (the sequence 22.1 mm; 12.9 with this). Placing the arms on the bent start's own
        torso instead moved the arm placement's targets (904 clothing vertices instead of
        952 on male_worksuit01 / 131_01) and its left hand 69 mm off, and the tracking then
        lost that hand as it dropped 25 cm in 10 frames: 34.4 mm against 13.8 (15.8 with
        this).
    """

    init_iterations: int = 120
    track_iterations: int = 50
    refine_iterations: int = 150
    key_frames: int = 8
    chunk: int = 24
    learning_rate: float = 0.03
    margin: float = 0.003
    weights: dict[str, float] = field(default_factory=lambda: {
        "outside": 80.0, "tight": 1.0, "cloth": 1.0, "prior": 0.02, "limits": 50.0,
        "temporal": 5.0, "shape": 0.01, "carry": 5.0,
    })
    threads: int = 2
    hand_weight: float = 0.1
    nn_every: int = 1
    anchor_iterations: int = 20
    anchor_sigma: float = 0.015
    track_learning_rate: float | None = 0.01
    smooth_learning_rate: float | None = None
    extent_gap: float = 0.03
    contain_iterations: int = 40
    contain_target: float = 0.01
    contain_scale: float = 4.0
    contain_rounds: int = 2
    contain_temporal_scale: float = 4.0
    init_yaw_offsets: tuple[float, ...] = (-20.0, 0.0, 20.0)
    init_pitches: tuple[float, ...] = (0.0, 10.0)
    normal_check: bool = True
    arm_iterations: int = 100
    arm_sigma: float = 0.08
    arm_back: float = 1.0
    arm_starts: bool = True
    arm_inside: float = 1.0
    arm_keep: float = 30.0
    arm_shrugs: tuple[float, ...] = (25.0,)
    carry_neighbours: int = 12
    carry_sigma: float = 0.04
    carry_rigid: float = 0.01
    frame0_learning_rate: float = 0.005
    winding_inside: float = WINDING_INSIDE
    leg_twist_prior: float = 50.0
    lowpass_frames: int = 5
    leg_starts: bool = True


@dataclass(frozen=True)
class BodyEstimate:
    """The fitted body and how well it sits inside the clothing.

    Attributes
    ----------
    body : BodySequence
        One shape, a pose and translation per frame, on the fitted body model.
    vertices : (T, V, 3) float64
        The posed body meshes.
    outside_fraction : (T,) float64
        Per frame, the fraction of non-hand body vertices more than 5 mm outside the
        clothing (hands are left out: Anny's fingers are not fitted).
    outside_max_mm : (T,) float64
        Per frame, the furthest a non-hand body vertex pokes out of the clothing, mm.
    yaw : float
        The facing found at initialisation, radians about Z.
    seconds : float
        Wall time of the fit.
    log : list of str
        What the estimation did, for the job log.
    frame0_stages : dict of str to (V, 3) float64
        Frame 0's body after each stage of the initialisation, in order: ``facing`` (the
        winning facing candidate's global and first pose fit), ``arms placed`` (after
        :func:`_place_arms`; absent when it is off) and ``frame 0 fitted`` (full outside
        penalty, shape freed), for diagnosis against a known truth. The final frame 0 is
        ``vertices[0]``.
    stage_seconds : dict of str to float
        Wall time of the stages ``init`` (facing candidates), ``arms`` (the arm placement),
        ``frame 0``, ``tracking``, ``shape``, ``smoothing`` and ``containment``.
    """

    body: BodySequence
    vertices: FloatArray
    outside_fraction: FloatArray
    outside_max_mm: FloatArray
    yaw: float
    seconds: float
    log: list[str]
    frame0_stages: dict[str, FloatArray] = field(default_factory=dict)
    stage_seconds: dict[str, float] = field(default_factory=dict)


def vertex_normals(vertices: FloatArray, faces: IntArray) -> FloatArray:
    """Outward unit vertex normals of every frame, oriented per connected component.

    Normals are area-weighted face normals summed at vertices. Each connected component is
    flipped if its normals point, on average, towards its own centroid, so open garments
    (skirts) and meshes with inward winding both come out pointing outward.

    Parameters
    ----------
    vertices : (T, n, 3) float
    faces : (F, 3) int

    Returns
    -------
    (T, n, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[:, faces]  # (T, F, 3, 3)
    fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    n_v = v.shape[1]
    scatter = sparse.csr_matrix(
        (np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))),
        shape=(n_v, len(faces)))
    vn = np.stack([scatter @ fn[t] for t in range(len(v))])  # frames: a handful of products
    # orientation per component, decided on frame 0
    adj = sparse.csr_matrix((np.ones(faces.size * 2),
                             (np.r_[faces[:, 0], faces[:, 1], faces[:, 2],
                                    faces[:, 1], faces[:, 2], faces[:, 0]],
                              np.r_[faces[:, 1], faces[:, 2], faces[:, 0],
                                    faces[:, 0], faces[:, 1], faces[:, 2]])),
                            shape=(n_v, n_v))
    n_comp, label = connected_components(adj, directed=False)
    counts = np.bincount(label, minlength=n_comp).astype(np.float64)
    sums = np.stack([np.bincount(label, v[0, :, k], n_comp) for k in range(3)], 1)
    centroid = sums / np.maximum(counts, 1)[:, None]
    outward = np.einsum("nk,nk->n", v[0] - centroid[label], vn[0])
    sign = np.where(np.bincount(label, outward, n_comp) < 0, -1.0, 1.0)
    vn *= sign[label][None, :, None]
    return np.asarray(vn / np.maximum(np.linalg.norm(vn, axis=-1, keepdims=True), 1e-12))


def facing_candidates(points: FloatArray, offsets_deg: tuple[float, ...] = (0.0,),
                      ) -> FloatArray:
    """Root yaws (radians, in (-pi, pi]) a body inside ``points`` may face.

    The widest horizontal axis of a standing person is the shoulders (Anny's X at yaw 0): a
    body turned by yaw ``a`` about Z has it at angle ``a`` modulo pi, so its facing is ``a``
    or ``a + pi``. The axis can sit 10-15 degrees off the shoulders (arms, a skirt's hem),
    so each facing is also tried turned by ``offsets_deg``.

    Parameters
    ----------
    points : (n, 3) float
        One frame of the clothing, Z-up.
    offsets_deg : tuple of float
        Turns tried around each of the two facings, degrees (0 is the axis itself).

    Returns
    -------
    (2 * len(offsets_deg),) float64
        Both facings for the first offset, then both for the next, and so on.
    """
    xy = points[:, :2] - points[:, :2].mean(0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    wide = vecs[:, -1]
    axis = float(np.arctan2(wide[1], wide[0]))
    yaws = np.array([axis + np.radians(d) + flip for d in offsets_deg for flip in (0.0, np.pi)])
    return np.asarray(np.pi - np.mod(np.pi - yaws, 2 * np.pi))


def root_start(yaw: float, pitch_deg: float) -> FloatArray:
    """The root rotation of a facing candidate: turned by ``yaw`` about Z, then tilted
    forward by ``pitch_deg`` about the turned body's X (Anny faces -Y at rest).

    Parameters
    ----------
    yaw : float
        Radians (:func:`facing_candidates`).
    pitch_deg : float
        Degrees, positive forward (``EstimationOptions.init_pitches``).

    Returns
    -------
    (3,) float64
        A rotation vector (``(0, 0, yaw)`` when upright).
    """
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_euler("ZX", [yaw, np.radians(pitch_deg)]).as_rotvec(),
                      dtype=np.float64)


class _Objective:
    """The fitting objective over a batch of frames (see the module docstring)."""

    def __init__(self, body: AnnyBody, clothing: FloatArray, normals: FloatArray,
                 options: EstimationOptions, vertex_weight: FloatArray,
                 faces: IntArray | None = None) -> None:
        import torch

        self.torch = torch
        self.body = body
        self.model = body.torch_model()
        self.options = options
        from scipy.spatial import cKDTree

        #: The clothing's triangles, for the winding check (``winding_inside``); None: off.
        self.cloth_faces = (np.ascontiguousarray(faces, dtype=np.int64)
                            if faces is not None and options.winding_inside > 0 else None)
        self.cloth_np = np.ascontiguousarray(clothing, dtype=np.float64)
        self.cloth = torch.from_numpy(self.cloth_np)  # (T, n, 3)
        self.trees = [cKDTree(c) for c in self.cloth_np]
        self.normals = torch.from_numpy(np.ascontiguousarray(normals))
        self.vertex_weight = torch.from_numpy(vertex_weight)
        names = body.joint_names
        self.bones = [names.index(b) for b in FITTED_BONES if b in names]
        low = np.full((len(self.bones), 3), -np.pi)
        high = np.full((len(self.bones), 3), np.pi)
        prior = np.ones(len(self.bones))
        for k, j in enumerate(self.bones):
            name = names[j]
            if name in JOINT_LIMITS:
                low[k], high[k] = JOINT_LIMITS[name]
            prior[k] = _PRIOR_WEIGHT.get(name, 1.0)
        prior = prior[:, None].repeat(3, 1)  # (J', 3): per rotation-vector component
        legs = [k for k, j in enumerate(self.bones)
                if names[j].startswith(("upperleg", "lowerleg", "foot"))]
        prior[legs, 2] *= options.leg_twist_prior  # Z twists about the vertical
        # the root's orientation is free: no prior, and no bounds (a rotation vector past pi
        # is still a rotation, and a facing near 180 degrees must be able to cross it)
        prior[0] = 0.0
        low[0], high[0] = -1e6, 1e6
        self.low = torch.from_numpy(low)
        self.high = torch.from_numpy(high)
        self.prior = torch.from_numpy(prior)
        self.n_joints = body.n_joints
        #: Scales the outside penalty: kept low while the body is still being placed, so a
        #: badly placed start does not shrink it into the clothing (FACTS, dresses).
        self.outside_scale = 1.0
        #: Scales the temporal term (the containment pass, ``contain_temporal_scale``).
        self.temporal_scale = 1.0
        self.bone_index = torch.tensor(self.bones)
        self.root_index = torch.tensor([0])
        self.dense_weights = torch.from_numpy(body.skinning_weights.toarray())
        self.faces = torch.from_numpy(np.asarray(body.faces, dtype=np.int64))
        #: +1 or -1: makes the body's face winding give outward normals (as
        #: :func:`vertex_normals` orients them on the rest pose)
        self.normal_sign = 1.0
        rest_v = body.posed_vertices({}, *body.zero_pose(1))
        wound = self.body_normals(torch.from_numpy(rest_v))[0].numpy()
        outward = vertex_normals(rest_v, body.faces)[0]
        self.normal_sign = float(np.sign(np.einsum("vk,vk->", wound, outward)) or 1.0)
        #: Frame 0's arm targets ``(n, 3)`` and the arm vertices ``(A,)`` while frame 0 is
        #: fitted after the arm placement (``arm_keep``), else None.
        self.arm_targets: tuple[Any, Any] | None = None
        #: Carried targets ``(T, V, 3)`` and their weights ``(T, V)`` once frame 0 is fitted
        #: (:func:`carry_targets`), else None.
        self.carry: tuple[Any, Any] | None = None
        #: Cached correspondences ``(frames key, uses, result)``; reset by each optimiser run.
        self.nn_cache: tuple[tuple[int, ...], int, tuple[Any, Any, Any]] | None = None

    def body_normals(self, verts: Any) -> Any:
        """Outward unit vertex normals ``(B, V, 3)`` of posed body vertices (no gradient)."""
        torch = self.torch
        with torch.no_grad():
            f = self.faces
            tri = verts[:, f]  # (B, F, 3, 3)
            fn = torch.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0], dim=-1)
            vn = torch.zeros_like(verts).index_add_(1, f.reshape(-1),
                                                    fn.repeat_interleave(3, dim=1))
            vn = vn * self.normal_sign
            return vn / vn.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def shape_dict(self, logits: Any) -> dict[str, Any]:
        """Phenotypes in (0, 1) from unconstrained logits (one shape for every frame)."""
        values = self.torch.sigmoid(logits)
        return {n: values[i : i + 1] for i, n in enumerate(self.body.shape_names)}

    def rest(self, logits: Any) -> tuple[Any, Any]:
        """Rest vertices ``(1, V, 3)`` and rest bone poses ``(1, J, 4, 4)`` of a shape.

        Anny's rest model (blend shapes and a Procrustes fit of the bone frames) costs more
        than posing a batch of frames, so stages with a fixed shape compute it once.
        """
        torch = self.torch
        m = self.model
        identity = torch.eye(4, dtype=torch.float64).repeat(1, self.n_joints, 1, 1)
        _, pheno, local, facial = m.get_tensor_inputs(identity, self.shape_dict(logits),
                                                      None, None)
        coeffs = m._get_phenotype_blendshape_coefficients(pheno, local, facial)
        out = m.get_rest_model(coeffs)
        return out["rest_vertices"], out["rest_bone_poses"]

    def bone_transforms(self, pose: Any, trans: Any, rest: tuple[Any, Any]) -> tuple[Any, Any]:
        """Skinning transforms and posed bone frames, ``(B, J, 4, 4)`` each, for fitted-bone
        rotation vectors ``(B, J', 3)`` and root translations ``(B, 3)``."""
        import roma

        torch = self.torch
        b = pose.shape[0]
        full = torch.zeros((b, self.n_joints, 3), dtype=torch.float64)
        full = full.index_copy(1, self.bone_index, pose)
        rot = roma.rotvec_to_rotmat(full)
        col = torch.zeros((b, self.n_joints, 3, 1), dtype=torch.float64)
        col = col.index_copy(1, self.root_index, trans[:, None, :, None])
        bottom = torch.zeros((b, self.n_joints, 1, 4), dtype=torch.float64)
        bottom[..., 0, 3] = 1.0
        mats = torch.cat([torch.cat([rot, col], -1), bottom], -2)
        return self.model.get_bone_transforms(mats, rest[1])  # type: ignore[no-any-return]

    def vertices(self, pose: Any, trans: Any, rest: tuple[Any, Any]) -> Any:
        """Posed body vertices ``(B, V, 3)`` for fitted-bone rotation vectors ``(B, J', 3)``.

        Linear blend skinning as one product with the dense (V, J) weights (FACTS: 75x
        faster than a gather of per-vertex transforms).
        """
        b = pose.shape[0]
        transforms, _ = self.bone_transforms(pose, trans, rest)
        rest_v = rest[0]
        blended = (self.dense_weights @ transforms[..., :3, :].reshape(b, self.n_joints, 12))
        blended = blended.reshape(b, -1, 3, 4)
        return (blended[..., :3] @ rest_v[0][None, :, :, None])[..., 0] + blended[..., 3]

    def _nearest(self, frames: IntArray, verts: FloatArray) -> tuple[Any, Any, Any]:
        """Nearest clothing vertex of each body vertex and nearest body vertex of each
        clothing vertex, ``(B, V)`` and ``(B, n)`` (KD-trees; the clothing's are built once),
        and whether each body vertex may count as outside, ``(B, V)`` (False where its
        winding number says it is inside the clothing, ``winding_inside``)."""
        from scipy.spatial import cKDTree

        nb = np.empty(verts.shape[:2], dtype=np.int64)
        nc = np.empty((len(frames), self.cloth.shape[1]), dtype=np.int64)
        may_out = np.ones(verts.shape[:2])
        for i, k in enumerate(frames):  # frames of the batch: a handful of tree queries
            nb[i] = self.trees[int(k)].query(verts[i])[1]
            nc[i] = cKDTree(verts[i]).query(self.cloth_np[int(k)])[1]
            if self.cloth_faces is not None:
                may_out[i] = ~winding_inside(self.cloth_np[int(k)], self.cloth_faces,
                                             verts[i], self.options.winding_inside)
        return (self.torch.from_numpy(nb), self.torch.from_numpy(nc),
                self.torch.from_numpy(may_out))

    def _frame_terms(self, frames: IntArray, pose: Any, trans: Any,
                     rest: tuple[Any, Any]) -> dict[str, Any]:
        """The per-frame terms of the objective, each ``(B,)`` (unweighted)."""
        torch = self.torch
        o = self.options
        verts = self.vertices(pose, trans, rest)  # (B, V, 3)
        cloth = self.cloth[frames]
        normals = self.normals[frames]
        key = tuple(int(k) for k in frames)
        if (self.nn_cache is not None and self.nn_cache[0] == key
                and self.nn_cache[1] < o.nn_every):
            nn_body, nn_cloth, may_out = self.nn_cache[2]
            self.nn_cache = (key, self.nn_cache[1] + 1, self.nn_cache[2])
        else:
            nn_body, nn_cloth, may_out = self._nearest(frames, verts.detach().numpy())
            self.nn_cache = (key, 1, (nn_body, nn_cloth, may_out))
        c_at = torch.gather(cloth, 1, nn_body[..., None].expand(-1, -1, 3))
        n_at = torch.gather(normals, 1, nn_body[..., None].expand(-1, -1, 3))
        signed = ((verts - c_at) * n_at).sum(-1)  # > 0 outside
        outside = torch.relu(signed + o.margin) / 0.01
        d_b = ((verts - c_at) ** 2).sum(-1)
        body_w = self.vertex_weight
        if o.normal_check:
            # a body vertex whose nearest clothing point faces the other way has found the
            # wrong surface (a chest vertex under a forearm held across it): it neither
            # counts as outside nor pulls
            agree = (self.body_normals(verts) * n_at).sum(-1) > 0
            body_w = body_w * agree.to(verts.dtype)
        b_at = torch.gather(verts, 1, nn_cloth[..., None].expand(-1, -1, 3))
        d_c = ((cloth - b_at) ** 2).sum(-1)
        terms = {
            "outside": (body_w * may_out * outside**2).mean(1),
            "tight": (body_w * d_b / (d_b + 0.015**2)).mean(1),
            "cloth": (d_c / (d_c + 0.03**2)).mean(1),
            "prior": (self.prior[None] * pose**2).sum((1, 2)),
            "limits": ((torch.relu(pose - self.high) + torch.relu(self.low - pose)) ** 2
                       ).sum((1, 2)),
        }
        if self.arm_targets is not None and o.arm_keep > 0:
            from scipy.spatial import cKDTree

            goal, arm = self.arm_targets
            va = verts[:, arm]
            near = torch.from_numpy(np.stack([cKDTree(x).query(goal.numpy())[1]
                                              for x in va.detach().numpy()]))
            d2 = ((goal[None] - torch.gather(va, 1, near[..., None].expand(-1, -1, 3))) ** 2
                  ).sum(-1)
            terms["arms"] = (d2 / (d2 + o.arm_sigma**2)).mean(1)
        if self.carry is not None:  # set only while its weight is > 0
            goal, cw = self.carry[0][frames], self.carry[1][frames]
            d2 = ((verts - goal) ** 2).sum(-1)
            # pseudo-Huber (1 cm): linear far away, so a limb carried far still comes back
            terms["carry"] = ((cw * (torch.sqrt(1 + d2 / 0.01**2) - 1)).sum(1)
                              / cw.sum(1).clamp_min(1e-9))
        # extent: the body reaches to within a few cm of the clothing's top (head, hair) and
        # bottom (soles); the saturating terms give no pull once the body is too short
        if o.weights.get("extent", 0.0) > 0:
            top = cloth[..., 2].amax(1) - o.extent_gap
            bottom = cloth[..., 2].amin(1) + o.extent_gap
            terms["extent"] = (torch.relu(top - verts[..., 2].amax(1)) ** 2
                               + torch.relu(verts[..., 2].amin(1) - bottom) ** 2) / 0.01**2
        return terms

    def __call__(self, frames: IntArray, pose: Any, trans: Any, logits: Any,
                 rest: tuple[Any, Any], *, fixed_before: tuple[Any, Any] | None = None,
                 temporal: bool = True) -> tuple[Any, dict[str, float]]:
        """Total loss of frames ``frames`` and its terms (floats, for logs).

        ``temporal=False`` drops the smoothness term: for batches of frames that are not
        consecutive (the key frames of the shape fit), whose second differences are motion.
        """
        torch = self.torch
        w = self.options.weights
        means = {k: v.mean() for k, v in self._frame_terms(frames, pose, trans, rest).items()}
        e_shape = ((torch.sigmoid(logits) - 0.5) ** 2).sum()
        e_temp = torch.zeros((), dtype=torch.float64)
        p_all, t_all = pose, trans
        if fixed_before is not None:
            p_all = torch.cat([fixed_before[0], pose], 0)
            t_all = torch.cat([fixed_before[1], trans], 0)
        if temporal and len(p_all) >= 3:
            acc_p = p_all[2:] - 2 * p_all[1:-1] + p_all[:-2]
            acc_t = (t_all[2:] - 2 * t_all[1:-1] + t_all[:-2]) / 0.01
            e_temp = (acc_p**2).sum((1, 2)).mean() + (acc_t**2).sum(1).mean()
        total = (self.outside_scale * w["outside"] * means["outside"]
                 + sum((self.options.arm_keep if k == "arms" else w.get(k, 0.0)) * v
                       for k, v in means.items() if k != "outside")
                 + w["shape"] * e_shape + self.temporal_scale * w["temporal"] * e_temp)
        terms = {k: float(v.detach()) for k, v in means.items() if k != "extent"}
        terms["temporal"] = float(e_temp.detach())
        return total, terms


def _bend_legs(objective: _Objective, pose: FloatArray,
               legs: dict[str, tuple[float, float]]) -> FloatArray:
    """``pose`` ``(1, J', 3)`` with the X components of the legs' bones set as ``legs``
    gives them (one of :data:`_LEG_STARTS`: bone -> (left, right) radians); a copy."""
    out: FloatArray = np.array(pose, dtype=np.float64)
    names = [objective.body.joint_names[j] for j in objective.bones]
    for bone, sides in legs.items():
        for letter, bend in zip("LR", sides, strict=True):
            if f"{bone}.{letter}" in names:
                out[0, names.index(f"{bone}.{letter}"), 0] = bend
    return out


def _facing_fit(objective: _Objective, f0: IntArray, yaw: float, pitch: float,
                trans: FloatArray, logits: FloatArray, o: EstimationOptions,
                legs: dict[str, tuple[float, float]] | None = None,
                ) -> tuple[float, FloatArray, FloatArray]:
    """One facing candidate on frame 0: the root alone under a weak outside penalty, then
    the pose; its loss, pose ``(1, J', 3)`` and translation ``(1, 3)``. ``legs`` (one of
    :data:`_LEG_STARTS`) bends the legs of the start; None starts them straight."""
    straight = np.zeros((1, len(objective.bones), 3))
    straight[0, 0] = root_start(yaw, pitch)
    pose = _bend_legs(objective, straight, legs or {})
    objective.outside_scale = 0.05
    p, t, _, _ = _adam(objective, f0, pose, trans, logits, o.init_iterations // 2,
                       fit_shape=False, fit_pose=False, lr=o.learning_rate)
    objective.outside_scale = 0.2
    p, t, _, loss = _adam(objective, f0, p, t, logits, o.init_iterations // 2,
                          fit_shape=False, lr=o.learning_rate)
    return loss, p, t


def _adam(objective: _Objective, frames: IntArray, pose: FloatArray, trans: FloatArray,
          logits: FloatArray, iterations: int, *, fit_shape: bool, fit_pose: bool = True,
          lr: float, fixed_before: tuple[FloatArray, FloatArray] | None = None,
          temporal: bool = True, pose_lr: float | None = None,
          ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Adam on a batch of frames; the loop runs over iterations (inherent).

    ``pose_lr`` (default ``lr``) is the rate of pose and translation when the shape is
    fitted too, so a shape stage does not shake already-tracked frames.
    """
    import torch

    p = torch.tensor(pose, dtype=torch.float64, requires_grad=True)
    # translation optimised in decimetres: an Adam step then moves it ~lr/10 m, not lr m
    t_dm = torch.tensor(np.asarray(trans) * 10.0, dtype=torch.float64, requires_grad=True)
    t = t_dm / 10.0
    s = torch.tensor(logits, dtype=torch.float64, requires_grad=fit_shape)
    params = [t_dm] + ([p] if fit_pose else []) + ([s] if fit_shape else [])
    if not fit_pose:  # global stage: only the root rotation moves
        p = torch.tensor(pose, dtype=torch.float64)
        root = torch.tensor(pose[:, :1], dtype=torch.float64, requires_grad=True)
        params.append(root)
    if fit_shape and pose_lr is not None:
        opt = torch.optim.Adam([{"params": [q for q in params if q is not s], "lr": pose_lr},
                                {"params": [s], "lr": lr}], lr=lr)
    else:
        opt = torch.optim.Adam(params, lr=lr)
    # linear decay to 10 %: Adam at a constant rate ends every stage jittering
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 1.0 - 0.9 * i / max(iterations - 1, 1))
    fixed = None
    if fixed_before is not None:
        fixed = (torch.from_numpy(fixed_before[0]), torch.from_numpy(fixed_before[1]))
    loss_value = float("inf")
    objective.nn_cache = None
    fixed_rest = None
    if not fit_shape:
        with torch.no_grad():
            fixed_rest = objective.rest(s)
    # the lowest loss seen wins, not the last iterate: the objective is piecewise (nearest
    # neighbours, the normal check switch vertices in and out), and Adam started at a good
    # point can climb out of it (from the true pose of a known-truth capture at loss 1.39 to
    # 2.4-4.0 at the default rate, 28-31 mm away)
    best: tuple[float, Any, Any, Any] | None = None
    for step in range(iterations + 1):
        opt.zero_grad()
        t = t_dm / 10.0
        p_use = p if fit_pose else torch.cat([root, p[:, 1:]], 1)
        rest = fixed_rest if fixed_rest is not None else objective.rest(s)
        loss, _ = objective(frames, p_use, t, s, rest, fixed_before=fixed, temporal=temporal)
        loss_value = float(loss.detach())
        if np.isfinite(loss_value) and (best is None or loss_value < best[0]):
            best = (loss_value, p_use.detach().clone(), t.detach().clone(), s.detach().clone())
        if step == iterations:  # the last evaluation scores the final step only
            break
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        sched.step()
    if best is None:  # every evaluation was not finite: hand the start back
        return (np.array(pose, dtype=np.float64), np.array(trans, dtype=np.float64),
                np.array(logits, dtype=np.float64), loss_value)
    loss_value, p_out, t_out, s_out = best
    return (p_out.numpy().copy(), t_out.numpy().copy(), s_out.numpy().copy(), loss_value)


@dataclass(frozen=True)
class _Anchors:
    """Body vertices embedded in the clothing surface at frame 0."""

    vertex: IntArray  # (A,) body vertices carrying an anchor
    cloth: IntArray  # (A,) their clothing vertex
    normal_offset: FloatArray  # (A,) metres along the clothing normal
    weight: FloatArray  # (A,)


def _embed_anchors(body_vertices: FloatArray, cloth: FloatArray, normals: FloatArray,
                   vertex_weight: FloatArray, sigma: float) -> _Anchors:
    """Anchors of frame 0: nearest clothing vertex, normal offset, weight towards tight regions.

    Parameters
    ----------
    body_vertices : (V, 3) float
        The fitted frame-0 body.
    cloth, normals : (n, 3) float
        Frame-0 clothing and its outward normals.
    vertex_weight : (V,) float
        Per-vertex weight (hands down-weighted).
    sigma : float
        Metres; weight ``exp(-(d / sigma)^2)`` of a vertex at distance d.
    """
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(cloth).query(body_vertices)
    weight = np.exp(-((dist / sigma) ** 2)) * vertex_weight
    keep = np.flatnonzero(weight > 0.05)
    off = np.einsum("vk,vk->v", body_vertices[keep] - cloth[idx[keep]], normals[idx[keep]])
    return _Anchors(keep, idx[keep], off, weight[keep])


def _anchor_targets(objective: _Objective, anchors: _Anchors, frame: int
                    ) -> tuple[IntArray, Any, Any]:
    """Anchored body vertices, their targets ``(A, 3)`` on frame ``frame`` and weights."""
    import torch

    cloth = objective.cloth[frame]
    normals = objective.normals[frame]
    target = (cloth[anchors.cloth] + normals[anchors.cloth]
              * torch.from_numpy(anchors.normal_offset)[:, None])
    return anchors.vertex, target, torch.from_numpy(anchors.weight)


def _carried_targets(carry: tuple[Any, Any], frame: int) -> tuple[IntArray, Any, Any]:
    """The carried body vertices of frame ``frame`` (weight > 0.05), their targets ``(A, 3)``
    and weights (``carry`` as :attr:`_Objective.carry`)."""
    weight = carry[1][frame]
    sel: IntArray = np.flatnonzero(weight.numpy() > 0.05)
    return sel, carry[0][frame][sel], weight[sel]


def _anchor_lbfgs(objective: _Objective, vertex: IntArray, target: Any, weight: Any,
                  pose: FloatArray, trans: FloatArray, rest: tuple[Any, Any], iterations: int,
                  ) -> tuple[FloatArray, FloatArray]:
    """L-BFGS of one frame's pose and translation onto targets of some body vertices
    ``vertex`` (``(A, 3)`` and weights ``(A,)``; no nearest queries).

    Only those vertices are skinned, and the pose prior and joint limits are kept.
    """
    import torch

    o = objective.options
    w = o.weights
    sub_w = objective.dense_weights[torch.from_numpy(vertex)]
    rest_v = rest[0][0][torch.from_numpy(vertex)]
    p = torch.tensor(pose[None], dtype=torch.float64, requires_grad=True)
    t = torch.tensor(trans[None], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([p, t], lr=1.0, max_iter=iterations,
                            line_search_fn="strong_wolfe")
    n_j = objective.n_joints

    def closure() -> Any:
        opt.zero_grad()
        transforms, _ = objective.bone_transforms(p, t, rest)
        blended = (sub_w @ transforms[0, :, :3, :].reshape(n_j, 12)).reshape(-1, 3, 4)
        verts = (blended[..., :3] @ rest_v[:, :, None])[..., 0] + blended[..., 3]
        e_anchor = (weight * ((verts - target) ** 2).sum(-1)).sum() / weight.sum() / 0.01**2
        e_prior = (objective.prior[None] * p**2).sum()
        e_lim = ((torch.relu(p - objective.high) + torch.relu(objective.low - p)) ** 2).sum()
        loss = e_anchor + w["prior"] * e_prior + w["limits"] * e_lim
        loss.backward()  # type: ignore[no-untyped-call]
        return loss

    opt.step(closure)  # type: ignore[no-untyped-call]
    return p.detach().numpy()[0].copy(), t.detach().numpy()[0].copy()


def carry_targets(body0: FloatArray, cloth: FloatArray, neighbours: int, sigma: float,
                  rigid: float, block: int = 16) -> tuple[FloatArray, FloatArray]:
    """Body vertices carried through a tracked clothing sequence by its local rigid motion.

    Each body vertex takes its ``neighbours`` nearest clothing vertices at frame 0; on frame
    k their best rigid motion from frame 0 (Kabsch, a batched 3x3 SVD) moves it.

    Parameters
    ----------
    body0 : (V, 3) float
        The body fitted to frame 0.
    cloth : (T, n, 3) float
        The clothing, the same vertices on every frame.
    neighbours : int
        Clothing vertices per body vertex (at least 3).
    sigma : float
        Metres; weight ``exp(-(d / sigma)^2)`` by the mean distance d to those vertices at
        frame 0.
    rigid : float
        Metres; weight ``exp(-(r / rigid)^2)`` by the RMS residual r of the rigid fit.
    block : int
        Frames per vectorised block (memory: ``block * V * neighbours * 3`` floats).

    Returns
    -------
    targets : (T, V, 3) float
        Frame 0's targets are ``body0`` itself.
    weight : (T, V) float
    """
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(cloth[0]).query(body0, k=max(neighbours, 3))
    p = cloth[0][idx]  # (V, K, 3)
    cp = p.mean(1)
    p_c = p - cp[:, None]
    base = np.exp(-((dist.mean(1) / sigma) ** 2))
    n_t = len(cloth)
    targets = np.empty((n_t, len(body0), 3))
    weight = np.empty((n_t, len(body0)))
    for start in range(0, n_t, block):  # blocks of frames, for memory
        q = cloth[start:start + block][:, idx]  # (B, V, K, 3)
        cq = q.mean(2)
        q_c = q - cq[:, :, None]
        h = np.einsum("vki,bvkj->bvij", p_c, q_c)
        u, _, vt = np.linalg.svd(h)
        # R = V diag(1, 1, det(V U^T)) U^T maps frame 0's centred points onto frame k's
        flip = np.sign(np.linalg.det(u) * np.linalg.det(vt))
        vt[..., 2, :] *= flip[..., None]
        rot = np.einsum("bvji,bvkj->bvik", vt, u)
        moved = np.einsum("bvij,vkj->bvki", rot, p_c)
        resid = np.sqrt(((moved - q_c) ** 2).sum(-1).mean(-1))  # (B, V)
        targets[start:start + block] = np.einsum("bvij,vj->bvi", rot, body0 - cp) + cq
        weight[start:start + block] = base * np.exp(-((resid / rigid) ** 2))
    return targets, weight


def _dominant_bones(body: AnnyBody) -> list[str]:
    """Per body vertex, the name of the bone with the largest skinning weight."""
    return [body.joint_names[j] for j in body.dominant_joints()]


def _arm_sides(dominant: list[str]) -> FloatArray:
    """Per body vertex: +1 on the left arm, -1 on the right arm, 0 elsewhere, ``(V,)``."""
    return np.array([(1.0 if n.endswith(".L") else -1.0) if n.startswith(_ARM_BONES) else 0.0
                     for n in dominant])


def _arm_columns(objective: _Objective) -> list[int]:
    """Columns of the fitted-bone pose ``(J', 3)`` that :func:`_place_arms` moves: each of
    :data:`_ARM_FITTED` on the left, then on the right."""
    names = [objective.body.joint_names[j] for j in objective.bones]
    return [names.index(f"{b}.{letter}") for letter in "LR" for b in _ARM_FITTED]


def _turn_bone(objective: _Objective, pose: FloatArray, trans: FloatArray,
               rest: tuple[Any, Any], column: int, end: int, direction: FloatArray,
               ) -> FloatArray:
    """Turn one fitted bone in the world so that the head of joint ``end`` lies along
    ``direction`` from the bone's head; its descendants turn with it.

    Parameters
    ----------
    pose : (1, J', 3) float
        Fitted-bone rotation vectors.
    trans : (1, 3) float
    rest : tuple
        :meth:`_Objective.rest` of the shape.
    column : int
        The bone's column in ``pose``.
    end : int
        Joint index of the bone's end (a descendant's head).
    direction : (3,) float
        World direction, any length.

    Returns
    -------
    (1, J', 3) float64
        ``pose`` with the bone's rotation changed.
    """
    import torch
    from scipy.spatial.transform import Rotation

    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    j = objective.bones[column]

    def frames(p: FloatArray) -> FloatArray:
        with torch.no_grad():
            return np.asarray(objective.bone_transforms(torch.from_numpy(p), t, rest)[1][0, :, :3]
                              .numpy())

    now = frames(pose)
    turn = Rotation.align_vectors(direction[None], (now[end, :, 3] - now[j, :, 3])[None])[0]
    # the world turn of the bone's own rotation D is M D M^T for a rotation M fixed by the
    # bones above it (in each of Anny's local parameterisations): M's columns from three
    # probes
    zero = np.array(pose, dtype=np.float64)
    zero[0, column] = 0.0
    w0 = frames(zero)[j, :, :3]
    columns = []
    for axis in np.eye(3):  # three probes: inherent
        probe = zero.copy()
        probe[0, column] = 0.5 * axis
        columns.append(Rotation.from_matrix(frames(probe)[j, :, :3] @ w0.T).as_rotvec() / 0.5)
    m = np.stack(columns, 1)
    d = Rotation.from_rotvec(pose[0, column]).as_matrix()
    out = zero
    out[0, column] = Rotation.from_matrix(m.T @ turn.as_matrix() @ m @ d).as_rotvec()
    return out


def _arm_start(objective: _Objective, pose: FloatArray, trans: FloatArray,
               rest: tuple[Any, Any], start: tuple[tuple[float, float, float], ...] | None,
               shrug: float | None = None) -> FloatArray:
    """Both arms turned to one of :data:`_ARM_STARTS` (the upper arm, then the forearm),
    within the joint limits, after turning both clavicles so that the shoulder joint lies
    ``shrug`` degrees above the clavicle's head, straight out in the chest's frame (None:
    the clavicles as they are; a start of None: the arms as they are); ``(1, J', 3)``."""
    import torch

    names = objective.body.joint_names
    fitted = [names[j] for j in objective.bones]
    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    with torch.no_grad():
        skin = objective.bone_transforms(torch.from_numpy(pose), t, rest)[0]
    # the chest's turn from the rest pose, where the body faces -y with its left arm at +x
    chest = skin[0, names.index("spine01"), :3, :3].numpy()
    out: FloatArray = np.array(pose, dtype=np.float64)
    low, high = objective.low.numpy(), objective.high.numpy()
    turns: list[tuple[str, str, tuple[float, float, float]]] = []
    if shrug is not None:
        up = np.radians(shrug)
        turns.append(("clavicle", "upperarm01", (float(np.cos(up)), 0.0, float(np.sin(up)))))
    if start is not None:
        turns += [(bone, end, d) for (bone, end), d in zip(
            (("upperarm01", "lowerarm01"), ("lowerarm01", "wrist")), start, strict=True)]
    for letter, outward in (("L", 1.0), ("R", -1.0)):
        for bone, end, (o_, f_, u_) in turns:
            column = fitted.index(f"{bone}.{letter}")
            direction = chest @ np.array([outward * o_, -f_, u_])
            out = _turn_bone(objective, out, trans, rest, column,
                             names.index(f"{end}.{letter}"), direction)
            out[0, column] = np.clip(out[0, column], low[column], high[column])
    return out


def _place_arms(objective: _Objective, pose: FloatArray, trans: FloatArray,
                logits: FloatArray, dominant: list[str], iterations: int, lr: float,
                ) -> tuple[FloatArray, str, FloatArray]:
    """Move both arms of frame 0 onto the clothing the rest of the body does not explain.

    A clothing vertex is *explained* when its nearest non-arm body vertex lies within 4 cm
    of it (30 cm if it is a leg's: a skirt flares) with a normal that agrees (cosine > 0.3):
    the underside of a forearm resting on the belly, or the inner side of an arm hanging
    beside the torso, faces the torso and is not. The unexplained vertices above mid-thigh
    (the body's hip height less 15 % of its height) are the *targets*. Both arms' clavicle,
    upper arm, forearm and wrist are fitted together by Adam: the mean over the targets of
    ``d^2 / (d^2 + arm_sigma^2)``, d the distance to the nearest vertex of either arm (each
    target goes to whichever arm reaches it: a forearm across the belly puts its hand past
    the body's midline, and a split by side gave that hand to the other arm), plus
    ``arm_back`` times the same saturating distance from each arm vertex to its nearest
    target (hands weighted as in the objective; without it the arm covers the targets with
    some of its vertices and leaves the rest wherever, often outside the clothing, and the
    outside penalty of the next stage throws it into the torso), plus the joint limits of
    those bones and a uniform pose prior (not the objective's stiffer clavicle prior, which
    keeps the clavicle from absorbing fitting error later: here it must reach a shrug;
    known-truth shirt under a CMU clip 53.8 mm with the stiff prior, 30.3 without). The
    torso, legs and root stay where they are.

    With ``arm_starts`` the fit runs from every start of :data:`_ARM_STARTS` (both arms
    turned alike), each also with the clavicles lifted to every angle of ``arm_shrugs``, and
    each arm keeps the start whose result, combined with the other
    arm's, scores lowest: the loss separates into each arm's terms but for the cover's
    nearest arm, so every pairing is scored exactly without another fit. From the rest
    pose's A alone a forearm held out in front ends hanging down across the belly, a
    local minimum (known truth, female_elegantsuit01 under CMU clip 131_01). With
    ``arm_inside`` the kept pose gets half as many steps again with a penalty on the arm
    vertices outside the placed clothing (by its nearest vertex and normal, as the
    objective's outside term, hands weighted down).

    Parameters
    ----------
    pose : (1, J', 3) float
        Frame 0's fitted-bone rotation vectors.
    trans : (1, 3) float
    logits : (S,) float
        The shape (fixed here).
    dominant : list of str
        Per body vertex, its dominant bone (:func:`_dominant_bones`).
    iterations : int
        Adam steps from each start.
    lr : float

    Returns
    -------
    pose : (1, J', 3) float64
    log : str
        One line for the job log.
    targets : (n, 3) float64
        The clothing the arms were placed on (empty when there was too little to place them).
    """
    import torch
    from scipy.spatial import cKDTree

    o = objective.options
    side = _arm_sides(dominant)
    with torch.no_grad():
        rest = objective.rest(torch.from_numpy(logits))
        posed = objective.vertices(torch.from_numpy(pose), torch.from_numpy(trans), rest)
        body_n = objective.body_normals(posed)[0].numpy()
    verts = posed[0].numpy()
    cloth = objective.cloth_np[0]
    cloth_n = objective.normals[0].numpy()
    rest_of_body = np.flatnonzero(side == 0)
    dist, idx = cKDTree(verts[rest_of_body]).query(cloth)
    agree = np.einsum("vk,vk->v", cloth_n, body_n[rest_of_body[idx]]) > 0.3
    legs = np.array([n.startswith(("pelvis", "upperleg", "lowerleg")) for n in dominant])
    # near the torso the clothing is tight; over the legs it may be a skirt, explained by
    # the legs as far as it flares (a hand beside a thigh faces it: not explained)
    explained = agree & ((dist < 0.04) | (legs[rest_of_body[idx]] & (dist < 0.3)))
    hips = np.array([n.startswith(("pelvis", "upperleg01")) for n in dominant])
    floor = float(verts[hips, 2].mean() - _ARM_FLOOR * np.ptp(verts[:, 2]))
    chosen = ~explained & (cloth[:, 2] > floor)
    target = cloth[chosen]
    if len(target) < 10:
        return (np.array(pose, dtype=np.float64),
                f"arms: {len(target)} unexplained clothing vertices, left as fitted",
                np.zeros((0, 3)))
    arm_np = np.flatnonzero(side != 0)
    arm = torch.from_numpy(arm_np)
    arm_w = objective.vertex_weight[arm]
    cols = torch.tensor(_arm_columns(objective))
    half = len(_ARM_FITTED)  # the first columns are the left arm's
    goal = torch.from_numpy(target)
    goal_tree = cKDTree(target)
    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    low, high = objective.low[cols], objective.high[cols]
    w = o.weights
    sigma2 = o.arm_sigma**2
    goal_n = torch.from_numpy(cloth_n[chosen])

    def fit(base: Any, steps: int = iterations, inside: float = 0.0) -> Any:
        """Adam from ``base`` (1, J', 3); the arms' rotations ``(2 * len(_ARM_FITTED), 3)``."""
        q = base[0, cols].clone().requires_grad_(True)
        opt = torch.optim.Adam([q], lr=lr)
        for _ in range(steps):  # Adam steps: inherent
            opt.zero_grad()
            whole = objective.vertices(base.index_copy(1, cols, q[None]), t, rest)[0]
            v = whole[arm]
            v_np = v.detach().numpy()
            d2 = ((goal - v[torch.from_numpy(cKDTree(v_np).query(target)[1])]) ** 2).sum(-1)
            cover = (d2 / (d2 + sigma2)).mean()
            near = torch.from_numpy(goal_tree.query(v_np)[1])
            e2 = ((v - goal[near]) ** 2).sum(-1)
            back = (arm_w * e2 / (e2 + sigma2)).sum() / arm_w.sum()
            loss = (cover + o.arm_back * back + w["prior"] * (q**2).sum()
                    + w["limits"] * ((torch.relu(q - high) + torch.relu(low - q)) ** 2).sum())
            if inside > 0:  # as the objective's outside term, against the placed clothing
                signed = ((v - goal[near]) * goal_n[near]).sum(-1)
                n_arm = objective.body_normals(whole[None])[0, arm]
                agree = ((n_arm * goal_n[near]).sum(-1) > 0).to(v.dtype)
                out = torch.relu(signed + o.margin) / 0.01
                loss = loss + inside * (agree * arm_w * out**2).sum() / arm_w.sum()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
        return q.detach()

    def terms(base: Any, q: Any) -> tuple[FloatArray, FloatArray]:
        """Per arm (left, right): the squared distance of every target to that arm's nearest
        vertex ``(2, n)``, and the arm's share of the rest of the loss ``(2,)``."""
        with torch.no_grad():
            v = objective.vertices(base.index_copy(1, cols, q[None]), t, rest)[0].numpy()
            limit = ((torch.relu(q - high) + torch.relu(low - q)) ** 2).sum(-1).numpy()
        prior = (q**2).sum(-1).numpy()
        cover, rest_of_loss = np.empty((2, len(target))), np.empty(2)
        for k, mark in enumerate((1.0, -1.0)):  # the two arms
            mine = side[arm_np] == mark
            va = v[arm_np[mine]]
            cover[k] = cKDTree(va).query(target)[0] ** 2
            e2 = goal_tree.query(va)[0] ** 2
            wa = arm_w.numpy()[mine]
            lo, hi = k * half, (k + 1) * half
            rest_of_loss[k] = (o.arm_back * (wa * e2 / (e2 + sigma2)).sum() / arm_w.sum().item()
                               + w["prior"] * prior[lo:hi].sum() + w["limits"] * limit[lo:hi].sum())
        return cover, rest_of_loss

    base = torch.from_numpy(np.array(pose, dtype=np.float64))
    arm_starts = _ARM_STARTS if o.arm_starts else {"as fitted": None}
    starts = {(name if shrug is None else f"{name}, shrug {shrug:g} deg"): (start, shrug)
              for shrug in (None, *o.arm_shrugs) for name, start in arm_starts.items()}
    fits = []
    for start, shrug in starts.values():  # a few starts: inherent
        begin = base if start is None and shrug is None else torch.from_numpy(
            _arm_start(objective, pose, trans, rest, start, shrug))
        q = fit(begin)
        fits.append((q, *terms(begin, q)))
    q0 = base[0, cols]
    first = terms(base, q0)[0].min(0)
    # every pairing of one start's left arm with one start's right arm, scored at once
    left, right = (np.stack([f[1][k] for f in fits]) for k in (0, 1))  # (starts, n) each
    d2 = np.minimum(left[:, None], right[None])
    cover = (d2 / (d2 + sigma2)).mean(-1)  # (starts, starts)
    score = (cover + np.array([f[2][0] for f in fits])[:, None]
             + np.array([f[2][1] for f in fits])[None])
    a, b = np.unravel_index(int(np.argmin(score)), score.shape)
    q = torch.cat([fits[a][0][:half], fits[b][0][half:]])
    if o.arm_inside > 0:
        q = fit(base.index_copy(1, cols, q[None]), iterations // 2, o.arm_inside)
    out = base.numpy().copy()
    out[0, cols.numpy()] = q.numpy()
    labels = list(starts)
    cover0 = float((first / (first + sigma2)).mean())
    line = (f"arms: {len(target)} unexplained clothing vertices, cover {cover0:.3f} -> "
            f"{float(cover[a, b]):.3f}, left arm from {labels[a]}, right from {labels[b]}")
    return out, line, target


def _hand_weight(body: AnnyBody, weight: float = 0.1) -> FloatArray:
    """Per-vertex weight of the body-side terms: ``weight`` on hands, 1 elsewhere."""
    cols = [i for i, n in enumerate(body.joint_names)
            if n.startswith(("finger", "metacarpal", "wrist"))]
    share = np.asarray(body.skinning_weights[:, cols].sum(axis=1)).ravel()
    return np.asarray(np.where(share > 0.5, weight, 1.0), dtype=np.float64)


def winding_inside(clothing: FloatArray, faces: IntArray, points: FloatArray,
                   threshold: float = WINDING_INSIDE) -> BoolArray:
    """Which points the clothing mesh encloses, by its generalized winding number.

    libigl's fast winding number (Barill et al. 2018) works on open and overlapping
    surfaces: about 1 inside a closed surface, 0 outside, in between near a hole (inside a
    skirt's bell, open at the hem, 0.4-0.8 on the known-truth capture), 2 where two closed
    surfaces overlap.

    Parameters
    ----------
    clothing : (n, 3) float
        One frame of the clothing.
    faces : (F, 3) int
    points : (m, 3) float
    threshold : float

    Returns
    -------
    (m,) bool
        Winding number above ``threshold``.
    """
    import igl

    w = igl.fast_winding_number(np.ascontiguousarray(clothing, dtype=np.float64),
                                np.ascontiguousarray(faces, dtype=np.int64),
                                np.ascontiguousarray(points, dtype=np.float64))
    return np.asarray(w > threshold)


def outside_report(body_vertices: FloatArray, clothing: FloatArray, normals: FloatArray,
                   threshold: float = OUTSIDE_REPORT_M, mask: BoolArray | None = None,
                   body_normals: FloatArray | None = None, faces: IntArray | None = None,
                   winding: float = WINDING_INSIDE) -> tuple[FloatArray, FloatArray]:
    """How far the body pokes out of the clothing, per frame.

    The signed distance of a body vertex is its offset from the nearest clothing vertex
    along that vertex's outward normal (positive outside). With ``body_normals``, a body
    vertex whose normal disagrees with that clothing vertex's (the objective's normal
    check) found another surface and is never outside; with ``faces``, neither is a body
    vertex the clothing encloses (:func:`winding_inside` above ``winding``: the
    objective's ``winding_inside``).

    Parameters
    ----------
    body_vertices : (T, V, 3) float
    clothing : (T, n, 3) float
    normals : (T, n, 3) float
        Outward clothing normals (:func:`vertex_normals`).
    threshold : float
        Metres beyond which a vertex counts as outside.
    mask : (V,) bool, optional
        The body vertices counted (default all).
    body_normals : (T, V, 3) float, optional
        Outward body normals, for the normal check (default: no check).
    faces : (F, 3) int, optional
        The clothing's triangles, for the winding check (default: no check).
    winding : float
        Its threshold (0: no check).

    Returns
    -------
    fraction : (T,) float64
        Fraction of body vertices more than ``threshold`` outside.
    max_mm : (T,) float64
        The largest signed distance, mm (negative when the body is inside everywhere).
    """
    from scipy.spatial import cKDTree

    frac = np.empty(len(body_vertices))
    worst = np.empty(len(body_vertices))
    for k in range(len(body_vertices)):  # one KD-tree per frame
        _, idx = cKDTree(clothing[k]).query(body_vertices[k])
        s = np.einsum("vk,vk->v", body_vertices[k] - clothing[k][idx], normals[k][idx])
        if body_normals is not None:
            agree = np.einsum("vk,vk->v", body_normals[k], normals[k][idx]) > 0
            s = np.where(agree, s, -np.inf)
        if faces is not None and winding > 0:
            s = np.where(winding_inside(clothing[k], faces, body_vertices[k], winding),
                         -np.inf, s)
        if mask is not None:
            s = s[np.asarray(mask, dtype=bool)]
        frac[k] = float((s > threshold).mean())
        worst[k] = float(s.max() * 1000.0)
    return frac, worst


class _StageClock:
    """Wall time per named stage: each :meth:`lap` closes the stage running since the last."""

    def __init__(self, start: float) -> None:
        self.last = start
        self.seconds: dict[str, float] = {}

    def lap(self, name: str) -> float:
        """Close stage ``name`` (seconds since the previous lap, added to any earlier)."""
        now = time.perf_counter()
        spent = now - self.last
        self.last = now
        self.seconds[name] = self.seconds.get(name, 0.0) + spent
        return spent


def estimate_body(
    clothing: MeshSequence, body: AnnyBody, options: EstimationOptions | None = None, *,
    progress: Callable[[str], None] | None = None,
) -> BodyEstimate:
    """Fit one Anny shape and a pose and translation per frame inside a clothed sequence.

    Parameters
    ----------
    clothing : MeshSequence
        The dressed actor in the library frame (metres, Z-up; convert with
        :func:`clothlayer.units.resolve_units_and_axis` and
        :func:`clothlayer.sequence.to_canonical_frame`). Any facing and position.
    body : AnnyBody
        The body model to fit (its topology sets the cost: ``anny`` for production,
        ``notoes_collapse10pc`` for tests).
    options : EstimationOptions, optional
    progress : callable, optional
        Receives one line per stage, for a job log.

    Returns
    -------
    BodyEstimate
    """
    import torch

    o = options or EstimationOptions()
    started = time.perf_counter()
    clock = _StageClock(started)
    log: list[str] = []

    def say(line: str) -> None:
        log.append(line)
        if progress is not None:
            progress(line)

    prev_threads = torch.get_num_threads()
    torch.set_num_threads(o.threads)
    try:
        cloth = clothing.vertices
        n_t = clothing.n_frames
        height = float(cloth[0, :, 2].max() - cloth[0, :, 2].min())
        if not 0.5 < height < 2.6:
            raise ValidationError(
                f"the clothed person is {height:.3f} m tall; expected metres, Z-up",
                file=clothing.source or None, frame=0, field="vertices", value=height)
        normals = vertex_normals(cloth, clothing.faces)
        obj = _Objective(body, cloth, normals, o, _hand_weight(body, o.hand_weight),
                         clothing.faces)
        n_b = len(obj.bones)
        logits: FloatArray = np.zeros(len(body.shape_names))
        rest = body.posed_vertices({}, *body.zero_pose(1))[0]
        centre = cloth[:, :, :2].mean(1)
        trans = np.zeros((n_t, 3))
        trans[:, :2] = centre
        trans[:, 2] = cloth[:, :, 2].min(1) - rest[:, 2].min()

        # 1. frame 0: every facing candidate gets the global fit (root only, weak outside
        #    penalty, neutral shape) and a first full-pose fit; the lowest loss after the pose
        #    fit wins (a body turned 180 degrees fills the silhouette as well as the right
        #    one, but its knees and elbows bend the wrong way), then the penalty goes to full
        #    strength and the shape is freed
        f0 = np.array([0])
        best: tuple[float, FloatArray, FloatArray, float, float] | None = None
        all_weights = obj.vertex_weight
        dominant = _dominant_bones(body)
        arm_vertices = np.flatnonzero(_arm_sides(dominant))
        if o.arm_iterations > 0:  # the arms are placed after the facing: leave them out
            not_arm = np.ones(body.n_vertices)
            not_arm[arm_vertices] = 0.0
            obj.vertex_weight = all_weights * torch.from_numpy(not_arm)
        yaws = facing_candidates(cloth[0], o.init_yaw_offsets)  # the two facings alternate
        side = 0
        for k, pitch in enumerate(o.init_pitches):
            for i, yaw in enumerate(yaws):  # a few candidates: inherent
                if k > 0 and i % 2 != side:  # a further tilt: only on the facing that won
                    continue
                loss, p, t = _facing_fit(obj, f0, yaw, pitch, trans[:1], logits, o)
                say(f"init: facing {np.degrees(yaw):.1f} deg, pitch {pitch:.1f} deg "
                    f"-> loss {loss:.4f}")
                if best is None or loss < best[0]:
                    best = (loss, p, t, float(yaw), float(pitch))
                    side = i % 2
        assert best is not None
        # the legs' starts refit the winner from bent legs; the arms are placed on the
        # straight-legged winner's torso either way (a bent torso moved the placement's
        # targets and one arm with them), and frame 0's fit runs from both
        bent: tuple[float, FloatArray, FloatArray] | None = None
        for name, legs in _LEG_STARTS.items() if o.leg_starts else ():  # a few: inherent
            loss, p, t = _facing_fit(obj, f0, best[3], best[4], trans[:1], logits, o, legs)
            say(f"init: legs {name} -> loss {loss:.4f}")
            if loss < (best[0] if bent is None else bent[0]):
                bent = (loss, p, t)
        _, p0, t0, yaw_best, pitch_best = best
        stages: dict[str, FloatArray] = {}

        def snapshot(name: str, p: FloatArray, t: FloatArray, lg: FloatArray) -> None:
            with torch.no_grad():
                v = obj.vertices(torch.from_numpy(p), torch.from_numpy(t),
                                 obj.rest(torch.from_numpy(lg)))
            stages[name] = v[0].numpy().copy()

        snapshot("facing", p0, t0, logits)
        clock.lap("init")
        obj.vertex_weight = all_weights
        if o.arm_iterations > 0:
            p0, line, targets = _place_arms(obj, p0, t0, logits, dominant, o.arm_iterations,
                                            o.learning_rate)
            if len(targets):
                obj.arm_targets = (torch.from_numpy(targets),
                                   torch.from_numpy(arm_vertices))
            say(line)
            snapshot("arms placed", p0, t0, logits)
            say(f"arms: placed in {clock.lap('arms'):.1f} s")
        obj.outside_scale = 1.0

        def fit_frame0(p: FloatArray, t: FloatArray
                       ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
            """Frame 0's pose, then with the shape freed, from ``p`` and ``t``."""
            p, t, _, _ = _adam(obj, f0, p, t, logits, o.init_iterations // 2,
                               fit_shape=False, lr=o.frame0_learning_rate)
            return _adam(obj, f0, p, t, logits, o.init_iterations // 2, fit_shape=True,
                         lr=o.learning_rate, pose_lr=o.frame0_learning_rate / 2)

        fitted = fit_frame0(p0, t0)
        if bent is not None:  # the bent legs' root, torso and legs with the placed arms
            arms = _arm_columns(obj)
            p_bent = bent[1].copy()
            p_bent[:, arms] = p0[:, arms]
            from_bent = fit_frame0(p_bent, bent[2])
            say(f"init: frame 0 from the bent legs -> loss {from_bent[3]:.4f} (straight "
                f"{fitted[3]:.4f})")
            if from_bent[3] < fitted[3]:
                fitted = from_bent
        p0, t0, logits, loss = fitted
        obj.arm_targets = None
        snapshot("frame 0 fitted", p0, t0, logits)
        clock.lap("frame 0")
        say(f"init: frame 0 fitted from facing {np.degrees(yaw_best):.1f} deg, pitch "
            f"{pitch_best:.1f} deg, loss {loss:.4f}")

        # 2. tracking, frame by frame from the previous one (constant-velocity start)
        pose_all = np.zeros((n_t, n_b, 3))
        pose_all[0] = p0[0]
        trans[0] = t0[0]
        track_start = time.perf_counter()
        with torch.no_grad():
            rest_fixed = obj.rest(torch.from_numpy(logits))
            v0 = obj.vertices(torch.from_numpy(p0), torch.from_numpy(t0), rest_fixed)[0].numpy()
        # the L-BFGS step's targets of a frame: the carried body, or the anchors
        # without it
        lbfgs_targets: Callable[[int], tuple[IntArray, Any, Any]] | None = None
        if o.weights.get("carry", 0.0) > 0 and o.carry_neighbours > 0:
            goal, cw = carry_targets(v0, cloth, o.carry_neighbours, o.carry_sigma,
                                     o.carry_rigid)
            obj.carry = (torch.from_numpy(goal), torch.from_numpy(cw))
            lbfgs_targets = partial(_carried_targets, obj.carry)
            say(f"tracking: the body carried by the clothing's local motion, mean weight "
                f"{cw[1:].mean() if n_t > 1 else cw.mean():.2f}")
        elif o.anchor_iterations > 0:
            anchors = _embed_anchors(v0, cloth[0], normals[0], obj.vertex_weight.numpy(),
                                     o.anchor_sigma)
            lbfgs_targets = partial(_anchor_targets, obj, anchors)
            say(f"tracking: {len(anchors.vertex)} body vertices anchored in the clothing")
        for k in range(1, n_t):
            guess_p = pose_all[k - 1] + (pose_all[k - 1] - pose_all[k - 2] if k >= 2 else 0.0)
            move = centre[k] - centre[k - 1]
            guess_t = trans[k - 1] + np.array([move[0], move[1], 0.0])
            if lbfgs_targets is not None and o.anchor_iterations > 0:
                guess_p, guess_t = _anchor_lbfgs(obj, *lbfgs_targets(k), guess_p, guess_t,
                                                 rest_fixed, o.anchor_iterations)
            before = (pose_all[max(k - 2, 0):k], trans[max(k - 2, 0):k]) if k >= 2 else None
            p, t, _, _ = _adam(obj, np.array([k]), guess_p[None], guess_t[None], logits,
                               o.track_iterations, fit_shape=False,
                               lr=o.track_learning_rate or o.learning_rate, fixed_before=before)
            pose_all[k], trans[k] = p[0], t[0]
            if k % 25 == 0:
                say(f"tracking: frame {k}, {time.perf_counter() - track_start:.0f} s")
        per_frame = (time.perf_counter() - track_start) / max(n_t - 1, 1)
        clock.lap("tracking")
        say(f"tracking: {n_t - 1} frames, {per_frame:.2f} s per frame")

        # 3. one shape for the sequence, fitted jointly on key frames
        keys = np.unique(np.linspace(0, n_t - 1, min(o.key_frames, n_t)).astype(int))
        # key frames far apart: their second differences are motion, not jitter
        consecutive = bool(np.all(np.diff(keys) == 1))
        p, t, logits, loss = _adam(obj, keys, pose_all[keys], trans[keys], logits,
                                   o.refine_iterations, fit_shape=True, lr=o.learning_rate,
                                   temporal=consecutive, pose_lr=o.track_learning_rate)
        pose_all[keys], trans[keys] = p, t
        clock.lap("shape")
        say(f"shape: fitted on {len(keys)} key frames, loss {loss:.4f}")

        def refit_chunks(starts: list[int], iterations: int) -> float:
            """Adam over the chunks starting at ``starts``, the temporal term joining each to
            the two frames before it; updates the poses in place, returns the last loss."""
            last = float("nan")
            for start in starts:
                frames = np.arange(start, min(start + o.chunk, n_t))
                before = (pose_all[max(start - 2, 0):start], trans[max(start - 2, 0):start]) \
                    if start >= 2 else None
                p, t, _, last = _adam(obj, frames, pose_all[frames], trans[frames], logits,
                                      iterations, fit_shape=False,
                                      lr=o.smooth_learning_rate or o.learning_rate / 2,
                                      fixed_before=before)
                pose_all[frames], trans[frames] = p, t
            return last

        # 4. whole-sequence smoothing pass, chunk by chunk with the temporal term
        loss = refit_chunks(list(range(0, n_t, o.chunk)), o.refine_iterations)
        clock.lap("smoothing")
        say(f"smoothing: {n_t} frames in chunks of {o.chunk}, last loss {loss:.4f}")

        if o.lowpass_frames > 1 and n_t > 2:
            # 4b. low-pass: what the per-frame fits still disagree on is jitter (crane: the
            #     body's mean second difference 1.5 times the clothing's)
            pose_all[:] = moving_average(pose_all, o.lowpass_frames)
            trans[:] = moving_average(trans, o.lowpass_frames)
            say(f"low-pass: pose and translation averaged over {o.lowpass_frames} frames")
        full = np.zeros((n_t, body.n_joints, 3))
        shape = {n: float(v) for n, v in zip(body.shape_names,
                                              1 / (1 + np.exp(-logits)), strict=True)}
        not_hand = _hand_weight(body, 0.0) > 0

        def report() -> tuple[FloatArray, FloatArray, FloatArray]:
            full[:, obj.bones] = pose_all
            v = body.posed_vertices(shape, full, trans)
            return (v, *outside_report(v, cloth, normals, mask=not_hand, faces=clothing.faces,
                                       winding=o.winding_inside))

        verts, frac, worst = report()

        # 5. containment: chunks whose worst frame pokes out get a stronger outside penalty
        for round_ in range(o.contain_rounds if o.contain_iterations > 0 else 0):
            starts = sorted({int(k) // o.chunk * o.chunk
                             for k in np.flatnonzero(frac > o.contain_target)})
            if not starts:
                break
            obj.outside_scale = o.contain_scale
            obj.temporal_scale = o.contain_temporal_scale
            refit_chunks(starts, o.contain_iterations)
            obj.outside_scale = obj.temporal_scale = 1.0
            worst_before = float(frac.max())
            verts, frac, worst = report()
            say(f"containment: round {round_ + 1}, {len(starts)} chunk(s), worst frame "
                f"{100 * worst_before:.2f} % -> {100 * frac.max():.2f} % outside")
        clock.lap("containment")
        seconds = time.perf_counter() - started
        say(f"done in {seconds:.1f} s: {100 * frac.mean():.2f} % of non-hand body vertices > 5 mm "
            f"outside on average (worst frame {100 * frac.max():.2f} %)")
        seq = BodySequence(shape=shape, pose=full, translation=trans, model=body.name,
                           source=clothing.source)
        return BodyEstimate(seq, verts, frac, worst, float(yaw_best), seconds, log,
                            frame0_stages=stages, stage_seconds=dict(clock.seconds))
    finally:
        torch.set_num_threads(prev_threads)
