"""Linear blend skinning as batched matrix products: blend, unpose (Eq. 1, Eq. 3) and repose.

The per-vertex blended transform of LBS is linear in the skinning weights, so the blend of the
transforms of a clothing vertex's associated body vertices (paper Eq. 3),
``Σ_i w_i G_{I[i]}(θ)``, equals LBS with transferred weights ``W_C = S W`` where ``S`` is the
(n_C, V) association matrix and ``W`` the (V, J) body skinning weights. Every transform is then
one sparse-times-dense product over all frames; nothing loops over vertices or frames.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from clothlayer.typed import FloatArray, IntArray

#: Frames per chunk when blending: bounds the (chunk, n, 4, 4) temporaries to a few hundred MB.
_FRAME_CHUNK = 256


def association_matrix(indices: IntArray, weights: FloatArray, n_body: int) -> sparse.csr_matrix:
    """Build the sparse association matrix S from per-vertex (index, weight) lists.

    Parameters
    ----------
    indices : (n, k) int
        Body vertex indices per row.
    weights : (n, k) float
        Weights per row (rows sum to 1).
    n_body : int
        Number of body vertices V.

    Returns
    -------
    (n, V) scipy.sparse.csr_matrix
    """
    n, k = indices.shape
    rows = np.repeat(np.arange(n), k)
    return sparse.csr_matrix(
        (np.asarray(weights, dtype=np.float64).ravel(), (rows, np.asarray(indices).ravel())),
        shape=(n, n_body),
    )


def transfer_weights(
    skinning_weights: sparse.csr_matrix, indices: IntArray, weights: FloatArray
) -> sparse.csr_matrix:
    """Skinning weights of points blended from body vertices: ``W_C = S W``.

    Parameters
    ----------
    skinning_weights : (V, J) sparse
        Body skinning weights.
    indices, weights : (n, k)
        Association of each point to body vertices.

    Returns
    -------
    (n, J) scipy.sparse.csr_matrix
    """
    s = association_matrix(indices, weights, skinning_weights.shape[0])
    return sparse.csr_matrix(s @ skinning_weights)


def blend_transforms(weights: sparse.csr_matrix, joint_transforms: FloatArray) -> FloatArray:
    """Per-point blended transforms ``G = W T`` for every frame.

    Parameters
    ----------
    weights : (n, J) sparse
        Skinning weights of the points.
    joint_transforms : (T, J, 4, 4) float
        Skinning transforms per frame.

    Returns
    -------
    (T, n, 4, 4) float64
    """
    t, j = joint_transforms.shape[:2]
    # (J, T*16): one sparse-dense product for all frames.
    flat = np.ascontiguousarray(joint_transforms.reshape(t, j, 16).transpose(1, 0, 2)).reshape(
        j, t * 16
    )
    blended = weights @ flat  # (n, T*16)
    return np.ascontiguousarray(
        np.asarray(blended).reshape(-1, t, 4, 4).transpose(1, 0, 2, 3)
    )


def apply_transforms(transforms: FloatArray, points: FloatArray) -> FloatArray:
    """Apply per-point affine transforms: ``x = A p + b``.

    Parameters
    ----------
    transforms : (T, n, 4, 4) float
    points : (n, 3) or (T, n, 3) float

    Returns
    -------
    (T, n, 3) float64
    """
    lin = transforms[..., :3, :3]
    return np.einsum("tnij,tnj->tni", lin, np.broadcast_to(points, transforms.shape[:2] + (3,))) + (
        transforms[..., :3, 3]
    )


def invert_transforms(transforms: FloatArray, points: FloatArray) -> FloatArray:
    """Apply the inverse of per-point affine transforms: ``p = A⁻¹ (x − b)`` (paper Eq. 1, 3).

    Blended LBS transforms are affine but not rigid, so this solves the 3×3 systems (batched
    LAPACK) instead of transposing.

    Parameters
    ----------
    transforms : (T, n, 4, 4) float
    points : (T, n, 3) float

    Returns
    -------
    (T, n, 3) float64
    """
    rhs = points - transforms[..., :3, 3]
    return np.linalg.solve(transforms[..., :3, :3], rhs[..., None])[..., 0]


def skin(weights: sparse.csr_matrix, joint_transforms: FloatArray, rest: FloatArray) -> FloatArray:
    """Pose rest points with LBS for every frame, chunked over frames.

    Parameters
    ----------
    weights : (n, J) sparse
    joint_transforms : (T, J, 4, 4) float
    rest : (n, 3) or (T, n, 3) float

    Returns
    -------
    (T, n, 3) float64
    """
    t = joint_transforms.shape[0]
    out = np.empty((t, weights.shape[0], 3))
    per_frame = np.ndim(rest) == 3
    for start in range(0, t, _FRAME_CHUNK):
        stop = min(start + _FRAME_CHUNK, t)
        g = blend_transforms(weights, joint_transforms[start:stop])
        out[start:stop] = apply_transforms(g, rest[start:stop] if per_frame else rest)
    return out


def unskin(
    weights: sparse.csr_matrix, joint_transforms: FloatArray, posed: FloatArray
) -> FloatArray:
    """Unpose points with the inverse of their blended LBS transforms, chunked over frames.

    Parameters
    ----------
    weights : (n, J) sparse
    joint_transforms : (T, J, 4, 4) float
    posed : (T, n, 3) float

    Returns
    -------
    (T, n, 3) float64
        The points in the standard pose.
    """
    t = joint_transforms.shape[0]
    out = np.empty_like(posed, dtype=np.float64)
    for start in range(0, t, _FRAME_CHUNK):
        stop = min(start + _FRAME_CHUNK, t)
        g = blend_transforms(weights, joint_transforms[start:stop])
        out[start:stop] = invert_transforms(g, posed[start:stop])
    return out
