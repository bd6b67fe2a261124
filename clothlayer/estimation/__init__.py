"""Body estimation under clothing (moved to :mod:`clothlayer.estimation.pipeline`; split next)."""

from clothlayer.estimation.pipeline import *  # noqa: F403
from clothlayer.estimation.pipeline import (  # noqa: F401
    _ARM_BONES,
    _ARM_STARTS,
    _LEG_STARTS,
    _adam,
    _arm_start,
    _bend_legs,
    _hand_weight,
    _Objective,
)
