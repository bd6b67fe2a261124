"""Linear blend skinning for synthesis: float32 products over all frames at once, no loop.

:func:`clothlayer.body.skinning.skin` (float64, chunked over frames) stays the reference and
the path body estimation uses; synthesis poses here. LBS of a point ``p`` with weights ``w_j``
is ``x_t = Σ_j w_j (A_tj p + b_tj)``, linear in both the weights and the transforms, so:

- a point fixed in the rest pose (the body, the mean garment) is one product for every frame:
  ``Q @ M`` with ``Q[i, (j, c)] = w_ij [p_i, 1]_c`` ``(n, 4J')`` and
  ``M[(j, c), (t, r)] = T_tj[r, c]`` ``(4J', 3T)``: a BLAS product when the points use few
  joints (a garment), a sparse one when each uses a few of many (the body);
- a per-frame displacement ``d_t`` of a point (the PCA offsets) adds ``A_t d_t`` with the
  blended linear parts ``A_t = Σ_j w_j A_tj``: one BLAS product ``(n, J') @ (J', 9T)`` and three
  multiply-adds over all frames.

The transforms' translations are taken relative to the root joint's in each frame, which is
added back in float64: a walk carries the body tens of metres from the origin, where float32's
spacing is a few µm; near the body it is below 0.1 µm. Measured against the float64 reference
(``tests/clothlayer/test_synthesis_precision.py``): well inside 0.1 mm.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from clothlayer.typed import FloatArray, IntArray

#: Dense (BLAS) products beat scipy's sparse ones when the points' joints are at most this many
#: times their non-zero weights per point: sgemm ran ~25x more multiply-adds a second than
#: ``csr_matvecs`` here (Anny's body: 104 joints, 3.5 weights a vertex -> sparse, 0.44 s
#: against 0.60 s dense for 1,000 frames; the 10k skirt: 12 joints, 4.2 a vertex -> dense).
_DENSE_RATIO = 10.0


def _used_joints(weights: sparse.csr_matrix) -> tuple[sparse.csr_matrix, IntArray]:
    """The weights restricted to the joints any point uses, and those joints' indices."""
    w = sparse.csr_matrix(weights)
    cols = np.unique(w.indices)
    return sparse.csr_matrix(w[:, cols]), cols


def _local(joint_transforms: FloatArray, cols: IntArray) -> tuple[FloatArray, FloatArray]:
    """The (T, J', 3, 4) affine parts of the used joints with translations relative to each
    frame's root joint, and that origin ``(T, 3)`` float64."""
    t = np.asarray(joint_transforms, dtype=np.float64)
    origin = t[:, 0, :3, 3].copy()
    affine = t[:, cols, :3, :].copy()
    affine[..., 3] -= origin[:, None, :]
    return affine, origin


