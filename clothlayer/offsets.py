"""The offset clothing layer (paper Eq. 3–4) and its inverse.

Given the fuzzy association (indices I, weights w) of every clothing vertex to body vertices,
a clothing vertex is unposed with the blend of its associated body vertices' LBS transforms,
``ṽ_C = (Σ_i w_i G_{I[i]}(θ))⁻¹ v_C`` (Eq. 3), and its offset is the difference to the same
blend of the unposed body vertices, ``d = ṽ_C − Σ_i w_i ṽ_B[I[i]]`` (Eq. 4). For a body given
by the model (shape + pose) the unposed body is exactly the rest body of its shape.

Reposing is the exact inverse: ``v_C = (Σ_i w_i G_{I[i]}(θ')) (Σ_i w_i ṽ'_B[I[i]] + d)`` with
any new shape's rest body ṽ'_B and any pose θ' (paper §5.1, "change body shape").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from clothlayer.body.skinning import association_matrix, skin, transfer_weights, unskin
from clothlayer.typed import FloatArray, IntArray


@dataclass(frozen=True)
class OffsetLayer:
    """The association of a garment to a body, ready to unpose and repose.

    Attributes
    ----------
    indices : (n_C, n_f) int
        Associated body vertices per clothing vertex.
    weights : (n_C, n_f) float
        Fuzzy association weights, rows sum to 1.
    body_skinning_weights : (V, J) sparse
        The body model's skinning weights.
    """

    indices: IntArray
    weights: FloatArray
    body_skinning_weights: sparse.csr_matrix

    @property
    def cloth_weights(self) -> sparse.csr_matrix:
        """Transferred skinning weights W_C = S W, ``(n_C, J)``."""
        return transfer_weights(self.body_skinning_weights, self.indices, self.weights)

    def anchors(self, body_rest: FloatArray) -> FloatArray:
        """Blend of the associated unposed body vertices, ``Σ_i w_i ṽ_B[I[i]]``.

        Parameters
        ----------
        body_rest : (V, 3) or (T, V, 3) float
            The unposed body (one shape, or per frame).

        Returns
        -------
        (n_C, 3) or (T, n_C, 3) float64
        """
        s = association_matrix(self.indices, self.weights, self.body_skinning_weights.shape[0])
        if np.ndim(body_rest) == 2:
            return np.asarray(s @ body_rest)
        t, v, _ = body_rest.shape
        flat = np.ascontiguousarray(np.transpose(body_rest, (1, 0, 2))).reshape(v, t * 3)
        return np.ascontiguousarray(np.asarray(s @ flat).reshape(-1, t, 3).transpose(1, 0, 2))

    def extract(
        self, clothing: FloatArray, joint_transforms: FloatArray, body_rest: FloatArray,
        cloth_weights: sparse.csr_matrix | None = None, *, frames: IntArray | None = None,
        out: FloatArray | None = None,
    ) -> FloatArray:
        """Offsets of every clothing frame (Eq. 3–4).

        Parameters
        ----------
        clothing : (T, n_C, 3) float
            Posed clothing frames.
        joint_transforms : (T, J, 4, 4) float
            The body's skinning transforms per frame.
        body_rest : (V, 3) or (T, V, 3) float
            The unposed body.
        cloth_weights : (n_C, J) sparse, optional
            Precomputed :attr:`cloth_weights`.
        frames : (T',) int, optional
            Only these frames, in this order (no copy of the clothing is made); default all.
        out : (T', n_C, 3) float64, optional
            Where to write the offsets (rows of a larger matrix, say).

        Returns
        -------
        (T', n_C, 3) float64
            ``out`` when given.
        """
        w_c = self.cloth_weights if cloth_weights is None else cloth_weights
        out = unskin(w_c, joint_transforms, clothing, frames=frames, out=out)
        if frames is not None and np.ndim(body_rest) == 3:
            body_rest = body_rest[frames]
        out -= self.anchors(body_rest)  # in place: a second matrix the size of the offsets less
        return out

    def repose(
        self, offsets: FloatArray, joint_transforms: FloatArray, body_rest: FloatArray,
        cloth_weights: sparse.csr_matrix | None = None,
    ) -> FloatArray:
        """Clothing frames from offsets on a (possibly new) body shape and pose.

        Parameters
        ----------
        offsets : (T, n_C, 3) float
        joint_transforms : (T, J, 4, 4) float
        body_rest : (V, 3) or (T, V, 3) float
        cloth_weights : (n_C, J) sparse, optional

        Returns
        -------
        (T, n_C, 3) float64
        """
        w_c = self.cloth_weights if cloth_weights is None else cloth_weights
        return skin(w_c, joint_transforms, self.anchors(body_rest) + offsets)


def offset_spread(offsets: FloatArray, *, overwrite: bool = False) -> FloatArray:
    """How much each clothing vertex's offset varies over frames: its RMS distance to its mean.

    A body region whose local frame carries a clothing vertex keeps that vertex's offset nearly
    constant over the frames; one the vertex only passes by does not. This is what
    :func:`clothlayer.association.most_consistent` ranks associations by.

    Parameters
    ----------
    offsets : (T, n_C, 3) float
        Offsets (Eq. 3–4) of T frames, from one or several sequences.

    overwrite : bool
        Work in ``offsets`` itself (a float64 array the caller no longer needs), instead of
        two temporaries its size.

    Returns
    -------
    (n_C,) float64
        ``sqrt(mean_t |d_t − mean_t d|²)`` per clothing vertex (metres).
    """
    d = np.asarray(offsets, dtype=np.float64)
    if overwrite and d is offsets:
        d -= d.mean(axis=0)
        np.square(d, out=d)
    else:
        d = (d - d.mean(axis=0)) ** 2
    result: FloatArray = np.sqrt(d.sum(axis=2).mean(axis=0))
    return result
