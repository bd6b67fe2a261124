"""From a trained model to a new clothing sequence (paper §5), in stages:

- :mod:`.bounds`: the regression kept inside the space it learned (bounded extrapolation);
- :mod:`.collision`: garment vertices inside the body moved out, with their neighbours;
- :mod:`.quality`: the quality report and verdict every result carries;
- :mod:`.pipeline`: :func:`synthesize`, which runs them.
"""

from clothlayer.synthesis.pipeline import (
    RANGE_TOLERANCE,
    SynthesisResult,
    range_warnings,
    synthesize,
)
from clothlayer.synthesis.quality import QualityReport

__all__ = ["RANGE_TOLERANCE", "QualityReport", "SynthesisResult", "range_warnings", "synthesize"]
