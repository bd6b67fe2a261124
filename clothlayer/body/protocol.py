"""The body-model protocol: what the rest of the library needs from a statistical body.

A body model maps a shape (named parameters) to rest vertices, and a pose (per-joint rotation
vectors plus a root translation) to per-joint skinning transforms. Everything else, the
per-vertex blended transforms G(θ) of linear blend skinning, unposing (paper Eq. 1) and
reposing, is computed in :mod:`clothlayer.body.skinning` from the skinning weights, as batched
matrix products.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from scipy import sparse

from clothlayer.typed import FloatArray, IntArray


@runtime_checkable
class BodyModel(Protocol):
    """A statistical body with linear blend skinning.

    Attributes
    ----------
    name : str
        Identifier stored in model manifests (``"anny:<topology>"``).
    joint_names : list of str
        The J joints, in pose order.
    shape_names : list of str
        Names of the shape parameters.
    faces : (F, 3) int64
        Triangles of the body mesh.
    skinning_weights : (V, J) scipy.sparse.csr_matrix
        Linear blend skinning weights, rows sum to 1.
    """

    name: str
    joint_names: list[str]
    shape_names: list[str]
    faces: IntArray
    skinning_weights: sparse.csr_matrix

    @property
    def n_vertices(self) -> int:
        """Number of body vertices V."""
        ...

    def rest_vertices(self, shape: Mapping[str, float]) -> FloatArray:
        """Return the body in the standard pose for a shape, ``(V, 3)``."""
        ...

    def joint_transforms(
        self, shape: Mapping[str, float], pose: FloatArray, translation: FloatArray,
        *, float32: bool = False,
    ) -> FloatArray:
        """Return the skinning transforms ``(T, J, 4, 4)`` that carry rest to posed space.

        Parameters
        ----------
        shape : mapping of str to float
        pose : (T, J, 3) float
            Local joint rotations as rotation vectors.
        translation : (T, 3) float
            Root translation.
        float32 : bool
            The kinematics may run in float32 about the root, the translation added in
            float64 (synthesis's, which poses in float32); a model may ignore it.
        """
        ...
