"""The start of frame 0: the facing candidates and the root's start (:func:`facing_candidates`,
:func:`root_start`), each candidate's fit (:func:`_facing_fit`), the winner refitted from bent
legs (:data:`_LEG_STARTS`), and frame 0's full fit from a start (:func:`fit_frame0`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from clothlayer.estimation.objective import LEARNING_RATE, _adam, _Objective
from clothlayer.estimation.options import EstimationOptions
from clothlayer.typed import FloatArray, IntArray

#: Degrees: each of the two facings is tried turned by each of these
#: (:func:`facing_candidates`); every candidate costs a frame-0 global and pose fit. The
#: clothing's widest axis sits 10-25 degrees off the root's facing in a walk or a
#: motion-capture pose (arms, spine twist), and a fit started that far off can stay there
#: (known-truth report).
INIT_YAW_OFFSETS = (-20.0, 0.0, 20.0)
#: Degrees: the facing candidates are started with the root tilted forward by the first of
#: these (0: upright) on both facings, and by each further one on the facing that won so far
#: only (``2 * len(INIT_YAW_OFFSETS)`` candidates, then ``len(INIT_YAW_OFFSETS)`` per further
#: pitch; in the known-truth report the losing facing's candidates scored 7.6-30.7 against the
#: winning one's 0.9-11.9, separated on every sequence). The pose fit that follows frees the
#: root, but the start decides the basin the arms end in: motion-capture retargets stand with
#: the pelvis tilted forward and the spine bent back (CMU 131: root pitch 0.18 rad), and from
#: an upright start the fit bends the spine instead.
INIT_PITCHES = (0.0, 10.0)
#: Heights, as shares of the clothing's height above its lowest point, of the band whose
#: widest horizontal axis is the shoulders' even when the legs stride (:func:`facing_candidates`):
#: chest to shoulders on a standing adult (Anny: armpits at about 0.72, shoulders 0.82). On
#: the known-truth dance 005_02 and walk 002_01 (Character Creator clips) the whole body's
#: axis lay 70-90 degrees off the true facing and this band's 6-18 degrees.
CHEST_BAND = (0.65, 0.85)
#: Degrees: the chest's axis adds facing candidates only when it lies farther than this from
#: the whole body's (the offsets around one axis already cover a turn this small).
DISTINCT_AXES_DEG = 20.0
#: Starts of the legs: the X component (a bend about the hip's and the knee's sideways axis)
#: of each thigh's and shin's rotation vector, (left, right); a negative thigh value swings
#: the knee forward, a positive shin value bends the knee. The winning facing candidate is
#: refitted from each (:func:`bent_legs`); when one scores lower, frame 0's fit also runs from
#: it twice, with the arms placed on the straight-legged fit and with the arms placed on its
#: own torso, and the lowest loss of the three wins. CMU's walks step with bent knees, and
#: from straight legs male_worksuit01 / 131_02 kept its legs 43 mm and its feet 77 mm from
#: the truth (the sequence 22.1 mm; 12.9 with these starts). Placing the arms only on the
#: bent start's own torso moved the arm placement's targets (904 clothing vertices instead
#: of 952 on male_worksuit01 / 131_01) and its left hand 69 mm off, and the tracking then
#: lost that hand as it dropped 25 cm in 10 frames: 34.4 mm against 13.8 (15.8 with these
#: starts). Only with the straight fit's arms, the capture-like dance (skirt / CC 005_02,
#: legs crossed, leaning) kept the straight legs' swapped feet, 245 mm off: a bent torso is
#: not the straight one, and the arms placed for one did not fit the other (frame 0 from
#: the bent start 22.3 against 18.7 straight; with its own arms it wins, feet 16 mm).
_LEG_STARTS: dict[str, dict[str, tuple[float, float]]] = {
    "knees bent": {"upperleg01": (-0.3, -0.3), "lowerleg01": (0.4, 0.4)},
    "left stride": {"upperleg01": (-0.4, 0.2), "lowerleg01": (0.3, 0.2)},
    "right stride": {"upperleg01": (0.2, -0.4), "lowerleg01": (0.2, 0.3)},
}
#: Adam rate of frame 0's pose in the fit that follows the facing and the arm placement
#: (:func:`fit_frame0`); half of it while the shape is fitted after that (the shape keeps
#: ``LEARNING_RATE``). Adam moves every parameter by about its rate per step whatever its
#: gradient, so at the full rate a placed forearm and hand, whose terms weigh little, wander
#: off for a small drop in loss (known truth, female_casualsuit01 under 131_01, frame 0: hands
#: 40 mm from the truth after the placement, 63 mm after this fit at the full rate, 25 mm at
#: 0.01; with 200 placement steps 30 -> 294 mm). At 0.01 the right forearm and hand of
#: male_worksuit01 under 131_01 still went from 6 and 29 mm after the placement to 54 and 66
#: (33 and 27 at 0.004), although the true pose scores lower than where the fit ended (0.96
#: against 1.15): the sequence 20.0 -> 13.8 mm at 0.005, the tight known-truth sequences 12.7
#: -> 11.6 mm on average.
FRAME0_LEARNING_RATE = 0.005

#: The winning facing candidate: loss, pose ``(1, J', 3)``, translation ``(1, 3)``, yaw
#: (radians) and pitch (degrees).
Facing = tuple[float, FloatArray, FloatArray, float, float]


def _widest_axis(points: FloatArray) -> float:
    """Angle (radians) of the widest horizontal axis of ``points`` ``(n, 3)``, modulo pi."""
    xy = points[:, :2] - points[:, :2].mean(0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    wide = vecs[:, -1]
    return float(np.arctan2(wide[1], wide[0]))


def facing_candidates(points: FloatArray, offsets_deg: tuple[float, ...] = (0.0,),
                      ) -> FloatArray:
    """Root yaws (radians, in (-pi, pi]) a body inside ``points`` may face.

    The widest horizontal axis of a standing person is the shoulders (Anny's X at yaw 0): a
    body turned by yaw ``a`` about Z has it at angle ``a`` modulo pi, so its facing is ``a``
    or ``a + pi``. The axis can sit 10-15 degrees off the shoulders (arms, a skirt's hem),
    so each facing is also tried turned by ``offsets_deg``. A long stride spreads the legs
    along the facing and makes the whole body widest front to back, so the widest axis of
    the chest (:data:`CHEST_BAND`) is tried too when it differs from the whole body's by more
    than :data:`DISTINCT_AXES_DEG`.

    Parameters
    ----------
    points : (n, 3) float
        One frame of the clothing, Z-up.
    offsets_deg : tuple of float
        Turns tried around each of the two facings, degrees (0 is the axis itself).

    Returns
    -------
    (2 * len(offsets_deg) * k,) float64
        For the whole body's axis, then (``k = 2``) the chest's: both facings for the first
        offset, then both for the next, and so on.
    """
    z = points[:, 2]
    low, high = z.min() + np.multiply(CHEST_BAND, np.ptp(z))
    axes = [_widest_axis(points)]
    chest = points[(z > low) & (z < high)]
    if len(chest) >= 3:
        other = _widest_axis(chest)
        apart = abs(np.angle(np.exp(2j * (other - axes[0])))) / 2  # modulo pi
        if np.degrees(apart) > DISTINCT_AXES_DEG:
            axes.append(other)
    yaws = np.array([axis + np.radians(d) + flip for axis in axes for d in offsets_deg
                     for flip in (0.0, np.pi)])
    return np.asarray(np.pi - np.mod(np.pi - yaws, 2 * np.pi))


def root_start(yaw: float, pitch_deg: float) -> FloatArray:
    """The root rotation of a facing candidate: turned by ``yaw`` about Z, then tilted
    forward by ``pitch_deg`` about the turned body's X (Anny faces -Y at rest).

    Parameters
    ----------
    yaw : float
        Radians (:func:`facing_candidates`).
    pitch_deg : float
        Degrees, positive forward (:data:`INIT_PITCHES`).

    Returns
    -------
    (3,) float64
        A rotation vector (``(0, 0, yaw)`` when upright).
    """
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_euler("ZX", [yaw, np.radians(pitch_deg)]).as_rotvec(),
                      dtype=np.float64)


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
                       fit_shape=False, fit_pose=False, lr=LEARNING_RATE)
    objective.outside_scale = 0.2
    p, t, _, loss = _adam(objective, f0, p, t, logits, o.init_iterations // 2,
                          fit_shape=False, lr=LEARNING_RATE)
    return loss, p, t


def best_facings(objective: _Objective, f0: IntArray, cloth0: FloatArray, trans: FloatArray,
                 logits: FloatArray, o: EstimationOptions, say: Callable[[str], None],
                 ) -> list[Facing]:
    """Every facing candidate of frame 0 through :func:`_facing_fit`: the best of each facing.

    A facing is one of the two directions along one axis (:func:`facing_candidates`: the
    whole body's, and the chest's where it differs). The upright candidates are fitted
    first; each facing's best is then also tried at the further pitches
    (:data:`INIT_PITCHES`). Every facing's best is returned, because this short fit, without
    the arms and from straight legs, does not tell them apart on a closed surface in a hard
    pose: on the capture-like known truth of the dance CC 005_02 (legs crossed, leaning) the
    wrong facing scored 19.5 against 20.8, and only frame 0's whole start, which
    :func:`clothlayer.estimation.pipeline.estimate_body` runs from each, separates them
    (arms placed, frame 0 fitted: 18.7 against 50.7); on female_elegantsuit01 under that
    dance the true facing was on the chest's axis, which the short fit had not preferred.

    Parameters
    ----------
    f0 : (1,) int
        Frame 0.
    cloth0 : (n, 3) float
        Frame 0's clothing.
    trans : (1, 3) float
        The root's start.
    logits : (S,) float
        The shape (fixed here).
    say : callable
        Receives one line per candidate.

    Returns
    -------
    list of Facing
        Each facing's best loss, pose, translation, yaw and pitch, the lowest upright loss
        first (2 or 4).
    """
    yaws = facing_candidates(cloth0, INIT_YAW_OFFSETS)  # the two facings alternate
    # a candidate's group: its axis (whole body, chest) and which of that axis's facings
    group = [(i // (2 * len(INIT_YAW_OFFSETS)), i % 2) for i in range(len(yaws))]
    upright: list[Facing] = []
    for yaw in yaws:  # a few candidates: inherent
        loss, p, t = _facing_fit(objective, f0, yaw, INIT_PITCHES[0], trans, logits, o)
        say(f"init: facing {np.degrees(yaw):.1f} deg, pitch {INIT_PITCHES[0]:.1f} deg "
            f"-> loss {loss:.4f}")
        upright.append((loss, p, t, float(yaw), INIT_PITCHES[0]))
    # each facing's best upright candidate, the lowest loss first
    sides = sorted((min((i for i in range(len(yaws)) if group[i] == g),
                        key=lambda i: upright[i][0]) for g in sorted(set(group))),
                   key=lambda i: upright[i][0])
    best: list[Facing] = []
    for side in sides:
        winner = upright[side]
        for pitch in INIT_PITCHES[1:]:  # a further tilt, on this facing's candidates
            for i, yaw in enumerate(yaws):
                if group[i] != group[side]:
                    continue
                loss, p, t = _facing_fit(objective, f0, yaw, pitch, trans, logits, o)
                say(f"init: facing {np.degrees(yaw):.1f} deg, pitch {pitch:.1f} deg "
                    f"-> loss {loss:.4f}")
                if loss < winner[0]:
                    winner = (loss, p, t, float(yaw), float(pitch))
        best.append(winner)
    return best


def bent_legs(objective: _Objective, f0: IntArray, best: Facing, trans: FloatArray,
              logits: FloatArray, o: EstimationOptions, say: Callable[[str], None],
              ) -> tuple[float, FloatArray, FloatArray] | None:
    """A facing refitted from each of :data:`_LEG_STARTS`.

    Parameters
    ----------
    best : Facing
        One of :func:`best_facings`.
    trans : (1, 3) float
        The root's start.
    logits : (S,) float
    say : callable

    Returns
    -------
    tuple or None
        The lowest loss, pose ``(1, J', 3)`` and translation ``(1, 3)`` of a bent-legged
        start that scored lower than ``best``; None when none did.
    """
    bent: tuple[float, FloatArray, FloatArray] | None = None
    for name, legs in _LEG_STARTS.items():  # a few: inherent
        loss, p, t = _facing_fit(objective, f0, best[3], best[4], trans, logits, o, legs)
        say(f"init: legs {name} -> loss {loss:.4f}")
        if loss < (best[0] if bent is None else bent[0]):
            bent = (loss, p, t)
    return bent


def fit_frame0(objective: _Objective, f0: IntArray, pose: FloatArray, trans: FloatArray,
               logits: FloatArray, o: EstimationOptions,
               ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Frame 0's pose, then with the shape freed, from ``pose`` ``(1, J', 3)`` and ``trans``
    ``(1, 3)``; the pose, translation, shape logits ``(S,)`` and loss (:func:`_adam`)."""
    p, t, _, _ = _adam(objective, f0, pose, trans, logits, o.init_iterations // 2,
                       fit_shape=False, lr=FRAME0_LEARNING_RATE)
    return _adam(objective, f0, p, t, logits, o.init_iterations // 2, fit_shape=True,
                 lr=LEARNING_RATE, pose_lr=FRAME0_LEARNING_RATE / 2)
