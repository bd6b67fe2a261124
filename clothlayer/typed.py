"""Array type aliases used in signatures across the package.

Shapes are documented in each docstring (trimesh style); these aliases only name the dtype.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating[Any]]
IntArray = NDArray[np.integer[Any]]
BoolArray = NDArray[np.bool_]
