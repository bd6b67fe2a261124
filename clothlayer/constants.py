"""Tolerances and method constants, each named once with the reason for its value."""

from __future__ import annotations

# --- Association (paper §3.1) -------------------------------------------------------------
#: Rays from body vertices further than this from the clothing are not sparse pairs (paper: 15 cm).
RAY_MAX_DISTANCE_M = 0.15
#: Width of the geodesic diffusion kernel exp(-r / sigma^2), r squared geodesic distance (1 cm).
FUZZY_SIGMA_M = 0.01
#: Only vertices this close (geodesically) to a sparse pair take part in its kernel (3 cm).
FUZZY_RADIUS_M = 0.03
#: Default number of body vertices per clothing vertex (n_f); the paper shows n_f > 1 removes seams.
DEFAULT_N_FUZZY = 4

# --- Validation -------------------------------------------------------------------------
#: A person outside these heights (after unit conversion) means the units were declared wrong.
MIN_BODY_HEIGHT_M = 0.3
MAX_BODY_HEIGHT_M = 3.0
#: Metres per declared unit.
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}

# --- Regression (paper §3.3) ---------------------------------------------------------------
HIDDEN_UNITS = (60, 80)
VALIDATION_FRACTION = 0.2

# --- Numerics ------------------------------------------------------------------------------
#: Unpose followed by repose must return every vertex within this distance (float64 round-off).
SKINNING_ROUNDTRIP_TOL_M = 1e-5

# --- Synthesis (clothlayer.synthesis) -------------------------------------------------------
#: Bounded extrapolation saturates a PCA coefficient softly beyond its training range, within
#: this share of the range (the inputs saturate within the range warnings' tolerance).
COEFFICIENT_SOFTNESS = 0.05
#: Garment vertices found inside the body are moved out to this distance above its surface:
#: a few millimetres, the order of a cloth simulation's collision thickness, so that a
#: renderer's smooth shading does not show skin through the cloth.
COLLISION_MARGIN_M = 0.003
#: The push of a vertex moved out of the body fades to zero over this many rings of its
#: garment neighbours, so a fold follows it instead of tearing (edge length ratio ~ 1 + depth /
#: (rings x edge length)).
COLLISION_RINGS = 4
#: Rounds of inside tests and pushes: a vertex pushed out of one limb can land in another.
COLLISION_ROUNDS = 3
#: The inside test's first pass finds the body surface only this close (metres) to each garment
#: vertex: warp's closest-point query prunes its hierarchy to that radius, 20x cheaper than
#: an unbounded one on Anny's body (2.3 against 52 ms for 10,000 vertices). Further vertices
#: take their side from a garment neighbour (the reach is raised to more than half the
#: garment's edge length so that neighbours both that far cannot have the surface between them).
COLLISION_REACH_M = 0.01
#: ... but never above this: where the body intersects itself warp's pseudo-normal sign can
#: differ between neighbours on one side (CMU 131_01: a vertex 46 mm from the surface said
#: outside, its neighbour inside), and the further a side is found the more often it is.
COLLISION_REACH_MAX_M = 0.02

# --- Quality report (clothlayer.synthesis.quality) ------------------------------------------
#: A garment vertex deeper than this inside the body is counted (issue 20's limit: 2 mm).
PENETRATION_COUNT_MM = 2.0
#: Edge length over the training garment's: above the first a warning, above the second poor
#: (issue 20's quality limit for the simulations themselves is 1.5x).
STRETCH_WARNING = 1.2
STRETCH_POOR = 1.5
#: ...but a model cannot be held to less than its training data: warning above the training
#: data's own longest edge, poor above this multiple of it.
STRETCH_OVER_TRAINING_POOR = 1.25
#: Synthesized jitter over the training data's (its frame-weighted mean): above the first a
#: warning, the second poor. Not 1.0: the training walks' own jitter spans 1.6-3.6 mm around a
#: mean of 2.5, and a new walk like them lands at 1.05x.
JITTER_WARNING = 1.25
JITTER_POOR = 2.0
#: Fastest synthesized vertex over the training data's fastest: above 1 a warning, above this
#: poor.
SPEED_POOR = 1.5
