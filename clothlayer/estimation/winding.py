"""Which points each frame of the clothing encloses, by its generalized winding number (warp).

Body estimation asks, at every refresh of its correspondences, which body vertices the clothing
encloses (:func:`clothlayer.estimation.geometry.winding_inside`), thousands of times per
sequence against the same few hundred frames. libigl's fast winding number builds its tree
over the mesh on every call: on crane (20,000 triangles) that was 87 ms for 1,229 points,
nearly half of the estimation's time. Here each frame's mesh and its hierarchy are built once
(warp's BVH with the winding-number dipoles, Barill et al. 2018, the same approximation as
libigl's) and every later query costs only the points.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from clothlayer.typed import BoolArray, FloatArray, IntArray

#: Order of the fast winding number's far-field approximation (warp's ``accuracy``, libigl's
#: default beta = 2: a triangle cluster farther than twice its radius is one dipole).
_ACCURACY = 2.0


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    """The warp kernel: 1 where the mesh's winding number at a point exceeds a threshold."""
    from clothlayer.body.anny_model import configure_warp

    configure_warp()

    import warp as wp

    @wp.kernel
    def inside(  # type: ignore[no-untyped-def]
        mesh: wp.uint64,  # type: ignore[name-defined]
        points: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        threshold: float,
        out: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
    ):
        tid = wp.tid()
        # the sign comes from the winding number over the whole mesh whatever max_dist
        q = wp.mesh_query_point_sign_winding_number(mesh, points[tid], 1.0e6, _ACCURACY,
                                                    threshold)
        flag = 0
        if q.result and q.sign < 0.0:  # type: ignore[attr-defined]
            flag = 1
        out[tid] = flag

    return inside


class SequenceWinding:
    """Winding-number inside tests against every frame of one mesh sequence.

    Parameters
    ----------
    vertices : (T, n, 3) float
        The sequence, one topology.
    faces : (F, 3) int
    threshold : float
        A point whose winding number exceeds it is inside (0.5: the majority rule).

    Notes
    -----
    A frame's mesh is built on its first query and kept (a few megabytes per frame of a
    capture).
    """

    def __init__(self, vertices: FloatArray, faces: IntArray, threshold: float) -> None:
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(np.asarray(faces, dtype=np.int32).ravel())
        self.threshold = float(threshold)
        self._meshes: dict[int, Any] = {}

    def _mesh(self, frame: int) -> Any:
        import warp as wp

        mesh = self._meshes.get(frame)
        if mesh is None:
            mesh = wp.Mesh(points=wp.array(self.vertices[frame], dtype=wp.vec3, device="cpu"),
                           indices=wp.array(self.faces, dtype=wp.int32, device="cpu"),
                           support_winding_number=True)
            self._meshes[frame] = mesh
        return mesh

    def inside(self, frame: int, points: FloatArray) -> BoolArray:
        """Which of ``points`` ``(m, 3)`` frame ``frame`` encloses, ``(m,)`` bool."""
        import warp as wp

        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        pts: Any = wp.array(np.ascontiguousarray(points, dtype=np.float32), dtype=wp.vec3,
                            device="cpu")
        out: Any = wp.zeros(len(points), dtype=wp.int32, device="cpu")
        wp.launch(_kernel(), dim=len(points),
                  inputs=[self._mesh(int(frame)).id, pts, self.threshold, out], device="cpu")
        return np.asarray(out.numpy() > 0)
