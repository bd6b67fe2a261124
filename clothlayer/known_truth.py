"""Clothed captures whose body is known: the test bed of body estimation.

A capture stage sees the whole dressed actor: garment where there is one, tight clothing or
skin elsewhere. :func:`dressed_capture` builds that surface from a generated sequence (its
garment plus the true body pushed out by a few millimetres wherever the garment does not
cover it), so an estimate can be scored against the body that made it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from clothlayer.body.anny_model import AnnyBody
from clothlayer.sequence import BodySequence, MeshSequence, Sequence
from clothlayer.typed import FloatArray


@dataclass(frozen=True)
class DressedCapture:
    """A captured-looking clothed surface and the truth behind it.

    Attributes
    ----------
    clothing : MeshSequence
        Garment plus uncovered skin, one topology.
    truth : BodySequence
    truth_vertices : (T, V, 3) float64
    """

    clothing: MeshSequence
    truth: BodySequence
    truth_vertices: FloatArray


def dressed_capture(sequence: Sequence, body: AnnyBody, *, skin_offset: float = 0.004,
                    cover_radius: float = 0.03) -> DressedCapture:
    """Combine a generated garment with the uncovered part of its (known) body.

    Parameters
    ----------
    sequence : Sequence
        A generated sequence (:mod:`clothlayer.synthetic`) with pose and translation.
    body : AnnyBody
        The body model of ``sequence.body``.
    skin_offset : float
        Metres the visible skin (tight clothing) lies above the true body.
    cover_radius : float
        A body vertex whose nearest garment vertex on frame 0 is closer than this, or which
        lies inside the garment, is hidden by the garment.
    """
    from clothlayer.estimation import vertex_normals

    truth = sequence.body
    assert truth.pose is not None and truth.translation is not None
    verts = body.posed_vertices(truth.shape, truth.pose, truth.translation)
    normals = vertex_normals(verts, body.faces)
    skin = verts + skin_offset * normals
    garment = sequence.clothing
    g_normals = vertex_normals(garment.vertices, garment.faces)
    dist, idx = cKDTree(garment.vertices[0]).query(verts[0])
    inside = np.einsum("vk,vk->v", verts[0] - garment.vertices[0][idx], g_normals[0][idx]) < 0
    # inside a garment's normal field only counts near it (an open skirt's plane extends far)
    hidden = (dist < cover_radius) | (inside & (dist < 0.25)
                                      & (verts[0, :, 2] <= garment.vertices[0, :, 2].max())
                                      & (verts[0, :, 2] >= garment.vertices[0, :, 2].min()))
    keep_faces = ~hidden[body.faces].any(axis=1)
    used = np.unique(body.faces[keep_faces])
    remap = -np.ones(body.n_vertices, dtype=np.int64)
    remap[used] = np.arange(len(used))
    faces = np.concatenate([remap[body.faces[keep_faces]], garment.faces + len(used)])
    vertices = np.concatenate([skin[:, used], garment.vertices], axis=1)
    clothing = MeshSequence(vertices, faces, fps=garment.fps, source=f"{sequence.name}+skin")
    return DressedCapture(clothing, truth, verts)


def joint_positions(body: AnnyBody, shape: dict[str, float], pose: FloatArray,
                    translation: FloatArray) -> FloatArray:
    """World positions of every bone head, ``(T, J, 3)``."""
    import torch

    m = body.torch_model()
    with torch.no_grad():
        out = m(pose_parameters=body.pose_matrices(pose, translation),
                phenotype_kwargs=dict(zip(body.shape_names, body.shape_vector(shape),
                                          strict=True)))
    return np.asarray(out["bone_poses"][:, :, :3, 3].numpy(), dtype=np.float64)
