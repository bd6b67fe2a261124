"""The Anny body model (PyPI ``anny``, Apache-2.0, built on the CC0 MakeHuman mesh).

Anny is the default body: free for commercial use, unlike SMPL-family models. Its frame is Z-up,
metres, facing −Y, pelvis at the origin. Shape is given by phenotype parameters in [0, 1]
(gender, age, muscle, weight, height, proportions); the pose by local rotations of its 104 bones
(``local-ref`` parameterisation); the root bone also carries the global translation.

Anny builds its model data into ``ANNY_CACHE_DIR`` on first use (about a minute); this module
points it at ``$CLOTHLAYER_CACHE_DIR/anny`` (default ``~/.cache/clothlayer/anny``) unless the
variable is already set, and warp's kernel cache likewise.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse

from clothlayer.body.anny_rig import SHAPE_DEFAULT, SHAPE_RANGE
from clothlayer.errors import ValidationError
from clothlayer.sequence import BodySequence, MeshSequence
from clothlayer.typed import FloatArray, IntArray

#: Topologies shipped by anny: the default one and the small ones that make fast tests.
TOPOLOGIES = (
    "anny",
    "anny-full",
    "notoes",
    "notoes_collapse10pc",
    "notoes_collapse5pc",
    "notoes_collapse3pc",
)


def cache_dir() -> Path:
    """The folder holding anny's and warp's caches (``$CLOTHLAYER_CACHE_DIR``)."""
    return Path(os.environ.get("CLOTHLAYER_CACHE_DIR", Path.home() / ".cache" / "clothlayer"))


def configure_caches() -> None:
    """Point anny and warp at the persistent cache unless the caller already chose one."""
    os.environ.setdefault("ANNY_CACHE_DIR", str(cache_dir() / "anny"))
    os.environ.setdefault("WARP_CACHE_PATH", str(cache_dir() / "warp"))


def configure_warp() -> None:
    """Set warp up before its first kernel: its kernel cache where :func:`configure_caches`
    puts it, and its INFO lines (the banner, "module loaded") off stdout, where they would land
    in a CLI's output (warp 1.19 has no ``config.quiet``, which this code had set)."""
    configure_caches()
    import warp

    warp.config.log_level = warp.LOG_WARNING  # type: ignore[attr-defined]


@functools.lru_cache(maxsize=8)
def _load_anny(topology: str) -> Any:
    configure_warp()
    import anny
    import torch

    model = anny.Anny(topology=topology)
    return model.to(torch.float64)


def parse_body_model_name(name: str) -> str:
    """Return the Anny topology of a body-model identifier such as ``"anny:notoes"``."""
    kind, _, topology = name.partition(":")
    topology = topology or "anny"
    if kind != "anny" or topology not in TOPOLOGIES:
        raise ValidationError(
            f"unknown body model; expected 'anny:<topology>' with topology in {TOPOLOGIES}",
            field="body.model", value=name,
        )
    return topology


