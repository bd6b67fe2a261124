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
