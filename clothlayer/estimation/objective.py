"""The fitting objective over a batch of frames (:class:`_Objective`, see the package docstring)
and the Adam loop every stage but the tracking's L-BFGS step runs on it (:func:`_adam`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from clothlayer.body.anny_model import AnnyBody
from clothlayer.estimation.geometry import WINDING_INSIDE, vertex_normals
from clothlayer.estimation.options import EstimationOptions
from clothlayer.estimation.prior import prior_centre
from clothlayer.estimation.winding import SequenceWinding
from clothlayer.typed import FloatArray, IntArray

#: Bones fitted (the rest keep Anny's standard pose): the ones that move a body's silhouette.
FITTED_BONES = (
    "root", "spine05", "spine03", "spine01", "neck01", "neck02", "head",
    "upperleg01.L", "lowerleg01.L", "foot.L", "upperleg01.R", "lowerleg01.R", "foot.R",
    "clavicle.L", "upperarm01.L", "lowerarm01.L", "wrist.L",
    "clavicle.R", "upperarm01.R", "lowerarm01.R", "wrist.R",
)

#: Rotation-vector component bounds (radians) per bone: (low xyz, high xyz). Read off Anny's
#: local-ref axes (world-aligned): X bends in the sagittal plane (negative swings a thigh
#: forward, positive bends a knee), Y rolls about the forward axis, Z twists about the vertical.
#: They admit every frame of the motion library in ``../shared/data/motion`` (the two CMU
#: walks and the ten Character Creator clips: run, jump, bend and lift, dance, dribbles)
#: retargeted onto Anny, with 0.05 rad to spare, left and right mirrored (tested). The walks
#: alone had set them tighter: the dance (005_02) arches the spine back to -0.74 rad at
#: spine03 on 90 % of its frames and rolls both upper arms past 1.8 rad, and a fit held
#: inside the walks' bounds cannot follow it. The retarget's arm correction
#: (:func:`clothlayer.bvh.clear_arms`) turns the dance's upper arms out of the trunk, to 2.08
#: rad about Y.
JOINT_LIMITS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "spine05": ((-0.5, -0.3, -0.4), (0.75, 0.3, 0.4)),
    "spine03": ((-0.8, -0.35, -0.4), (0.4, 0.35, 0.4)),
    "spine01": ((-0.5, -0.3, -0.4), (0.4, 0.3, 0.4)),
    "neck01": ((-0.6, -0.5, -0.8), (0.65, 0.5, 0.8)),
    "neck02": ((-0.9, -0.65, -0.8), (0.9, 0.65, 0.8)),
    "head": ((-0.6, -0.4, -0.8), (0.6, 0.4, 0.8)),
    "upperleg01.L": ((-2.0, -0.65, -0.7), (0.8, 0.9, 0.7)),
    "upperleg01.R": ((-2.0, -0.9, -0.7), (0.8, 0.65, 0.7)),
    "lowerleg01.L": ((-0.2, -0.15, -0.3), (2.5, 0.15, 0.3)),
    "lowerleg01.R": ((-0.2, -0.15, -0.3), (2.5, 0.15, 0.3)),
    "foot.L": ((-1.15, -0.6, -1.15), (0.95, 0.6, 1.1)),
    "foot.R": ((-1.15, -0.6, -1.1), (0.95, 0.6, 1.15)),
    "clavicle.L": ((-0.4, -0.8, -0.4), (0.4, 0.4, 0.4)),
    "clavicle.R": ((-0.4, -0.4, -0.4), (0.4, 0.8, 0.4)),
    "upperarm01.L": ((-2.0, -1.5, -2.25), (2.0, 2.15, 1.8)),
    "upperarm01.R": ((-2.0, -2.15, -1.8), (2.0, 1.5, 2.25)),
    "lowerarm01.L": ((-2.5, -1.5, -1.5), (0.6, 0.6, 1.5)),
    "lowerarm01.R": ((-2.5, -0.6, -1.5), (0.6, 1.5, 1.5)),
    "wrist.L": ((-1.4, -1.5, -1.9), (1.45, 1.4, 1.5)),
    "wrist.R": ((-1.4, -1.4, -1.5), (1.45, 1.5, 1.9)),
}

#: Weights of the objective's terms (see the package docstring). ``outside`` is strong and
#: quadratic; ``tight`` and ``cloth`` saturate; ``prior``, ``limits`` and ``shape`` regularise;
#: ``temporal`` weighs the second difference of pose and translation across frames; ``carry``
#: is the pull towards frame 0's fit carried by the clothing (:data:`CARRY_NEIGHBOURS`);
#: ``extent`` the reach to the clothing's top and bottom (:data:`EXTENT_GAP`). Tuned on crane
#: and the known-truth sequences; the defaults are what their reports measured (temporal 60
#: against the former 5, the extent term on).
WEIGHTS: Mapping[str, float] = MappingProxyType({
    "outside": 80.0, "tight": 1.0, "cloth": 1.0, "prior": 0.02, "limits": 50.0,
    "temporal": 60.0, "shape": 0.01, "carry": 5.0, "extent": 1.0,
})
#: Adam's rate of the facing candidates, of the shape (frame 0's and the key frames') and of
#: the arm placement; the tracked frames, the smoothing pass and frame 0's pose have their own
#: (``TRACK_LEARNING_RATE``, ``SMOOTH_LEARNING_RATE``, ``FRAME0_LEARNING_RATE``).
LEARNING_RATE = 0.03
#: Iterations between refreshes of the nearest-neighbour correspondences (1: every
#: iteration). The KD-tree queries dominate an iteration at 13.7k body vertices, and the
#: correspondences barely move within a few Adam steps.
NN_EVERY = 3
#: Metres the body may stay below the clothing's top and above its bottom (the ``extent``
#: term): without it the outside penalty shrinks the shape (crane: a 1.57 m body in a 1.81 m
#: capture).
EXTENT_GAP = 0.03
#: Multiplier of the pose prior's weight on the legs' twist (the Z component of the thighs',
#: shins' and feet's rotation vectors, about the vertical at rest). A leg's silhouette looks
#: the same however it is twisted, so the data barely see it: the fit twisted a stepping leg
#: by 1.2 rad in all and bent its knee sideways instead of lifting the thigh (known truth,
#: male_casualsuit01 under CMU clip 131_02: feet 94 mm from the truth, the left one's toes
#: 18 cm).
LEG_TWIST_PRIOR = 50.0
#: Weight, in frame 0's fit after the arm placement, of the placement's cover term (the placed
#: clothing's distance to the nearest arm vertex, :attr:`_Objective.arm_targets`): the outside
#: penalty may push the arms in, but not off the clothing they were placed on.
ARM_KEEP = 30.0
#: Metres: scale of the saturating distance the arm placement minimises
#: (:func:`~clothlayer.estimation.arms._place_arms`) and of the :data:`ARM_KEEP` term.
ARM_SIGMA = 0.08

#: Clothing vertices the clothing-to-body term is taken over, per fitted body vertex
#: (:func:`cloth_sample`). The term asks that every part of the clothing have body near it, which
#: the body's own vertex spacing resolves; a capture is several times denser (crane: 10,002
#: vertices at 1.8 cm against the fitted body's 1,229 at 3.4 cm), and its nearest-body queries
#: and gathers were most of an iteration's correspondence cost. The sample is uniform over the
#: vertices, so it estimates the same mean: an area-even sample (one vertex per 3.4 cm cell)
#: changed its weighting wherever the vertex density is not even, and a known-truth capture
#: whose skin is Anny's densely meshed hands lost them (male_casualsuit01 / 131_01, frame 0:
#: 9.1 mm with every vertex, 13.3 area-even, 8.1 with this many at random; right hand 26.5,
#: 62.4, 7.8).
CLOTH_SAMPLE_PER_BODY_VERTEX = 2

#: Seconds between two calls of the caller's cancellation check (:attr:`_Objective.check`):
#: a job's check reads the database, an optimiser step takes milliseconds.
CHECK_EVERY_S = 1.0

#: Pose-prior weight per bone (spine and neck stiffer: they otherwise absorb fitting error).
_PRIOR_WEIGHT = {"spine05": 4.0, "spine03": 4.0, "spine01": 4.0, "neck01": 3.0, "neck02": 3.0,
                 "head": 3.0,
                 "clavicle.L": 4.0, "clavicle.R": 4.0, "wrist.L": 1.0, "wrist.R": 1.0}


def cloth_sample(n_vertices: int, count: int) -> IntArray:
    """A fixed uniform sample of ``count`` of ``n_vertices`` clothing vertices (all of them if
    there are no more): the capture's topology is fixed, so one sample serves every frame.

    Parameters
    ----------
    n_vertices : int
    count : int

    Returns
    -------
    (min(count, n_vertices),) int64
        Sorted distinct vertex indices; the same for the same arguments (seeded).
    """
    if count >= n_vertices:
        return np.arange(n_vertices, dtype=np.int64)
    rng = np.random.default_rng(0)
    return np.sort(rng.choice(n_vertices, size=count, replace=False)).astype(np.int64)


def _hand_weight(body: AnnyBody, weight: float = 0.1) -> FloatArray:
    """Per-vertex weight of the body-side terms: ``weight`` on hands, 1 elsewhere."""
    cols = [i for i, n in enumerate(body.joint_names)
            if n.startswith(("finger", "metacarpal", "wrist"))]
    share = np.asarray(body.skinning_weights[:, cols].sum(axis=1)).ravel()
    return np.asarray(np.where(share > 0.5, weight, 1.0), dtype=np.float64)


class _Objective:
    """The fitting objective over a batch of frames (see the module docstring)."""

    def __init__(self, body: AnnyBody, clothing: FloatArray, normals: FloatArray,
                 options: EstimationOptions, vertex_weight: FloatArray,
                 faces: IntArray | None = None) -> None:
        import torch

        self.torch = torch
        self.body = body
        self.model = body.torch_model()
        self.options = options
        from scipy.spatial import cKDTree

        #: The clothing's winding tests (:data:`WINDING_INSIDE`), one hierarchy per frame,
        #: built on its first query; None without faces (no check).
        self.winding = (SequenceWinding(clothing, faces, WINDING_INSIDE)
                        if faces is not None else None)
        self.cloth_np = np.ascontiguousarray(clothing, dtype=np.float64)
        self.cloth = torch.from_numpy(self.cloth_np)  # (T, n, 3)
        self.trees = [cKDTree(c) for c in self.cloth_np]
        #: The clothing vertices the clothing-to-body term is taken over (:func:`cloth_sample`,
        #: :data:`CLOTH_SAMPLE_PER_BODY_VERTEX`), ``(m,)``.
        self.sample = cloth_sample(self.cloth_np.shape[1],
                                   CLOTH_SAMPLE_PER_BODY_VERTEX * body.n_vertices)
        self.cloth_sampled = self.cloth[:, torch.from_numpy(self.sample)]  # (T, m, 3)
        self.normals = torch.from_numpy(np.ascontiguousarray(normals))
        self.vertex_weight = torch.from_numpy(vertex_weight)
        names = body.joint_names
        self.bones = [names.index(b) for b in FITTED_BONES if b in names]
        low = np.full((len(self.bones), 3), -np.pi)
        high = np.full((len(self.bones), 3), np.pi)
        prior = np.ones(len(self.bones))
        for k, j in enumerate(self.bones):
            name = names[j]
            if name in JOINT_LIMITS:
                low[k], high[k] = JOINT_LIMITS[name]
            prior[k] = _PRIOR_WEIGHT.get(name, 1.0)
        prior = prior[:, None].repeat(3, 1)  # (J', 3): per rotation-vector component
        legs = [k for k, j in enumerate(self.bones)
                if names[j].startswith(("upperleg", "lowerleg", "foot"))]
        prior[legs, 2] *= LEG_TWIST_PRIOR  # Z twists about the vertical
        # the root's orientation is free: no prior, and no bounds (a rotation vector past pi
        # is still a rotation, and a facing near 180 degrees must be able to cross it)
        prior[0] = 0.0
        low[0], high[0] = -1e6, 1e6
        self.low = torch.from_numpy(low)
        self.high = torch.from_numpy(high)
        self.prior = torch.from_numpy(prior)
        self.n_joints = body.n_joints
        #: Scales the outside penalty: kept low while the body is still being placed, so a
        #: badly placed start does not shrink it into the clothing (FACTS, dresses).
        self.outside_scale = 1.0
        #: Scales the temporal term (the containment pass, ``CONTAIN_TEMPORAL_SCALE``).
        self.temporal_scale = 1.0
        self.bone_index = torch.tensor(self.bones)
        parents = body.joint_parents
        fitted_at = {j: k for k, j in enumerate(self.bones)}

        def fitted_ancestor(j: int, strict: bool) -> int:
            j = int(parents[j]) if strict else j
            while j not in fitted_at:
                j = int(parents[j])
            return fitted_at[j]

        #: Per joint, the fitted bone it moves with (itself or its nearest fitted ancestor),
        #: as indices ``(J,)`` and one-hot ``(J, J')`` (:meth:`_collapse`).
        self.owner = torch.tensor([fitted_ancestor(j, False) for j in range(body.n_joints)])
        self.owner_onehot = torch.nn.functional.one_hot(self.owner, len(self.bones)).to(
            torch.float64)
        #: Per fitted bone, its nearest fitted strict ancestor (-1 for the root), and the
        #: fitted bones by depth below the root.
        self.fitted_parent = torch.tensor([-1] + [fitted_ancestor(j, True)
                                                  for j in self.bones[1:]])
        depth = [0] * len(self.bones)
        for k in range(1, len(self.bones)):  # parents come before children in FITTED_BONES
            depth[k] = depth[int(self.fitted_parent[k])] + 1
        self.fitted_levels = [torch.tensor([k for k in range(len(self.bones)) if depth[k] == d])
                              for d in range(1, max(depth) + 1)]
        if self.model.pose_parameterization != "local-ref":
            raise ValueError("the estimation poses Anny in its 'local-ref' parameterization, "
                             f"not {self.model.pose_parameterization!r}")
        #: Reference bone orientations ``(J, 3, 3)``, the axes of each bone's local rotation
        #: (None: the rest orientations, which depend on the shape).
        ref = self.model.reference_bone_orientations
        self.reference = None if ref is None else ref.to(torch.float64)
        #: The last rest shape's :meth:`_collapse`, reused while the shape is fixed.
        self._collapsed: tuple[tuple[Any, Any], tuple[Any, Any, Any]] | None = None
        self.root_index = torch.tensor([0])
        self.dense_weights = torch.from_numpy(body.skinning_weights.toarray())
        self.faces = torch.from_numpy(np.asarray(body.faces, dtype=np.int64))
        #: +1 or -1: makes the body's face winding give outward normals (as
        #: :func:`vertex_normals` orients them on the rest pose)
        self.normal_sign = 1.0
        rest_v = body.posed_vertices({}, *body.zero_pose(1))
        wound = self.body_normals(torch.from_numpy(rest_v))[0].numpy()
        outward = vertex_normals(rest_v, body.faces)[0]
        self.normal_sign = float(np.sign(np.einsum("vk,vk->", wound, outward)) or 1.0)
        #: Frame 0's arm targets ``(n, 3)`` and the arm vertices ``(A,)`` while frame 0 is
        #: fitted after the arm placement (:data:`ARM_KEEP`), else None.
        self.arm_targets: tuple[Any, Any] | None = None
        #: Carried targets ``(T, V, 3)`` and their weights ``(T, V)`` once frame 0 is fitted
        #: (:func:`carry_targets`), else None.
        self.carry: tuple[Any, Any] | None = None
        #: Cached correspondences ``(frames key, uses, result)``; reset by each optimiser run.
        self.nn_cache: tuple[tuple[int, ...], int, tuple[Any, Any, Any, Any]] | None = None
        #: Called every :data:`CHECK_EVERY_S` seconds from inside every stage (each posing
        #: goes through :meth:`bone_transforms`); it raises to stop the estimation.
        self.check: Callable[[], None] | None = None
        self._checked = time.monotonic()
        #: The pose the prior pulls towards, ``(J', 3)``: the arms as people in motion hold
        #: them, every other bone at zero (:func:`~clothlayer.estimation.prior.prior_centre`).
        self.prior_centre = torch.from_numpy(prior_centre([names[j] for j in self.bones]))

    def body_normals(self, verts: Any) -> Any:
        """Outward unit vertex normals ``(B, V, 3)`` of posed body vertices (no gradient)."""
        torch = self.torch
        with torch.no_grad():
            f = self.faces
            tri = verts[:, f]  # (B, F, 3, 3)
            fn = torch.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0], dim=-1)
            vn = torch.zeros_like(verts).index_add_(1, f.reshape(-1),
                                                    fn.repeat_interleave(3, dim=1))
            vn = vn * self.normal_sign
            return vn / vn.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def shape_dict(self, logits: Any) -> dict[str, Any]:
        """Phenotypes in (0, 1) from unconstrained logits (one shape for every frame)."""
        values = self.torch.sigmoid(logits)
        return {n: values[i : i + 1] for i, n in enumerate(self.body.shape_names)}

    def rest(self, logits: Any) -> tuple[Any, Any]:
        """Rest vertices ``(1, V, 3)`` and rest bone poses ``(1, J, 4, 4)`` of a shape.

        Anny's rest model (blend shapes and a Procrustes fit of the bone frames) costs more
        than posing a batch of frames, so stages with a fixed shape compute it once.
        """
        torch = self.torch
        m = self.model
        identity = torch.eye(4, dtype=torch.float64).repeat(1, self.n_joints, 1, 1)
        _, pheno, local, facial = m.get_tensor_inputs(identity, self.shape_dict(logits),
                                                      None, None)
        coeffs = m._get_phenotype_blendshape_coefficients(pheno, local, facial)
        out = m.get_rest_model(coeffs)
        return out["rest_vertices"], out["rest_bone_poses"]

    def _tick(self) -> None:
        """Call the cancellation check if :data:`CHECK_EVERY_S` has passed since the last."""
        if self.check is not None and time.monotonic() - self._checked > CHECK_EVERY_S:
            self._checked = time.monotonic()
            self.check()

    def _local_rotations(self, pose: Any) -> Any:
        """Rotation matrices ``(B, J', 3, 3)`` of fitted-bone rotation vectors ``(B, J', 3)``."""
        import roma

        return roma.rotvec_to_rotmat(pose)

    def bone_transforms(self, pose: Any, trans: Any, rest: tuple[Any, Any]) -> tuple[Any, Any]:
        """Skinning transforms and posed bone frames, ``(B, J, 4, 4)`` each, of every joint for
        fitted-bone rotation vectors ``(B, J', 3)`` and root translations ``(B, 3)`` (Anny's
        own forward kinematics; the objective's posing goes through :meth:`vertices`)."""
        self._tick()
        torch = self.torch
        b = pose.shape[0]
        rot = torch.eye(3, dtype=torch.float64).repeat(b, self.n_joints, 1, 1)
        rot = rot.index_copy(1, self.bone_index, self._local_rotations(pose))
        col = torch.zeros((b, self.n_joints, 3, 1), dtype=torch.float64)
        col = col.index_copy(1, self.root_index, trans[:, None, :, None])
        bottom = torch.zeros((b, self.n_joints, 1, 4), dtype=torch.float64)
        bottom[..., 0, 3] = 1.0
        mats = torch.cat([torch.cat([rot, col], -1), bottom], -2)
        return self.model.get_bone_transforms(mats, rest[1])  # type: ignore[no-any-return]

    def _collapse(self, rest: tuple[Any, Any]) -> tuple[Any, Any, Any]:
        """Linear blend skinning collapsed onto the fitted bones, for one rest shape.

        Every other joint keeps its rest rotation, so its posed frame is its nearest fitted
        ancestor's times a constant (Anny's chain ``W_c = W_p K_c`` with ``K_c`` fixed when
        the joint's delta is the identity), and a vertex's blend of all ``J`` joints is a
        blend of the ``J'`` fitted bones' frames applied to per-bone points that depend on the
        rest shape alone: ``v = sum_a W_a q_va``. Posing then costs a chain of the fitted
        bones (a few levels) and a ``(V, J')`` blend instead of Anny's ``J``-joint chain
        (17 levels) and ``(V, J)`` blend; the result is the same to rounding (tested).

        Returns
        -------
        bind : (J', 4, 4)
            Each fitted bone's frame relative to its fitted parent's at the zero pose, times
            the turn into its reference axes (``E_f`` of :meth:`vertices`).
        points : (V, J', 4)
            ``q_va``: the vertex in the fitted bone's posed frame, weighted.
        axes : (J', 3, 3)
            ``U_f``: the reference axes of each fitted bone's local rotation.
        """
        if self._collapsed is not None and self._collapsed[0] is rest:
            return self._collapsed[1]
        torch = self.torch
        b0 = torch.zeros((1, len(self.bones), 3), dtype=torch.float64)
        transforms, poses = self.bone_transforms(b0, torch.zeros((1, 3), dtype=torch.float64),
                                                 rest)
        transforms, poses = transforms[0], poses[0]  # (J, 4, 4): T0 and W0
        inv_w = torch.linalg.inv(poses[self.bone_index])  # (J', 4, 4)
        # q_va = sum over joints c collapsed onto a of w_vc W0_a^-1 T0_c r_v
        skin = inv_w[self.owner] @ transforms  # (J, 4, 4)
        rest_h = torch.cat([rest[0][0], torch.ones_like(rest[0][0][:, :1])], 1)  # (V, 4)
        per_joint = self.dense_weights[:, :, None] * torch.einsum("cij,vj->vci", skin, rest_h)
        points = torch.einsum("vci,ca->vai", per_joint, self.owner_onehot)
        # E_f = W0_g^-1 W0_f [U_f | 0]: the fitted parent g's frame to f's, then f's local
        # rotation is applied in f's reference axes ([U_f^T D_f U_f | 0], 'local-ref')
        parent_w = inv_w[self.fitted_parent.clamp_min(0)]
        rel = parent_w @ poses[self.bone_index]
        rel[0] = torch.eye(4, dtype=torch.float64)  # the root's frame is its own delta's
        axes = (self.reference if self.reference is not None
                else rest[1][0, :, :3, :3])[self.bone_index]
        u = torch.zeros((len(self.bones), 4, 4), dtype=torch.float64)
        u[:, :3, :3] = axes
        u[:, 3, 3] = 1.0
        bind = rel @ u.transpose(-1, -2)
        self._collapsed = (rest, (bind, points, axes))
        return bind, points, axes

    def vertices(self, pose: Any, trans: Any, rest: tuple[Any, Any],
                 subset: Any = None) -> Any:
        """Posed body vertices ``(B, V, 3)`` (or of the vertex indices ``subset``, ``(B, A, 3)``)
        for fitted-bone rotation vectors ``(B, J', 3)`` and root translations ``(B, 3)``.

        Linear blend skinning collapsed onto the fitted bones (:meth:`_collapse`): each fitted
        bone's frame is ``W_f = W_g E_f [D_f U_f | 0]`` from its fitted parent's ``W_g`` (the
        root's ``[U_0^T D_0 U_0 | U_0^T d_0]``), one batched product per level of the fitted
        skeleton, and the vertices are ``sum_a W_a q_va``.
        """
        self._tick()
        torch = self.torch
        bind, points, u = self._collapse(rest)
        if subset is not None:
            points = points[subset]
        b = pose.shape[0]
        rot = self._local_rotations(pose)  # (B, J', 3, 3): D_f
        local = torch.zeros((b, len(self.bones), 4, 4), dtype=torch.float64)
        local[..., :3, :3] = rot @ u
        local[..., 3, 3] = 1.0
        frames: list[Any] = [None] * len(self.bones)
        # the root: [U_0^T D_0 U_0 | U_0^T d_0]
        root = torch.zeros((b, 4, 4), dtype=torch.float64)
        root[:, :3, :3] = u[0].T @ rot[:, 0] @ u[0]
        root[:, :3, 3] = trans @ u[0]
        root[:, 3, 3] = 1.0
        frames[0] = root
        for level in self.fitted_levels:  # the fitted skeleton's depth: a handful of levels
            parents = torch.stack([frames[int(g)] for g in self.fitted_parent[level]], 1)
            posed = parents @ bind[level] @ local[:, level]
            for i, k in enumerate(level.tolist()):
                frames[k] = posed[:, i]
        w = torch.stack(frames, 1)[..., :3, :]  # (B, J', 3, 4)
        return torch.einsum("baij,vaj->bvi", w, points)

    def _nearest(self, frames: IntArray, verts: FloatArray) -> tuple[Any, Any, Any]:
        """Nearest clothing vertex of each body vertex and nearest body vertex of each
        sampled clothing vertex (:attr:`sample`), ``(B, V)`` and ``(B, m)`` (KD-trees; the
        clothing's are built once), and whether each body vertex may count as outside,
        ``(B, V)`` (False where its winding number says it is inside the clothing,
        :data:`WINDING_INSIDE`).

        The winding number is asked only of the vertices the outside term sees at this
        refresh (outside their nearest clothing vertex's tangent plane, less the margin): it
        changes nothing for the others, and it cost as much as the rest of an iteration.
        """
        from scipy.spatial import cKDTree

        nb = np.empty(verts.shape[:2], dtype=np.int64)
        nc = np.empty((len(frames), len(self.sample)), dtype=np.int64)
        may_out = np.ones(verts.shape[:2])
        normals = self.normals.numpy()
        for i, k in enumerate(frames):  # frames of the batch: a handful of tree queries
            k = int(k)
            nb[i] = self.trees[k].query(verts[i])[1]
            nc[i] = cKDTree(verts[i]).query(self.cloth_np[k][self.sample])[1]
            if self.winding is not None:
                signed = np.einsum("vk,vk->v", verts[i] - self.cloth_np[k][nb[i]],
                                   normals[k][nb[i]])
                seen = np.flatnonzero(signed + self.options.margin > 0)
                may_out[i, seen] = ~self.winding.inside(k, verts[i][seen])
        return (self.torch.from_numpy(nb), self.torch.from_numpy(nc),
                self.torch.from_numpy(may_out))

    def _frame_terms(self, frames: IntArray, pose: Any, trans: Any,
                     rest: tuple[Any, Any]) -> dict[str, Any]:
        """The per-frame terms of the objective, each ``(B,)`` (unweighted)."""
        torch = self.torch
        o = self.options
        verts = self.vertices(pose, trans, rest)  # (B, V, 3)
        cloth = self.cloth[frames]
        normals = self.normals[frames]
        key = tuple(int(k) for k in frames)
        if (self.nn_cache is not None and self.nn_cache[0] == key
                and self.nn_cache[1] < NN_EVERY):
            nn_body, nn_cloth, may_out, agree = self.nn_cache[2]
            self.nn_cache = (key, self.nn_cache[1] + 1, self.nn_cache[2])
        else:
            nn_body, nn_cloth, may_out = self._nearest(frames, verts.detach().numpy())
            # a body vertex whose nearest clothing point faces the other way has found the
            # wrong surface (a chest vertex under a forearm held across it, the inner side of
            # the forearm): it neither counts as outside nor pulls. Refreshed with the
            # correspondences it is read from.
            n_near = torch.gather(normals, 1, nn_body[..., None].expand(-1, -1, 3))
            agree = ((self.body_normals(verts) * n_near).sum(-1) > 0).to(verts.dtype)
            self.nn_cache = (key, 1, (nn_body, nn_cloth, may_out, agree))
        c_at = torch.gather(cloth, 1, nn_body[..., None].expand(-1, -1, 3))
        n_at = torch.gather(normals, 1, nn_body[..., None].expand(-1, -1, 3))
        signed = ((verts - c_at) * n_at).sum(-1)  # > 0 outside
        outside = torch.relu(signed + o.margin) / 0.01
        d_b = ((verts - c_at) ** 2).sum(-1)
        body_w = self.vertex_weight * agree
        b_at = torch.gather(verts, 1, nn_cloth[..., None].expand(-1, -1, 3))
        d_c = ((self.cloth_sampled[frames] - b_at) ** 2).sum(-1)
        terms = {
            "outside": (body_w * may_out * outside**2).mean(1),
            "tight": (body_w * d_b / (d_b + 0.015**2)).mean(1),
            "cloth": (d_c / (d_c + 0.03**2)).mean(1),
            "prior": (self.prior[None] * (pose - self.prior_centre) ** 2).sum((1, 2)),
            "limits": ((torch.relu(pose - self.high) + torch.relu(self.low - pose)) ** 2
                       ).sum((1, 2)),
        }
        if self.arm_targets is not None:
            from scipy.spatial import cKDTree

            goal, arm = self.arm_targets
            va = verts[:, arm]
            near = torch.from_numpy(np.stack([cKDTree(x).query(goal.numpy())[1]
                                              for x in va.detach().numpy()]))
            d2 = ((goal[None] - torch.gather(va, 1, near[..., None].expand(-1, -1, 3))) ** 2
                  ).sum(-1)
            terms["arms"] = (d2 / (d2 + ARM_SIGMA**2)).mean(1)
        if self.carry is not None:  # set once frame 0 is fitted
            goal, cw = self.carry[0][frames], self.carry[1][frames]
            d2 = ((verts - goal) ** 2).sum(-1)
            # pseudo-Huber (1 cm): linear far away, so a limb carried far still comes back
            terms["carry"] = ((cw * (torch.sqrt(1 + d2 / 0.01**2) - 1)).sum(1)
                              / cw.sum(1).clamp_min(1e-9))
        # extent: the body reaches to within a few cm of the clothing's top (head, hair) and
        # bottom (soles); the saturating terms give no pull once the body is too short
        top = cloth[..., 2].amax(1) - EXTENT_GAP
        bottom = cloth[..., 2].amin(1) + EXTENT_GAP
        terms["extent"] = (torch.relu(top - verts[..., 2].amax(1)) ** 2
                           + torch.relu(verts[..., 2].amin(1) - bottom) ** 2) / 0.01**2
        return terms

    def __call__(self, frames: IntArray, pose: Any, trans: Any, logits: Any,
                 rest: tuple[Any, Any], *, fixed_before: tuple[Any, Any] | None = None,
                 temporal: bool = True) -> tuple[Any, dict[str, float]]:
        """Total loss of frames ``frames`` and its terms (floats, for logs).

        ``temporal=False`` drops the smoothness term: for batches of frames that are not
        consecutive (the key frames of the shape fit), whose second differences are motion.
        """
        torch = self.torch
        w = WEIGHTS
        means = {k: v.mean() for k, v in self._frame_terms(frames, pose, trans, rest).items()}
        e_shape = ((torch.sigmoid(logits) - 0.5) ** 2).sum()
        e_temp = torch.zeros((), dtype=torch.float64)
        p_all, t_all = pose, trans
        if fixed_before is not None:
            p_all = torch.cat([fixed_before[0], pose], 0)
            t_all = torch.cat([fixed_before[1], trans], 0)
        if temporal and len(p_all) >= 3:
            acc_p = p_all[2:] - 2 * p_all[1:-1] + p_all[:-2]
            acc_t = (t_all[2:] - 2 * t_all[1:-1] + t_all[:-2]) / 0.01
            e_temp = (acc_p**2).sum((1, 2)).mean() + (acc_t**2).sum(1).mean()
        total = (self.outside_scale * w["outside"] * means["outside"]
                 + sum((ARM_KEEP if k == "arms" else w.get(k, 0.0)) * v
                       for k, v in means.items() if k != "outside")
                 + w["shape"] * e_shape + self.temporal_scale * w["temporal"] * e_temp)
        terms = {k: float(v.detach()) for k, v in means.items() if k != "extent"}
        terms["temporal"] = float(e_temp.detach())
        return total, terms


def _adam(objective: _Objective, frames: IntArray, pose: FloatArray, trans: FloatArray,
          logits: FloatArray, iterations: int, *, fit_shape: bool, fit_pose: bool = True,
          lr: float, fixed_before: tuple[FloatArray, FloatArray] | None = None,
          temporal: bool = True, pose_lr: float | None = None,
          ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Adam on a batch of frames; the loop runs over iterations (inherent).

    ``pose_lr`` (default ``lr``) is the rate of pose and translation when the shape is
    fitted too, so a shape stage does not shake already-tracked frames.
    """
    import torch

    p = torch.tensor(pose, dtype=torch.float64, requires_grad=True)
    # translation optimised in decimetres: an Adam step then moves it ~lr/10 m, not lr m
    t_dm = torch.tensor(np.asarray(trans) * 10.0, dtype=torch.float64, requires_grad=True)
    t = t_dm / 10.0
    s = torch.tensor(logits, dtype=torch.float64, requires_grad=fit_shape)
    params = [t_dm] + ([p] if fit_pose else []) + ([s] if fit_shape else [])
    if not fit_pose:  # global stage: only the root rotation moves
        p = torch.tensor(pose, dtype=torch.float64)
        root = torch.tensor(pose[:, :1], dtype=torch.float64, requires_grad=True)
        params.append(root)
    if fit_shape and pose_lr is not None:
        opt = torch.optim.Adam([{"params": [q for q in params if q is not s], "lr": pose_lr},
                                {"params": [s], "lr": lr}], lr=lr)
    else:
        opt = torch.optim.Adam(params, lr=lr)
    # linear decay to 10 %: Adam at a constant rate ends every stage jittering
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 1.0 - 0.9 * i / max(iterations - 1, 1))
    fixed = None
    if fixed_before is not None:
        fixed = (torch.from_numpy(fixed_before[0]), torch.from_numpy(fixed_before[1]))
    loss_value = float("inf")
    objective.nn_cache = None
    fixed_rest = None
    if not fit_shape:
        with torch.no_grad():
            fixed_rest = objective.rest(s)
    # the lowest loss seen wins, not the last iterate: the objective is piecewise (nearest
    # neighbours, the normal check switch vertices in and out), and Adam started at a good
    # point can climb out of it (from the true pose of a known-truth capture at loss 1.39 to
    # 2.4-4.0 at the default rate, 28-31 mm away)
    best: tuple[float, Any, Any, Any] | None = None
    for step in range(iterations + 1):
        opt.zero_grad()
        t = t_dm / 10.0
        p_use = p if fit_pose else torch.cat([root, p[:, 1:]], 1)
        rest = fixed_rest if fixed_rest is not None else objective.rest(s)
        loss, _ = objective(frames, p_use, t, s, rest, fixed_before=fixed, temporal=temporal)
        loss_value = float(loss.detach())
        if np.isfinite(loss_value) and (best is None or loss_value < best[0]):
            best = (loss_value, p_use.detach().clone(), t.detach().clone(), s.detach().clone())
        if step == iterations:  # the last evaluation scores the final step only
            break
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        sched.step()
    if best is None:  # every evaluation was not finite: hand the start back
        return (np.array(pose, dtype=np.float64), np.array(trans, dtype=np.float64),
                np.array(logits, dtype=np.float64), loss_value)
    loss_value, p_out, t_out, s_out = best
    return (p_out.numpy().copy(), t_out.numpy().copy(), s_out.numpy().copy(), loss_value)