class AnnyBody:
    """The Anny body behind the :class:`~clothlayer.body.protocol.BodyModel` protocol.

    Parameters
    ----------
    topology : str
        One of :data:`TOPOLOGIES`; small ones (``notoes_collapse10pc``: 1,229 vertices) make
        fast tests, ``anny`` (13,718 vertices) is the default.
    """

    def __init__(self, topology: str = "anny") -> None:
        if topology not in TOPOLOGIES:
            raise ValidationError("unknown Anny topology", field="topology", value=topology)
        self.topology = topology
        self.name = f"anny:{topology}"
        self._model = _load_anny(topology)
        m = self._model
        self.joint_names: list[str] = list(m.bone_labels)
        self.shape_names: list[str] = list(m.phenotype_labels)
        self.joint_parents: IntArray = np.asarray(m.bone_parents, dtype=np.int64)
        self.faces: IntArray = m.get_triangular_faces().cpu().numpy().astype(np.int64)
        idx = m.vertex_bone_indices.cpu().numpy()
        w = m.vertex_bone_weights.cpu().numpy().astype(np.float64)
        n_v = idx.shape[0]
        self.skinning_weights: sparse.csr_matrix = sparse.csr_matrix(
            (w.ravel(), (np.repeat(np.arange(n_v), idx.shape[1]), idx.ravel())),
            shape=(n_v, len(self.joint_names)),
        )
        self._rest_cache: dict[tuple[float, ...], tuple[FloatArray, Any]] = {}

    @property
    def n_vertices(self) -> int:
        """Number of body vertices V."""
        return int(self.skinning_weights.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.joint_names)

    def dominant_joints(self) -> IntArray:
        """Per vertex, the joint with the largest skinning weight, ``(V,)`` int64 (an index
        into :attr:`joint_names`): the body part a vertex belongs to."""
        return np.asarray(self.skinning_weights.argmax(axis=1), dtype=np.int64).ravel()

    def shape_vector(self, shape: Mapping[str, float]) -> tuple[float, ...]:
        """Validate a shape mapping; missing phenotypes take Anny's neutral 0.5.

        Raises
        ------
        ValidationError
            For an unknown name or a value outside [0, 1].
        """
        unknown = sorted(set(shape) - set(self.shape_names))
        if unknown:
            raise ValidationError(
                f"unknown body shape parameter; Anny knows {self.shape_names}",
                field=f"shape.{unknown[0]}", value=unknown[0],
            )
        out = []
        for name in self.shape_names:
            value = float(shape.get(name, SHAPE_DEFAULT))
            if not (np.isfinite(value) and SHAPE_RANGE[0] <= value <= SHAPE_RANGE[1]):
                raise ValidationError("Anny shape parameters lie in [0, 1]",
                                      field=f"shape.{name}", value=value)
            out.append(value)
        return tuple(out)

    def _rest(self, shape: Mapping[str, float]) -> tuple[FloatArray, Any]:
        key = self.shape_vector(shape)
        if key not in self._rest_cache:
            import torch

            m = self._model
            identity = torch.eye(4, dtype=torch.float64).repeat(1, self.n_joints, 1, 1)
            with torch.no_grad():
                out = m(pose_parameters=identity,
                        phenotype_kwargs=dict(zip(self.shape_names, key, strict=True)))
            rest = out["rest_vertices"][0].cpu().numpy().astype(np.float64)
            if len(self._rest_cache) > 64:
                self._rest_cache.clear()
            self._rest_cache[key] = (rest, out["rest_bone_poses"])
        return self._rest_cache[key]

    def rest_vertices(self, shape: Mapping[str, float]) -> FloatArray:
        """Return the body in Anny's standard pose for a shape.

        Returns
        -------
        (V, 3) float64
        """
        return self._rest(shape)[0].copy()

    def pose_matrices(self, pose: FloatArray, translation: FloatArray) -> Any:
        """Turn rotation vectors and root translation into Anny's (T, J, 4, 4) pose tensor."""
        import roma
        import torch

        pose = np.asarray(pose, dtype=np.float64)
        if pose.ndim != 3 or pose.shape[1:] != (self.n_joints, 3):
            raise ValidationError(
                f"pose must have shape (frames, {self.n_joints}, 3) for {self.name}",
                field="pose", value=tuple(pose.shape),
            )
        t = pose.shape[0]
        mats = torch.zeros((t, self.n_joints, 4, 4), dtype=torch.float64)
        mats[..., :3, :3] = roma.rotvec_to_rotmat(torch.from_numpy(pose))
        mats[..., 3, 3] = 1.0
        mats[:, 0, :3, 3] = torch.from_numpy(np.asarray(translation, dtype=np.float64))
        return mats

    def joint_transforms(
        self, shape: Mapping[str, float], pose: FloatArray, translation: FloatArray,
        *, float32: bool = False,
    ) -> FloatArray:
        """Return the skinning transforms that carry the rest body to each frame's pose.

        Parameters
        ----------
        shape : mapping of str to float
        pose : (T, J, 3) float
            Local rotations as rotation vectors.
        translation : (T, 3) float
            Root translation, metres.
        float32 : bool
            Forward kinematics in float32 without the root translation, which is added in
            float64 afterwards (1.5x faster for 1,000 frames; rotations and the bones' offsets
            from the root to ~5e-7, a few 1e-7 m on a body 2 m tall, wherever the body is):
            synthesis's, which poses in float32 anyway.

        Returns
        -------
        (T, J, 4, 4) float64
        """
        import torch

        if float32 and self._model.pose_parameterization == "local-ref":
            return self._joint_transforms32(shape, pose, translation)
        _, rest_bone_poses = self._rest(shape)
        mats = self.pose_matrices(pose, translation)
        with torch.no_grad():
            transforms, _ = self._model.get_bone_transforms(mats, rest_bone_poses)
        return transforms.cpu().numpy().astype(np.float64)

    def _joint_transforms32(self, shape: Mapping[str, float], pose: FloatArray,
                            translation: FloatArray) -> FloatArray:
        """:meth:`joint_transforms` in float32 about the root (``float32=True``)."""
        import roma
        import torch
        from anny.utils import kinematics

        pose = np.asarray(pose, dtype=np.float64)
        if pose.ndim != 3 or pose.shape[1:] != (self.n_joints, 3):
            raise ValidationError(
                f"pose must have shape (frames, {self.n_joints}, 3) for {self.name}",
                field="pose", value=tuple(pose.shape),
            )
        m = self._model
        _, rest_bone_poses = self._rest(shape)
        reference = m.reference_bone_orientations
        t = pose.shape[0]
        mats = torch.zeros((t, self.n_joints, 4, 4), dtype=torch.float32)
        mats[..., :3, :3] = roma.rotvec_to_rotmat(torch.from_numpy(pose.astype(np.float32)))
        mats[..., 3, 3] = 1.0
        with torch.no_grad():
            # anny's get_bone_transforms with float32 tensors (it would mix in the model's
            # float64 reference orientations): 'local-ref' puts the root's delta translation
            # d_0 in the world as U_0ᵀ d_0, carried unchanged to every bone
            transforms, _ = kinematics.forward_kinematic(
                (m.kinematic_chain_levels, m.kinematic_chain_indices),
                rest_bone_poses.to(torch.float32).expand(t, -1, 4, 4), mats,
                m.pose_parameterization,
                None if reference is None else reference.to(torch.float32))
        out = transforms.cpu().numpy().astype(np.float64)
        u0 = (rest_bone_poses[0, 0, :3, :3] if reference is None else reference[0])
        shift = np.asarray(translation, dtype=np.float64) @ u0.cpu().numpy()
        out[..., :3, 3] += shift[:, None, :]
        return out

    def posed_vertices(
        self, shape: Mapping[str, float], pose: FloatArray, translation: FloatArray
    ) -> FloatArray:
        """Return the posed body meshes.

        Returns
        -------
        (T, V, 3) float64
        """
        from clothlayer.body.skinning import skin

        return skin(self.skinning_weights, self.joint_transforms(shape, pose, translation),
                    self.rest_vertices(shape))

    def zero_pose(self, n_frames: int) -> tuple[FloatArray, FloatArray]:
        """The standard pose for ``n_frames`` frames: ``(T, J, 3)`` zeros and ``(T, 3)`` zeros."""
        return np.zeros((n_frames, self.n_joints, 3)), np.zeros((n_frames, 3))

    def torch_model(self) -> Any:
        """The underlying ``anny.Anny`` module (float64), for fitting code that needs gradients."""
        return self._model