def pose_rest_local(weights: sparse.csr_matrix, joint_transforms: FloatArray,
                    rest: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pose points fixed in the rest pose with LBS, every frame in one float32 product, about
    each frame's root joint.

    Parameters
    ----------
    weights : (n, J) sparse
        Skinning weights of the points (rows sum to 1).
    joint_transforms : (T, J, 4, 4) float
        Skinning transforms per frame.
    rest : (n, 3) float
        The points in the rest pose.

    Returns
    -------
    local : (T, n, 3) float32
        The posed points minus ``origin``: near the body, where float32's spacing is below
        0.1 µm (:class:`~clothlayer.synthesis.collision.BodySurface` queries them as they are).
    origin : (T, 3) float64
        Each frame's root joint translation.
    """
    w, cols = _used_joints(weights)
    affine, origin = _local(joint_transforms, cols)
    n_t, n, n_j = affine.shape[0], w.shape[0], len(cols)
    a32 = affine.astype(np.float32)
    homogeneous = np.c_[np.asarray(rest, dtype=np.float64), np.ones(n)]
    if n_j <= _DENSE_RATIO * w.nnz / max(n, 1):
        m = np.ascontiguousarray(a32.transpose(0, 2, 1, 3)).reshape(3 * n_t, 4 * n_j)
        q = (w.toarray()[:, :, None] * homogeneous[:, None, :]).reshape(n, 4 * n_j)
        local = (m @ q.astype(np.float32).T).reshape(n_t, 3, n).transpose(0, 2, 1)
    else:
        m = np.ascontiguousarray(a32.transpose(1, 3, 0, 2)).reshape(4 * n_j, 3 * n_t)
        coo = w.tocoo()
        q_sparse = sparse.csr_matrix(
            ((coo.data[:, None] * homogeneous[coo.row]).ravel().astype(np.float32),
             (np.repeat(coo.row, 4), (4 * coo.col[:, None] + np.arange(4)).ravel())),
            shape=(n, 4 * n_j))
        local = np.asarray(q_sparse @ m).reshape(n, n_t, 3).transpose(1, 0, 2)
    return local, origin


def pose_rest(weights: sparse.csr_matrix, joint_transforms: FloatArray,
              rest: FloatArray) -> FloatArray:
    """Pose points fixed in the rest pose with LBS, every frame in one float32 product.

    Parameters
    ----------
    weights : (n, J) sparse
        Skinning weights of the points (rows sum to 1).
    joint_transforms : (T, J, 4, 4) float
        Skinning transforms per frame.
    rest : (n, 3) float
        The points in the rest pose.

    Returns
    -------
    (T, n, 3) float64
        Equal to :func:`clothlayer.body.skinning.skin` to float32 precision near the body.
    """
    local, origin = pose_rest_local(weights, joint_transforms, rest)
    out = local.astype(np.float64)
    out += origin[:, None, :]
    return out


def rotate(weights: sparse.csr_matrix, joint_transforms: FloatArray,
           displacement: FloatArray) -> FloatArray:
    """Blended linear parts applied to per-frame displacements, ``A_t d_t``, all frames at once.

    Parameters
    ----------
    weights : (n, J) sparse
        Skinning weights of the points (rows sum to 1).
    joint_transforms : (T, J, 4, 4) float
    displacement : (T, n, 3) float
        Per-frame displacements in the rest pose.

    Returns
    -------
    (T, n, 3) float32
    """
    d = np.asarray(displacement, dtype=np.float32).transpose(0, 2, 1)
    return np.ascontiguousarray(_rotate_coordinates(weights, joint_transforms, d)
                                .transpose(0, 2, 1))


def _rotate_coordinates(weights: sparse.csr_matrix, joint_transforms: FloatArray,
                        d: FloatArray) -> FloatArray:
    """:func:`rotate` with the coordinates ahead of the points: ``d (T, 3, n)`` float32 ->
    ``(T, 3, n)`` float32, the layout the products make (no transposed copies)."""
    w, cols = _used_joints(weights)
    n_t, n = len(joint_transforms), w.shape[0]
    linear = np.asarray(joint_transforms)[:, cols, :3, :3].astype(np.float32)  # (T, J', 3, 3)
    # (T·9, J') @ (J', n): the blended linear part laid out (T, r, c, n)
    flat = np.ascontiguousarray(linear.transpose(0, 2, 3, 1)).reshape(9 * n_t, len(cols))
    blended = (flat @ w.toarray().astype(np.float32).T).reshape(n_t, 3, 3, n)
    # (T, 3, n): x_r = Σ_c A_rc d_c as three multiply-adds over every frame and point, one
    # temporary reused
    out = blended[:, :, 0] * d[:, None, 0]
    term = np.empty_like(out)
    for c in (1, 2):
        np.multiply(blended[:, :, c], d[:, None, c], out=term)
        out += term
    return out


def repose(weights: sparse.csr_matrix, joint_transforms: FloatArray, rest: FloatArray,
           displacement: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pose rest points carrying per-frame displacements: ``LBS(rest + d_t)``.

    Parameters
    ----------
    weights : (n, J) sparse
    joint_transforms : (T, J, 4, 4) float
    rest : (n, 3) float
        The points' rest positions (for a garment: anchors plus the mean offset).
    displacement : (T, n, 3) float
        Per-frame displacements from ``rest`` (the offsets minus their mean).

    Returns
    -------
    posed : (T, n, 3) float64
        ``LBS(rest + d_t)``, C-contiguous.
    carried : (T, n, 3) float64
        ``LBS(rest)``: the rest points carried by the motion alone, C-contiguous.
    """
    return _repose(weights, joint_transforms, rest,
                   np.asarray(displacement, dtype=np.float32).transpose(0, 2, 1))


def repose_coordinates(weights: sparse.csr_matrix, joint_transforms: FloatArray,
                       rest: FloatArray, displacement: FloatArray
                       ) -> tuple[FloatArray, FloatArray]:
    """:func:`repose` of displacements laid out ``(T, 3, n)`` (coordinates ahead of points:
    the PCA decode with its components reordered so, :func:`coordinates_first`)."""
    return _repose(weights, joint_transforms, rest, np.asarray(displacement, dtype=np.float32))


def coordinates_first(components: FloatArray) -> FloatArray:
    """PCA components ``(k, 3 n)`` (points ahead of coordinates) reordered ``(k, 3, n)`` and
    flattened, so that ``coefficients @ them`` is the decode laid out ``(T, 3, n)``."""
    k = len(components)
    return np.ascontiguousarray(np.asarray(components).reshape(k, -1, 3).transpose(0, 2, 1)
                                ).reshape(k, -1)


def _repose(weights: sparse.csr_matrix, joint_transforms: FloatArray, rest: FloatArray,
            d: FloatArray) -> tuple[FloatArray, FloatArray]:
    local, origin = pose_rest_local(weights, joint_transforms, rest)
    n_t, n = local.shape[:2]
    # summed in float32 about the root joint, where both terms are near the body, in the
    # products' (T, 3, n) layout; each float64 result written once, its origin added on the way
    moved = _rotate_coordinates(weights, joint_transforms, d)
    moved += local.transpose(0, 2, 1)
    posed = np.empty((n_t, n, 3))
    np.add(moved.transpose(0, 2, 1), origin[:, None, :], out=posed)
    del moved
    carried = np.empty((n_t, n, 3))
    np.add(local, origin[:, None, :], out=carried)
    return posed, carried
