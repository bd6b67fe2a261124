"""Body estimation under clothing: fit Anny inside a clothed mesh sequence (no markers).

A capture stage delivers tracked meshes of a dressed actor and nothing else; the paper needs a
body B_i,k for every frame. This module fits one Anny shape per sequence and a pose and root
translation per frame, by gradient descent through Anny's own forward pass (torch):

- **Initialisation** (automatic): the clothing is expected in the library frame (metres, Z-up:
  see :mod:`clothlayer.units`); the facing comes from the horizontal PCA of the first frame
  (its widest axis is the shoulders, Anny's X; the chest's axis too when a stride makes the
  whole body widest front to back): both facings along that axis, each also
  turned by ±20° (:func:`facing_candidates`), upright, get a global and a first pose fit
  without the arms; each facing's best (two per axis) is also tilted forward by 10° and
  refitted from bent legs; the root starts at the clothing's horizontal centre with the soles on the
  clothing's lowest point. For each facing, both arms are then moved onto the clothing the
  rest of the body (the straight-legged fit's) leaves unexplained, from several start
  poses (:func:`_place_arms`), and frame 0's fit keeps them on it, from the straight and
  from a bent-legged start that scored lower (with those arms, and with arms placed on
  its own torso); the lowest loss of all wins, so the facings
  (front and back, and the two axes) are told apart by the whole fit, arms included, not by
  the first one alone.
- **Objective** per frame (``_Objective``):

  * *outside*: body vertices outside the clothing, by the signed distance to the nearest
    clothing vertex along its outward normal, with a margin (strong, quadratic); a body
    vertex whose normal disagrees with that clothing vertex's has found the wrong surface
    and is left out of this term and the next, and one the clothing encloses by its
    generalized winding number (warp, :mod:`~clothlayer.estimation.winding`) is never
    outside (under a wide skirt the nearest capture vertex can be the hand beside it);
  * *tight*: a saturating (Geman-McClure, σ = 1.5 cm) pull of every body vertex onto the
    nearest clothing point — it touches where the clothing is tight and saturates, so gives
    nothing, under wide clothing;
  * *clothing→body*: a Geman-McClure (σ = 3 cm) distance of each clothing vertex of a fixed
    uniform sample (two per body vertex, ``objective.CLOTH_SAMPLE_PER_BODY_VERTEX``) to the
    nearest body vertex — centres limbs in loose sleeves and skirts without inflating them;
  * a pose prior (stiffer for spine and neck; centred on Anny's rest pose but for the arms,
    which it holds as people in motion do, :mod:`~clothlayer.estimation.prior`), joint
    limits (bounds on rotation-vector components per bone), a weak pull of the phenotypes
    to Anny's mean, and across frames a penalty on the second difference of pose and
    translation (temporal smoothness).
  * *carry* (after frame 0): a pseudo-Huber pull of every body vertex towards frame 0's fit
    carried by the local rigid motion of the clothing around it (:func:`carry_targets`),
    weighted down where the body is far from the clothing or the fabric does not move
    rigidly.
- **Schedule**: frame 0 (the facing candidates, then the full pose); tracking frame by
  frame from the previous frame with constant-velocity extrapolation and an L-BFGS step
  onto the carried body; then the shape fitted jointly on key
  frames spread over the sequence, a whole-sequence smoothing pass over chunks of frames
  with the temporal term, and a containment pass that refits the chunks whose worst frame
  still pokes out with a stronger outside penalty (and the temporal term as much stronger).
  Every Adam stage hands on the lowest-loss
  iterate it saw, not its last one (the objective is piecewise in its correspondences, and
  Adam started at a good point can climb out of it).

The loops here run over optimisation iterations and over tracked frames (each frame starts
from the last): both inherent. Everything inside an iteration is batched over frames and
vertices.

The package follows those stages, one idea per module: :mod:`~clothlayer.estimation.options`
(what a user may set; every other value is a named constant, with the measurement behind it,
in the module of the stage that uses it: ``docs/estimation.md``),
:mod:`~clothlayer.estimation.geometry`
(normals, winding, the outside measure), :mod:`~clothlayer.estimation.objective`,
:mod:`~clothlayer.estimation.start`, :mod:`~clothlayer.estimation.arms`,
:mod:`~clothlayer.estimation.tracking`, :mod:`~clothlayer.estimation.smoothing`,
:mod:`~clothlayer.estimation.containment`, :mod:`~clothlayer.estimation.result`, and
:mod:`~clothlayer.estimation.pipeline` running them in order. Importing it imports no torch
(the web layer reads :class:`EstimationOptions`).
"""

from clothlayer.estimation.geometry import (
    OUTSIDE_REPORT_M,
    WINDING_INSIDE,
    outside_report,
    vertex_normals,
    winding_inside,
)
from clothlayer.estimation.objective import FITTED_BONES, JOINT_LIMITS
from clothlayer.estimation.options import EstimationOptions
from clothlayer.estimation.pipeline import estimate_body
from clothlayer.estimation.result import BodyEstimate
from clothlayer.estimation.start import facing_candidates, root_start
from clothlayer.estimation.tracking import carry_targets

__all__ = [
    "FITTED_BONES",
    "JOINT_LIMITS",
    "OUTSIDE_REPORT_M",
    "WINDING_INSIDE",
    "BodyEstimate",
    "EstimationOptions",
    "carry_targets",
    "estimate_body",
    "facing_candidates",
    "outside_report",
    "root_start",
    "vertex_normals",
    "winding_inside",
]