@functools.lru_cache(maxsize=8)
def load_body_model(name: str = "anny:anny") -> AnnyBody:
    """Return the (cached) body model for an identifier such as ``"anny:notoes_collapse10pc"``."""
    return AnnyBody(parse_body_model_name(name))


def posed_body_mesh(body: BodySequence, fps: float) -> MeshSequence:
    """The body of a sequence as meshes, for showing it beside the clothing.

    Parameters
    ----------
    body : BodySequence
        With a pose (posed here by its body model) or stored ``vertices`` (taken as they are:
        they are in the body model's topology).
    fps : float
        The sequence's frame rate.

    Returns
    -------
    MeshSequence
        ``vertices (T, V, 3)`` metres, Z-up, ``faces (G, 3)`` the body model's triangles.
    """
    model = load_body_model(body.model)
    if body.vertices is not None:
        vertices = body.vertices
    elif body.pose is not None and body.translation is not None:
        vertices = model.posed_vertices(body.shape, body.pose, body.translation)
    else:  # pragma: no cover - BodySequence refuses a body with neither
        raise ValidationError("a body needs a pose or vertices", field="pose")
    if vertices.shape[1] != model.n_vertices:
        raise ValidationError(f"the body has {vertices.shape[1]} vertices, {body.model} has "
                              f"{model.n_vertices}", file=body.source or None,
                              field="vertices", value=int(vertices.shape[1]))
    return MeshSequence(vertices, model.faces, fps=fps, source=body.source or body.model)
