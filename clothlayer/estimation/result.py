"""What :func:`clothlayer.estimation.estimate_body` returns, and its clock of the stages."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from clothlayer.sequence import BodySequence
from clothlayer.typed import FloatArray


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
        :func:`_place_arms`) and ``frame 0 fitted`` (full outside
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
