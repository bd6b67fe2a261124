"""Mesh measures the stages share: outward vertex normals, which points a clothing mesh encloses
(generalized winding number), and how far a body pokes out of the clothing."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from clothlayer.estimation.winding import SequenceWinding
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: A body vertex further than this outside the clothing counts as "outside" in the report.
OUTSIDE_REPORT_M = 0.005
#: A body vertex whose generalized winding number with respect to the clothing mesh exceeds
#: this is enclosed by it (:func:`winding_inside`, at every correspondence refresh): it never
#: counts as outside, in the objective and in the report, whatever its nearest clothing
#: vertex's normal says. Under a wide skirt the nearest capture vertex of a hidden thigh can be
#: a fingertip of the hand beside the skirt, 5-17 cm away, whose outward normal puts the thigh
#: outside the hand (known truth, skirt under CMU clip 131_01: every one of the true body's
#: 19-46 vertices outside by that test). Half-way between outside (0) and inside (1).
WINDING_INSIDE = 0.5


def vertex_normals(vertices: FloatArray, faces: IntArray) -> FloatArray:
    """Outward unit vertex normals of every frame, oriented per connected component.

    Normals are area-weighted face normals summed at vertices. Each connected component is
    flipped if its normals point, on average, towards its own centroid, so open garments
    (skirts) and meshes with inward winding both come out pointing outward.

    Parameters
    ----------
    vertices : (T, n, 3) float
    faces : (F, 3) int

    Returns
    -------
    (T, n, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[:, faces]  # (T, F, 3, 3)
    fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    n_v = v.shape[1]
    scatter = sparse.csr_matrix(
        (np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))),
        shape=(n_v, len(faces)))
    vn = np.stack([scatter @ fn[t] for t in range(len(v))])  # frames: a handful of products
    # orientation per component, decided on frame 0
    adj = sparse.csr_matrix((np.ones(faces.size * 2),
                             (np.r_[faces[:, 0], faces[:, 1], faces[:, 2],
                                    faces[:, 1], faces[:, 2], faces[:, 0]],
                              np.r_[faces[:, 1], faces[:, 2], faces[:, 0],
                                    faces[:, 0], faces[:, 1], faces[:, 2]])),
                            shape=(n_v, n_v))
    n_comp, label = connected_components(adj, directed=False)
    counts = np.bincount(label, minlength=n_comp).astype(np.float64)
    sums = np.stack([np.bincount(label, v[0, :, k], n_comp) for k in range(3)], 1)
    centroid = sums / np.maximum(counts, 1)[:, None]
    outward = np.einsum("nk,nk->n", v[0] - centroid[label], vn[0])
    sign = np.where(np.bincount(label, outward, n_comp) < 0, -1.0, 1.0)
    vn *= sign[label][None, :, None]
    return np.asarray(vn / np.maximum(np.linalg.norm(vn, axis=-1, keepdims=True), 1e-12))


def winding_inside(clothing: FloatArray, faces: IntArray, points: FloatArray,
                   threshold: float = WINDING_INSIDE) -> BoolArray:
    """Which points the clothing mesh encloses, by its generalized winding number.

    The fast winding number (Barill et al. 2018) works on open and overlapping surfaces:
    about 1 inside a closed surface, 0 outside, in between near a hole (inside a skirt's
    bell, open at the hem, 0.4-0.8 on the known-truth capture), 2 where two closed surfaces
    overlap. One frame; :class:`~clothlayer.estimation.winding.SequenceWinding` keeps each
    frame's hierarchy for repeated queries.

    Parameters
    ----------
    clothing : (n, 3) float
        One frame of the clothing.
    faces : (F, 3) int
    points : (m, 3) float
    threshold : float

    Returns
    -------
    (m,) bool
        Winding number above ``threshold``.
    """
    return SequenceWinding(np.asarray(clothing)[None], faces, threshold).inside(0, points)


def outside_report(body_vertices: FloatArray, clothing: FloatArray, normals: FloatArray,
                   threshold: float = OUTSIDE_REPORT_M, mask: BoolArray | None = None,
                   body_normals: FloatArray | None = None, faces: IntArray | None = None,
                   winding: float = WINDING_INSIDE, inside: SequenceWinding | None = None,
                   ) -> tuple[FloatArray, FloatArray]:
    """How far the body pokes out of the clothing, per frame.

    The signed distance of a body vertex is its offset from the nearest clothing vertex
    along that vertex's outward normal (positive outside). With ``body_normals``, a body
    vertex whose normal disagrees with that clothing vertex's (the objective's normal
    check) found another surface and is never outside; with ``faces``, neither is a body
    vertex the clothing encloses (:func:`winding_inside` above ``winding``, as in the
    objective).

    Parameters
    ----------
    body_vertices : (T, V, 3) float
    clothing : (T, n, 3) float
    normals : (T, n, 3) float
        Outward clothing normals (:func:`vertex_normals`).
    threshold : float
        Metres beyond which a vertex counts as outside.
    mask : (V,) bool, optional
        The body vertices counted (default all).
    body_normals : (T, V, 3) float, optional
        Outward body normals, for the normal check (default: no check).
    faces : (F, 3) int, optional
        The clothing's triangles, for the winding check (default: no check).
    winding : float
        Its threshold (0: no check).
    inside : SequenceWinding, optional
        The clothing's winding tests, already built (the objective's); default: built here
        from ``faces`` and ``winding``.

    Returns
    -------
    fraction : (T,) float64
        Fraction of body vertices more than ``threshold`` outside.
    max_mm : (T,) float64
        The largest signed distance, mm (negative when the body is inside everywhere).
    """
    from scipy.spatial import cKDTree

    if inside is None and faces is not None and winding > 0:
        inside = SequenceWinding(clothing, faces, winding)
    frac = np.empty(len(body_vertices))
    worst = np.empty(len(body_vertices))
    for k in range(len(body_vertices)):  # one KD-tree per frame
        _, idx = cKDTree(clothing[k]).query(body_vertices[k])
        s = np.einsum("vk,vk->v", body_vertices[k] - clothing[k][idx], normals[k][idx])
        if body_normals is not None:
            agree = np.einsum("vk,vk->v", body_normals[k], normals[k][idx]) > 0
            s = np.where(agree, s, -np.inf)
        if inside is not None:  # only a vertex outside by its normal can be enclosed after all
            out = np.flatnonzero(s > 0)
            s[out[inside.inside(k, body_vertices[k][out])]] = -np.inf
        if mask is not None:
            s = s[np.asarray(mask, dtype=bool)]
        frac[k] = float((s > threshold).mean())
        worst[k] = float(s.max() * 1000.0)
    return frac, worst
