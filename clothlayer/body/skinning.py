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

#: Frames per chunk when skinning: the (n, chunk, 3, 4) blend of a 10k-vertex garment then
#: stays a few MB and is consumed while still in cache (8 measured fastest of 8, 32, 64).
_FRAME_CHUNK = 8
#: Points (vertices x frames) unposed per chunk, so that memory does not grow with the frames:
#: 4 frames of a 10k-vertex garment, whose blend and LAPACK's copies take ~10 MB. Measured on
#: 175 frames of 10k vertices: 0.20 s, as fast as 64-frame chunks (0.23 s), which held a
#: (n, 64, 3, 4) blend and its copies, 120 MiB, 3x the offset matrix (issue 21).
_UNSKIN_POINTS = 40_000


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


def _dense_columns(weights: sparse.csr_matrix) -> tuple[FloatArray, IntArray]:
    """The non-zero columns of skinning weights as a dense (n, J') matrix and their indices.

    A garment is skinned by a few of the body's joints (a skirt by ~15 of Anny's 104), so a
    dense BLAS product over those columns beats a sparse product over all of them.
    """
    w = sparse.csr_matrix(weights)
    cols = np.unique(w.indices)
    return np.asarray(w[:, cols].toarray()), cols


def _blend_affine(dense: FloatArray, cols: IntArray, joint_transforms: FloatArray) -> FloatArray:
    """Blended 3x4 affine parts, laid out (n, T, 3, 4) for the products that follow."""
    t = joint_transforms.shape[0]
    per_joint = joint_transforms[:, cols, :3, :].reshape(t, len(cols), 12)
    flat = np.ascontiguousarray(per_joint.transpose(1, 0, 2)).reshape(len(cols), t * 12)
    return (dense @ flat).reshape(dense.shape[0], t, 3, 4)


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
    dense, cols = _dense_columns(weights)
    affine = _blend_affine(dense, cols, joint_transforms)  # (n, T, 3, 4)
    t, n = joint_transforms.shape[0], dense.shape[0]
    out = np.zeros((t, n, 4, 4))
    out[..., :3, :] = affine.transpose(1, 0, 2, 3)
    out[..., 3, 3] = 1.0
    return out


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
    dense, cols = _dense_columns(weights)
    out = np.empty((t, dense.shape[0], 3))
    per_frame = np.ndim(rest) == 3
    for start in range(0, t, _FRAME_CHUNK):
        stop = min(start + _FRAME_CHUNK, t)
        m = _blend_affine(dense, cols, joint_transforms[start:stop])  # (n, t', 3, 4)
        p = rest[start:stop].transpose(1, 0, 2) if per_frame else rest[:, None, :]
        # x = A p + b as three multiply-adds: numpy's einsum for this is 5x slower
        x = m[..., 0] * p[..., 0:1]
        x += m[..., 1] * p[..., 1:2]
        x += m[..., 2] * p[..., 2:3]
        x += m[..., 3]
        out[start:stop] = x.transpose(1, 0, 2)
    return out


def unskin(
    weights: sparse.csr_matrix, joint_transforms: FloatArray, posed: FloatArray, *,
    frames: IntArray | None = None, out: FloatArray | None = None,
) -> FloatArray:
    """Unpose points with the inverse of their blended LBS transforms, chunked over frames.

    Parameters
    ----------
    weights : (n, J) sparse
    joint_transforms : (T, J, 4, 4) float
    posed : (T, n, 3) float
    frames : (T',) int, optional
        Unpose only these frames (of both ``joint_transforms`` and ``posed``), in this order,
        without copying the others; default all.
    out : (T', n, 3) float64, optional
        Where to write the result (e.g. rows of a larger preallocated matrix).

    Returns
    -------
    (T', n, 3) float64
        The points in the standard pose (``out`` when given).
    """
    dense, cols = _dense_columns(weights)
    n = dense.shape[0]
    picked = np.arange(joint_transforms.shape[0]) if frames is None else np.asarray(frames)
    t = len(picked)
    if out is None:
        out = np.empty((t, n, 3))
    elif out.shape != (t, n, 3) or out.dtype != np.float64:
        raise ValueError(f"out must be a float64 array of shape {(t, n, 3)}, not "
                         f"{out.dtype} {out.shape}")
    chunk = max(1, _UNSKIN_POINTS // max(n, 1))
    for start in range(0, t, chunk):
        idx = picked[start:start + chunk]
        m = _blend_affine(dense, cols, joint_transforms[idx])  # (n, t', 3, 4)
        rhs = posed[idx].transpose(1, 0, 2) - m[..., 3]
        x = np.linalg.solve(m[..., :3], rhs[..., None])[..., 0]  # (n, t', 3)
        out[start:start + len(idx)] = x.transpose(1, 0, 2)
    return out
