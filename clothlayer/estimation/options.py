"""The options of :func:`clothlayer.estimation.estimate_body` and the constants its stages share
(the bones fitted, their limits, the start tables, the outside and winding thresholds)."""

from __future__ import annotations

from dataclasses import dataclass, field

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
        ``temporal``, ``shape``, ``carry`` (see ``carry_neighbours``) and ``extent`` (see
        ``extent_gap``); a request's weights are merged into these.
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
        Adam rate of the smoothing pass (None: ``learning_rate / 2``).
    extent_gap : float
        Metres the body may stay below the clothing's top and above its bottom, for the
        ``extent`` weight (0 turns it off): without it the outside penalty shrinks the
        shape (crane: a 1.57 m body in a 1.81 m capture).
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

    # The defaults are the one protocol the service's ingest job and every report run (the
    # crane and known-truth reports measured them; they had been the reports' overrides)
    init_iterations: int = 120
    track_iterations: int = 20
    refine_iterations: int = 60
    key_frames: int = 8
    chunk: int = 24
    learning_rate: float = 0.03
    margin: float = 0.003
    weights: dict[str, float] = field(default_factory=lambda: {
        "outside": 80.0, "tight": 1.0, "cloth": 1.0, "prior": 0.02, "limits": 50.0,
        "temporal": 60.0, "shape": 0.01, "carry": 5.0, "extent": 1.0,
    })
    threads: int = 2
    hand_weight: float = 0.1
    nn_every: int = 3
    anchor_iterations: int = 20
    anchor_sigma: float = 0.015
    track_learning_rate: float | None = 0.005
    smooth_learning_rate: float | None = 0.01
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
