"""Simulated training data: garments on a moving Anny body, simulated with newton's VBD solver.

The paper trains its material application (§5.2) on simulated sequences, because material
parameters are not known for captured data. This module produces such sequences with a real,
maintained cloth solver: ``newton``'s Vertex Block Descent (:class:`newton.solvers.SolverVBD`),
which runs on the CPU and collides cloth against a deforming triangle mesh. newton is an
optional dependency (``pip install clothlayer[sim]``), imported only when a simulation runs.

How a garment is simulated (:func:`simulate_garment`):

- the cloth's rest shape is the garment's rest placement on the body (``binding.rest_vertices``
  in Anny's standard pose), so edge rest lengths are the garment's designed lengths;
- the body collider is the posed Anny mesh, a mesh shape on ``body=-1`` whose points and
  per-vertex velocities are overwritten every substep (linear interpolation between frames),
  then refitted; its broad-phase box is widened after ``finalize`` or contacts vanish once the
  body walks out of its first-frame bounds;
- the waistband (or any pinned vertices) is held by a soft pin: each pinned vertex keeps its
  mass and is tied by a soft zero-length spring to a kinematic anchor particle, and the
  anchors follow the *average* blended transform of all pinned vertices' anchors (a
  per-vertex pin transform tears edges). One transform cannot follow a crouch or an arm
  lowered against the chest; the body's contact pushes the soft band out where it does
  (kinematic pins, ``pin_stiffness=None``, left it 16-32 mm inside the body under fast
  mocap); the soft band hangs 1-2 cm below its targets (see :data:`DEFAULT_PIN_STIFFNESS`);
- a preroll turns the body from the standard pose into frame 0, every joint along its shortest
  arc, so the cloth settles before the recorded frames start (a blend along straight lines
  between rest and posed vertex positions drove limbs through the garment: CMU 006_10 from
  3 s, a hand at the hip, began at 2.1x edge stretch).

The substep loop is inherent to time integration and stays in Python; everything inside a
substep is a warp kernel or a vectorised numpy write into warp's (zero-copy, CPU) arrays.
Warp's CPU kernels are single-threaded: run one simulation per core.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy import sparse
from scipy.spatial import ConvexHull

from clothlayer.body.anny_model import AnnyBody, configure_warp
from clothlayer.body.skinning import skin
from clothlayer.errors import ClothlayerError, ValidationError
from clothlayer.garments import GarmentBinding, connected_pieces, procedural_skirt
from clothlayer.sequence import BodySequence, Dataset, MeshSequence
from clothlayer.sequence import Sequence as ClothSequence
from clothlayer.typed import FloatArray, IntArray

#: Gravity, m/s², as the 3-vector newton requires (Anny is Z-up).
GRAVITY = (0.0, 0.0, -9.81)
#: A frame whose longest edge exceeds this multiple of its rest length has exploded (a
#: well-behaved cloth stays within a few per cent; 3x only happens when the solver diverges).
EXPLODED_STRETCH = 3.0
#: A cloth vertex further than this from the body's bounding box has flown off (metres).
EXPLODED_DISTANCE_M = 1.0
#: Normal contact stiffness between cloth and body, N/m (stiff enough that the 5 mm contact
#: thickness holds a skirt off the thighs at a walk; higher needs more substeps).
DEFAULT_CONTACT_STIFFNESS = 1.0e4
#: Stiffness of the zero-length spring that holds each pinned vertex to its target, N/m
#: (``None``: kinematic pins). Soft enough that the body's contact (``DEFAULT_CONTACT_STIFFNESS``
#: over the 5 mm thickness) wins where a crouch or a lowered arm comes through the band's one
#: transform. Chosen on ``bench/simulation_quality.py`` from 25, 50, 100, 200, 500 and 1000 N/m
#: (its module docstring). The band sits lower than its targets: 13 mm on the default skirt
#: standing still, 12-19 mm at a walk, where statics give 0.4 mm (its 97 g over 48 springs);
#: that is VBD's unconverged solve at 5 iterations (20 iterations: 3.3 mm), and 500 N/m
#: (1.3 mm) let the dress explode on the dance.
DEFAULT_PIN_STIFFNESS: float | None = 50.0
#: Extra contact detection distance beyond the particle radius, metres.
CONTACT_GAP_M = 0.01
#: Body vertices within this height band under a skirt's waist ring are its waist girth.
_GIRTH_BAND = 0.02


#: What a simulation holds kinematically (besides explicit vertex indices): see
#: :func:`simulate_garment`'s ``pin``.
PinMode = Literal["waistband", "top", "tops", "none"]


#: ``on_frame(frame, n_frames)`` of :func:`simulate_garment`.
FrameFn = Callable[[int, int], None]


class SimulationExploded(ClothlayerError):
    """A simulation whose positions went non-finite, flew off or stretched without bound."""


def _require_newton() -> tuple[Any, Any]:
    """Import warp and newton, or say what to install."""
    configure_warp()
    import warp as wp
    try:
        import newton  # type: ignore[import-untyped]
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            "cloth simulation needs the optional 'newton' solver: install clothlayer[sim] "
            "(pip install newton==1.8.0)"
        ) from exc
    return wp, newton


# ---------------------------------------------------------------------------- materials


@dataclass(frozen=True)
class ParameterRange:
    """The accepted interval, unit and solver meaning of one material parameter."""

    low: float
    high: float
    unit: str
    solver: str
    description: str


#: Every material parameter by name: range, unit and the newton field it sets. The ranges are
#: where VBD stays stable at the default substeps; values outside them are refused.
MATERIAL_RANGES: dict[str, ParameterRange] = {
    "stretch_stiffness": ParameterRange(10.0, 1.0e5, "N/m", "tri_ke",
                                        "in-plane stretch and shear (StVK mu)"),
    "area_stiffness": ParameterRange(10.0, 1.0e5, "N/m", "tri_ka",
                                     "area preservation (StVK lambda)"),
    "stretch_damping": ParameterRange(1.0e-5, 10.0, "N*s/m", "tri_kd",
                                      "viscous damping of in-plane strain rate"),
    "bend_stiffness": ParameterRange(1.0e-6, 10.0, "N*m", "edge_ke",
                                     "bending stiffness per dihedral angle"),
    "bend_damping": ParameterRange(1.0e-7, 1.0, "N*m*s", "edge_kd",
                                   "damping of the dihedral angle rate"),
    "density": ParameterRange(0.01, 3.0, "kg/m^2", "density", "mass per area"),
    "friction": ParameterRange(0.01, 2.0, "", "mu", "Coulomb friction against the body"),
    "thickness": ParameterRange(0.001, 0.02, "m", "particle_radius",
                                "contact thickness: distance the cloth keeps from the skin"),
}


@dataclass(frozen=True)
class Material:
    """Named, range-checked cloth material parameters of newton's VBD solver.

    Attributes are listed in :data:`MATERIAL_RANGES` with their units and solver fields.
    Construction refuses out-of-range or non-finite values with a
    :class:`~clothlayer.errors.ValidationError` naming the field and value;
    :meth:`from_dict` also refuses unknown names.
    """

    stretch_stiffness: float = 500.0
    area_stiffness: float = 500.0
    stretch_damping: float = 0.01
    bend_stiffness: float = 1.0e-3
    bend_damping: float = 1.0e-4
    density: float = 0.15
    friction: float = 0.3
    thickness: float = 0.005

    def __post_init__(self) -> None:
        for name, spec in MATERIAL_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValidationError("a material parameter must be a number",
                                      field=f"material.{name}", value=value)
            if not (math.isfinite(value) and spec.low <= value <= spec.high):
                raise ValidationError(
                    f"material parameter out of range [{spec.low:g}, {spec.high:g}] "
                    f"{spec.unit}".rstrip(), field=f"material.{name}", value=value,
                )
            object.__setattr__(self, name, float(value))

    @classmethod
    def names(cls) -> list[str]:
        """Parameter names in vector order."""
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], base: Material | None = None) -> Material:
        """Build a material from named values (missing ones from ``base`` or the defaults).

        Raises
        ------
        ValidationError
            For an unknown name (the message lists the known ones) or a bad value.
        """
        unknown = sorted(set(values) - set(MATERIAL_RANGES))
        if unknown:
            raise ValidationError(
                f"unknown material parameter; known: {sorted(MATERIAL_RANGES)}",
                field=f"material.{unknown[0]}", value=unknown[0],
            )
        return dataclasses.replace(base or cls(), **dict(values))

    def to_dict(self) -> dict[str, float]:
        """The parameters by name."""
        return dataclasses.asdict(self)

    def to_vector(self) -> list[float]:
        """The regression input of this material: ``log10`` of every parameter, in
        :meth:`names` order.

        Stiffnesses and densities span orders of magnitude; their logarithms put them on one
        scale before the PCA reduction of §5.2 (which does not standardise its inputs).
        """
        return [float(np.log10(getattr(self, n))) for n in self.names()]


#: Named starting points (order-of-magnitude values; the differences that matter at these
#: substep counts are bending, density and damping, see the module docstring of the bench).
MATERIAL_PRESETS: dict[str, Material] = {
    "chiffon": Material(stretch_stiffness=150, area_stiffness=150, stretch_damping=0.002,
                        bend_stiffness=2e-5, bend_damping=2e-6, density=0.04, friction=0.2),
    "silk": Material(stretch_stiffness=200, area_stiffness=200, stretch_damping=0.003,
                     bend_stiffness=5e-5, bend_damping=5e-6, density=0.06, friction=0.15),
    "jersey": Material(stretch_stiffness=100, area_stiffness=100, stretch_damping=0.01,
                       bend_stiffness=5e-4, bend_damping=5e-5, density=0.18, friction=0.5),
    "cotton": Material(stretch_stiffness=500, area_stiffness=500, stretch_damping=0.01,
                       bend_stiffness=1e-3, bend_damping=1e-4, density=0.15, friction=0.4),
    "linen": Material(stretch_stiffness=800, area_stiffness=800, stretch_damping=0.02,
                      bend_stiffness=3e-3, bend_damping=3e-4, density=0.2, friction=0.4),
    "wool": Material(stretch_stiffness=400, area_stiffness=400, stretch_damping=0.05,
                     bend_stiffness=4e-3, bend_damping=5e-4, density=0.3, friction=0.6),
    "denim": Material(stretch_stiffness=2000, area_stiffness=2000, stretch_damping=0.03,
                      bend_stiffness=1e-2, bend_damping=1e-3, density=0.4, friction=0.5),
    "leather": Material(stretch_stiffness=3000, area_stiffness=3000, stretch_damping=0.05,
                        bend_stiffness=3e-2, bend_damping=3e-3, density=0.8, friction=0.6),
}


def material(spec: str | Material | Mapping[str, Any]) -> Material:
    """A material from a preset name, a :class:`Material` or a mapping.

    A mapping may name a ``preset`` to start from and override some parameters, e.g.
    ``{"preset": "silk", "density": 0.1}``.
    """
    if isinstance(spec, Material):
        return spec
    if isinstance(spec, str):
        if spec not in MATERIAL_PRESETS:
            raise ValidationError(f"unknown material preset; known: {sorted(MATERIAL_PRESETS)}",
                                  field="material", value=spec)
        return MATERIAL_PRESETS[spec]
    values = dict(spec)
    base = material(values.pop("preset")) if "preset" in values else None
    return Material.from_dict(values, base)


# ---------------------------------------------------------------------------- garment sizes


def _trunk(body: AnnyBody, rest: FloatArray) -> FloatArray:
    """Rest vertices that do not belong to the arms, ``(V', 3)``."""
    arm = [i for i, n in enumerate(body.joint_names)
           if any(k in n for k in ("clavicle", "shoulder", "arm", "wrist", "finger",
                                   "metacarpal", "hand"))]
    share = np.asarray(body.skinning_weights[:, arm].sum(axis=1)).ravel()
    return rest[share < 0.2]


def _girth(points: FloatArray, z: float, band: float) -> float:
    """Convex-hull perimeter of the points within ``band`` of height ``z`` (metres)."""
    sel = points[np.abs(points[:, 2] - z) < band][:, :2]
    if len(sel) < 3:
        return 0.0
    return float(ConvexHull(sel).area)  # in 2-D, "area" is the perimeter


@dataclass(frozen=True)
class BodyMeasurements:
    """Body measurements garment sizes are expressed against (metres).

    Attributes
    ----------
    height : float
    waist_z : float
        Height of a skirt's waistband (60 % of the height from the floor).
    hip_girth : float
        Largest trunk girth between 45 % and 55 % of the height (around both legs).
    floor_z : float
    """

    height: float
    waist_z: float
    hip_girth: float
    floor_z: float

    @property
    def waist_to_floor(self) -> float:
        """Distance from the waistband to the floor, the reference of skirt lengths."""
        return self.waist_z - self.floor_z


def measure_body(body: AnnyBody, rest: FloatArray) -> BodyMeasurements:
    """Measure a rest body (Anny's standard pose).

    Parameters
    ----------
    body : AnnyBody
    rest : (V, 3) float
    """
    floor = float(rest[:, 2].min())
    height = float(rest[:, 2].max() - floor)
    trunk = _trunk(body, rest)
    zs = floor + height * np.linspace(0.45, 0.55, 11)
    hip = max(_girth(trunk, float(z), _GIRTH_BAND * height) for z in zs)
    return BodyMeasurements(height=height, waist_z=floor + 0.60 * height, hip_girth=hip,
                            floor_z=floor)


def ring_measure(binding: GarmentBinding, rest: FloatArray, n_around: int
                 ) -> tuple[float, float, float]:
    """Top-ring height, hem-ring height and hem circumference of a ring-grid garment.

    Parameters
    ----------
    binding : GarmentBinding
        A ring grid: the first ``n_around`` vertices are the top ring, the last the hem.
    rest : (V, 3) float
        The body's rest vertices the garment is placed on.
    n_around : int

    Returns
    -------
    top_z, hem_z, hem_perimeter : float
        Metres.
    """
    garment = binding.rest_vertices(rest)
    top, hem = garment[:n_around], garment[-n_around:]
    perimeter = float(np.linalg.norm(hem - np.roll(hem, 1, axis=0), axis=1).sum())
    return float(top[:, 2].mean()), float(hem[:, 2].mean()), perimeter


def skirt_fit(binding: GarmentBinding, body: AnnyBody, rest: FloatArray, n_around: int
              ) -> dict[str, float]:
    """Measured fit of a ring-grid skirt on a body, as ratios to body measurements (§5.3).

    Returns
    -------
    dict with ``length`` (skirt length / waist-to-floor) and ``width`` (hem circumference /
    hip girth).
    """
    m = measure_body(body, rest)
    waist_z, hem_z, hem_perimeter = ring_measure(binding, rest, n_around)
    return {"length": (waist_z - hem_z) / m.waist_to_floor, "width": hem_perimeter / m.hip_girth}


def sized_skirt(
    body: AnnyBody, rest: FloatArray, *, length: float = 0.45, width: float = 1.6,
    n_rings: int = 12, n_around: int = 32, ease: float = 0.015,
) -> GarmentBinding:
    """An A-line skirt sized relative to the body (paper §5.3's ratios).

    Parameters
    ----------
    body : AnnyBody
    rest : (V, 3) float
        The body it is built on.
    length : float
        Skirt length as a fraction of the waist-to-floor distance (0.45: above the knee).
    width : float
        Target hem circumference as a multiple of the hip girth (1.0 would be a tube skirt
        pressed against the hips; the A-line needs about 1.3 or more). The realised ratio,
        which :func:`skirt_fit` measures, is what a dataset records.
    n_rings, n_around : int
        Resolution: ``n_rings * n_around`` vertices; the same for every size, so sizes share
        one topology and can be trained together.
    ease : float
        Clearance over the body at the waist, metres.
    """
    if not 0.1 <= length <= 0.95:
        raise ValidationError("skirt length ratio must lie in [0.1, 0.95]", field="fit.length",
                              value=length)
    if not 1.0 <= width <= 4.0:
        raise ValidationError("skirt width ratio must lie in [1.0, 4.0]", field="fit.width",
                              value=width)
    m = measure_body(body, rest)
    length_m = length * m.waist_to_floor
    # the hem radius of an equivalent circle, minus the widest hip radius, over the length
    hip_radius = m.hip_girth / (2 * np.pi)
    flare = max(width * hip_radius - hip_radius, 0.0) / length_m
    return procedural_skirt(rest, body.faces, body.joint_names, body.skinning_weights,
                            n_rings=n_rings, n_around=n_around, length=length_m / m.height,
                            flare=flare, ease=ease)


# ---------------------------------------------------------------------------- simulation


@dataclass(frozen=True)
class SimulationResult:
    """One simulated garment sequence and its quality report.

    Attributes
    ----------
    clothing : MeshSequence
        The simulated garment, ``(T, n, 3)``, on the garment's topology.
    penetration_mm : (T,) float64
        Deepest cloth vertex inside the body per frame, mm (0 when none is inside).
    inside_fraction : (T,) float64
        Share of cloth vertices inside the body per frame.
    stretch : (T, 3) float64
        Edge length / rest length per frame: columns min, mean, max.
    seconds : float
        Wall time of the simulation (preroll included, set-up and kernel compilation not).
    seconds_per_frame : float
        ``seconds`` over the simulated frames (preroll included).
    settings : dict
        Material, substeps, iterations and contact settings, as JSON-ready data.
    """

    clothing: MeshSequence
    penetration_mm: FloatArray
    inside_fraction: FloatArray
    stretch: FloatArray
    seconds: float
    seconds_per_frame: float
    settings: dict[str, Any] = field(default_factory=dict)

    def report(self) -> dict[str, Any]:
        """Summary statistics as JSON-ready data."""
        return {
            "frames": self.clothing.n_frames,
            "cloth_vertices": self.clothing.n_vertices,
            "seconds": self.seconds,
            "seconds_per_frame": self.seconds_per_frame,
            "penetration_mm_max": float(self.penetration_mm.max()),
            "penetration_mm_mean": float(self.penetration_mm.mean()),
            "inside_fraction_mean": float(self.inside_fraction.mean()),
            "stretch_min": float(self.stretch[:, 0].min()),
            "stretch_mean": float(self.stretch[:, 1].mean()),
            "stretch_max": float(self.stretch[:, 2].max()),
            **self.settings,
        }


def unique_edges(faces: IntArray) -> IntArray:
    """The undirected edges of a triangle mesh, ``(E, 2)`` int64 sorted per row."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0).astype(np.int64)


def edge_lengths(vertices: FloatArray, edges: IntArray) -> FloatArray:
    """Length of every edge in every frame: one sparse difference product for all frames (a
    gather along the vertex axis costs 5x).

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int

    Returns
    -------
    (T, E) float64
    """
    p = np.asarray(vertices, dtype=np.float64)
    t, n = p.shape[:2]
    m = len(edges)
    rows = np.r_[np.arange(m), np.arange(m)]
    difference = sparse.csr_matrix((np.r_[np.ones(m), -np.ones(m)],
                                    (rows, np.r_[edges[:, 0], edges[:, 1]])), shape=(m, n))
    d = (difference @ np.ascontiguousarray(p.transpose(1, 0, 2)).reshape(n, 3 * t))
    d = d.reshape(m, t, 3)
    return np.asarray(np.sqrt(np.einsum("etk,etk->te", d, d)))


def stretch_stats(vertices: FloatArray, edges: IntArray, rest_lengths: FloatArray
                  ) -> FloatArray:
    """Edge length ratios per frame: min, mean, max.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int
    rest_lengths : (E,) float

    Returns
    -------
    (T, 3) float64
    """
    ratio = edge_lengths(vertices, edges) / rest_lengths[None]
    return np.stack([ratio.min(axis=1), ratio.mean(axis=1), ratio.max(axis=1)], axis=1)


@functools.lru_cache(maxsize=1)
def _depth_kernel() -> Any:
    """A warp kernel: depth of each point inside a closed mesh (0 outside), metres."""
    wp, _ = _require_newton()

    @wp.kernel
    def inside_depth(  # type: ignore[no-untyped-def]
        mesh: wp.uint64,  # type: ignore[name-defined]
        points: wp.array(dtype=wp.vec3),  # type: ignore[valid-type]
        max_dist: float,
        depth: wp.array(dtype=float),  # type: ignore[valid-type]
    ):
        tid = wp.tid()
        p = points[tid]
        q = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
        d = float(0.0)  # noqa: UP018 - warp needs the explicit type for a mutable local
        if q.result and q.sign < 0.0:
            c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
            d = wp.length(p - c)
        depth[tid] = d

    return inside_depth


def _pin_indices(binding: GarmentBinding, rest: FloatArray,
                 pin: PinMode | IntArray) -> IntArray:
    """Vertices held kinematically: the waistband (``hang == 0``), the top 1.5 cm (of the
    garment, or of each of its separate pieces), or given."""
    if isinstance(pin, str):
        if pin == "none":
            return np.zeros(0, dtype=np.int64)
        if pin == "waistband" and (binding.hang > 0).any():
            return np.flatnonzero(binding.hang == 0)
        if pin in ("waistband", "top"):
            return np.flatnonzero(rest[:, 2] > rest[:, 2].max() - 0.015)
        if pin == "tops":
            piece = connected_pieces(binding.faces, binding.n_vertices)
            top = np.full(int(piece.max()) + 1, -np.inf)
            np.maximum.at(top, piece, rest[:, 2])
            return np.flatnonzero(rest[:, 2] > top[piece] - 0.015)
        raise ValidationError("pin must be 'waistband', 'top', 'tops', 'none' or vertex "
                              "indices", field="pin", value=pin)
    idx = np.unique(np.asarray(pin, dtype=np.int64))
    if idx.size and (idx.min() < 0 or idx.max() >= binding.n_vertices):
        raise ValidationError(f"pin index out of range for {binding.n_vertices} vertices",
                              field="pin", value=int(idx.max()))
    return idx


def _preroll_motion(body: AnnyBody, shape: Mapping[str, float], pose0: FloatArray,
                    translation0: FloatArray, blend: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The preroll's motion from the standard pose into a clip's first frame.

    Every joint turns along its shortest arc (its rotation vector scaled by ``blend``) and the
    root moves in a straight line from where the standard pose has it, so a limb swings
    round the body into the first pose instead of cutting through it on the straight path
    between rest and posed vertex positions (which also shrinks a body whose first frame is
    turned about its axis: at 120 degrees of yaw half-way vertices are at half their radius).

    Parameters
    ----------
    body : AnnyBody
    shape : mapping
    pose0 : (J, 3) float
        Frame 0's local joint rotations.
    translation0 : (3,) float
        Frame 0's root translation.
    blend : (P,) float
        0 (the standard pose) to 1 (frame 0).

    Returns
    -------
    pose : (P, J, 3) float64
    translation : (P, 3) float64
    """
    zero = body.joint_transforms(shape, np.zeros((1, *pose0.shape)), np.zeros((1, 3)))
    rest_translation = -zero[0, 0, :3, 3]  # the root translation of the standard pose
    b = blend[:, None]
    return (b[:, :, None] * pose0[None], (1 - b) * rest_translation[None]
            + b * translation0[None])


def _from_rest(posed: FloatArray, rest: FloatArray, blend: FloatArray) -> FloatArray:
    """Preroll positions ``(P, n, 3)`` corrected to start exactly at ``rest`` ``(n, 3)``.

    The zero pose is Anny's standard pose to within millimetres (8 mm at most on its
    1,229-vertex topology): the difference fades out over the preroll, so the track starts at
    the cloth's rest placement and ends at frame 0 without a jump.
    """
    return posed + (1 - blend)[:, None, None] * (rest - posed[0])[None]


def simulate_garment(
    body: AnnyBody,
    garment: GarmentBinding,
    *,
    shape: Mapping[str, float] | None = None,
    pose: FloatArray,
    translation: FloatArray,
    fps: float = 30.0,
    material: Material | None = None,
    substeps: int = 10,
    iterations: int = 5,
    pin: PinMode | IntArray = "waistband",
    preroll_frames: int = 10,
    contact_stiffness: float = DEFAULT_CONTACT_STIFFNESS,
    pin_stiffness: float | None = DEFAULT_PIN_STIFFNESS,
    garment_body: AnnyBody | None = None,
    name: str = "simulation",
    on_frame: FrameFn | None = None,
) -> SimulationResult:
    """Simulate a garment on a moving Anny body with newton's VBD cloth solver.

    Parameters
    ----------
    body : AnnyBody
        The collider (the posed body mesh in its topology).
    garment : GarmentBinding
        The garment; its rest placement on the body is the cloth's rest shape.
    shape : mapping, optional
        Body shape (Anny phenotypes, neutral if omitted).
    pose : (T, J, 3) float
        Local joint rotations (rotation vectors).
    translation : (T, 3) float
        Root translation, metres.
    fps : float
    material : Material, optional
        Cloth material (defaults to :class:`Material`'s defaults, a cotton-like cloth).
    substeps, iterations : int
        Solver substeps per frame and VBD iterations per substep (prefer more substeps over
        more iterations).
    pin : {"waistband", "top", "tops", "none"} or (k,) int
        Pinned vertices (see ``pin_stiffness``): the garment's band it hangs from
        (``hang == 0``: a skirt's or trousers' waistband, a dress's top band, a T-shirt's
        shoulders), the garment's top 1.5 cm, the top 1.5 cm of each separate piece (a
        MakeHuman suit: the jacket's collar and the trousers' waistband), nothing, or
        explicit indices.
    preroll_frames : int
        Unrecorded frames that turn the body from the standard pose into frame 0 (every joint's
        rotation blended along its shortest arc, the root moved in a straight line).
    contact_stiffness : float
        Normal contact stiffness cloth-body, N/m.
    pin_stiffness : float or None
        Stiffness of the zero-length spring that ties every pinned vertex to its target, N/m
        (:data:`DEFAULT_PIN_STIFFNESS`): the body's contact can push a soft pin out of the
        body where the band's one transform takes it in. ``None``: kinematic pins (zero
        mass, exactly on their targets).
    garment_body : AnnyBody, optional
        The topology the binding refers to when it is not ``body``'s (MakeHuman garments bind
        to ``anny-full``).
    name : str
        Used in error messages.
    on_frame : callable(frame, n_frames), optional
        Called after every recorded frame is simulated and checked, with its 0-based index
        and the number of recorded frames; preroll frames come first with negative indices
        (the last one is -1), so a caller can cancel during the preroll too; without a preroll
        frame 0, the skinned start, is reported before the first substep. For progress and
        cancellation: an exception it raises propagates out of this function, which then
        returns nothing.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationExploded
        Naming the first frame whose positions are not finite, fly more than
        :data:`EXPLODED_DISTANCE_M` from the body or stretch an edge beyond
        :data:`EXPLODED_STRETCH` times its rest length.
    ValidationError
        For bad arguments.
    """
    wp, newton = _require_newton()
    mat = material or Material()
    shape = dict(shape or {})
    pose = np.asarray(pose, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    checks = [("substeps", substeps >= 1), ("iterations", iterations >= 1),
              ("preroll_frames", preroll_frames >= 0), ("fps", math.isfinite(fps) and fps > 0),
              ("contact_stiffness", math.isfinite(contact_stiffness) and contact_stiffness > 0),
              ("pin_stiffness", pin_stiffness is None
               or (math.isfinite(pin_stiffness) and pin_stiffness > 0))]
    for key, ok in checks:
        if not ok:
            raise ValidationError("invalid simulation setting", field=key,
                                  value=locals().get(key))
    gbody = garment_body or body
    n_frames = pose.shape[0]

    # --- kinematics, batched over frames: body collider, garment skinning, pin targets
    body_rest = body.rest_vertices(shape)
    transforms = body.joint_transforms(shape, pose, translation)
    body_frames = skin(body.skinning_weights, transforms, body_rest)  # (T, V, 3)
    g_rest_body = gbody.rest_vertices(shape) if gbody is not body else body_rest
    g_transforms = transforms if gbody is body else gbody.joint_transforms(shape, pose,
                                                                           translation)
    cloth_rest = garment.rest_vertices(g_rest_body)  # (n, 3)
    cloth_weights = garment.skinning_weights(gbody.skinning_weights)
    pinned = _pin_indices(garment, cloth_rest, pin)
    skinned0 = skin(cloth_weights, g_transforms[:1], cloth_rest)[0]
    if pinned.size:
        mean_row = sparse.csr_matrix(np.asarray(cloth_weights[pinned].mean(axis=0)))
        pin_weights = sparse.csr_matrix(sparse.vstack([mean_row] * pinned.size))
        pin_frames = skin(pin_weights, g_transforms, cloth_rest[pinned])  # (T, k, 3)
    else:
        pin_frames = np.zeros((n_frames, 0, 3))
    # preroll: the standard pose blended into frame 0 along the joints' rotations
    if preroll_frames:
        blend = np.linspace(0.0, 1.0, preroll_frames + 1)
        pre_pose, pre_translation = _preroll_motion(body, shape, pose[0], translation[0],
                                                    blend)
        pre_t = body.joint_transforms(shape, pre_pose, pre_translation)
        pre_gt = pre_t if gbody is body else gbody.joint_transforms(shape, pre_pose,
                                                                    pre_translation)
        body_pre = _from_rest(skin(body.skinning_weights, pre_t, body_rest), body_rest, blend)
        pin_pre = _from_rest(skin(pin_weights, pre_gt, cloth_rest[pinned]), cloth_rest[pinned],
                             blend) if pinned.size else np.zeros((len(blend), 0, 3))
    else:
        blend = np.ones(1)
        body_pre, pin_pre = body_frames[:1], pin_frames[:1]
    body_track = np.concatenate([body_pre, body_frames[1:]])
    pin_track = np.concatenate([pin_pre, pin_frames[1:]])
    first_recorded = len(blend) - 1  # index into the tracks of recorded frame 0

    # --- the newton model
    start = skinned0 if preroll_frames == 0 else cloth_rest
    builder = newton.ModelBuilder(gravity=GRAVITY)
    builder.add_cloth_mesh(
        pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0, vel=wp.vec3(0.0, 0.0, 0.0),
        vertices=cloth_rest.astype(np.float32), indices=garment.faces.ravel().tolist(),
        density=mat.density, tri_ke=mat.stretch_stiffness, tri_ka=mat.area_stiffness,
        tri_kd=mat.stretch_damping, edge_ke=mat.bend_stiffness, edge_kd=mat.bend_damping,
        particle_radius=mat.thickness,
    )
    soft = bool(pinned.size) and pin_stiffness is not None
    if soft and pin_stiffness is not None:  # each band vertex keeps its mass, tied to a
        # kinematic anchor particle by a spring
        first_anchor = builder.particle_count
        builder.add_particles(pos=[wp.vec3(*p) for p in cloth_rest[pinned]],
                              vel=[wp.vec3(0.0, 0.0, 0.0)] * pinned.size,
                              mass=[0.0] * pinned.size, radius=[mat.thickness] * pinned.size,
                              flags=[0] * pinned.size)  # inactive: no contact, no dynamics
        for j, i in enumerate(pinned):
            builder.add_spring(int(i), first_anchor + j, float(pin_stiffness), 0.0, 0.0)
        driven = np.arange(first_anchor, first_anchor + pinned.size)
    else:
        for i in pinned:
            builder.particle_mass[int(i)] = 0.0
        driven = pinned
    collider = newton.Mesh(body_track[0].astype(np.float32), body.faces.ravel(),
                           compute_inertia=False, enable_surface_velocity=True)
    cfg = newton.ModelBuilder.ShapeConfig(ke=contact_stiffness, kd=1e-2, mu=mat.friction)
    builder.add_shape_mesh(body=-1, mesh=collider, cfg=cfg)
    builder.color(include_bending=True)
    model = builder.finalize(device="cpu")
    model.soft_contact_ke = contact_stiffness
    model.soft_contact_kd = 1e-2
    model.soft_contact_mu = mat.friction
    # the collider's local box is its first-frame box: widen it, or contacts vanish once the
    # body walks out of it
    model.shape_collision_aabb_lower.assign(np.full((model.shape_count, 3), -1e3, np.float32))
    model.shape_collision_aabb_upper.assign(np.full((model.shape_count, 3), 1e3, np.float32))
    pipeline = newton.CollisionPipeline(model, soft_contact_gap=CONTACT_GAP_M)
    if soft:
        model.spring_rest_length.zero_()  # a pin's target is a point, not a distance
    solver = newton.solvers.SolverVBD(model, iterations=iterations, collision_pipeline=pipeline)
    state_a, state_b, control = model.state(), model.state(), model.control()
    for state in (state_a, state_b):
        q = state.particle_q.numpy()
        q[:garment.n_vertices] = start
        q[driven] = pin_track[0]
    mesh = collider.mesh
    points = mesh.points.numpy()  # zero-copy views on the CPU
    velocities = mesh.velocities.numpy()
    depth_kernel = _depth_kernel()
    depth = wp.zeros(garment.n_vertices, dtype=float, device="cpu")

    edges = unique_edges(garment.faces)
    rest_lengths = np.linalg.norm(cloth_rest[edges[:, 0]] - cloth_rest[edges[:, 1]], axis=1)
    lo_box, hi_box = body_frames.min(axis=(0, 1)), body_frames.max(axis=(0, 1))
    out = np.empty((n_frames, garment.n_vertices, 3))
    penetration = np.zeros(n_frames)
    inside = np.zeros(n_frames)
    dt = 1.0 / (fps * substeps)
    started = time.perf_counter()
    if first_recorded == 0 and on_frame is not None:  # frame 0 is the skinned start
        on_frame(0, n_frames)
    for k in range(1, len(body_track)):
        # the substep loop is inherent to time integration; the work inside is warp kernels
        frame_velocity = ((body_track[k] - body_track[k - 1]) * fps).astype(np.float32)
        pin_velocity = ((pin_track[k] - pin_track[k - 1]) * fps).astype(np.float32)
        for s in range(1, substeps + 1):
            a = s / substeps
            points[:] = (1 - a) * body_track[k - 1] + a * body_track[k]
            velocities[:] = frame_velocity
            mesh.refit()
            if pinned.size:
                q, qd = state_a.particle_q.numpy(), state_a.particle_qd.numpy()
                q[driven] = (1 - a) * pin_track[k - 1] + a * pin_track[k]
                qd[driven] = pin_velocity
            solver.step(state_a, state_b, control, None, dt)
            state_a, state_b = state_b, state_a
        f = k - first_recorded
        if f < 0:  # the preroll: reported (negative), not recorded
            if on_frame is not None:
                on_frame(f, n_frames)
            continue
        x = state_a.particle_q.numpy()[:garment.n_vertices].astype(np.float64)
        _check_frame(x, f, edges, rest_lengths, lo_box, hi_box, name)
        out[f] = x
        wp.launch(depth_kernel, dim=garment.n_vertices,
                  inputs=[mesh.id, state_a.particle_q, 1.0, depth], device="cpu")
        d = depth.numpy()
        penetration[f] = 1000.0 * float(d.max())
        inside[f] = float((d > 0).mean())
        if on_frame is not None:
            on_frame(f, n_frames)
    if first_recorded == 0:  # no preroll: frame 0 is the skinned start, not simulated
        out[0] = skinned0
        points[:] = body_track[0]
        mesh.refit()
        state_a.particle_q.numpy()[:garment.n_vertices] = skinned0
        wp.launch(depth_kernel, dim=garment.n_vertices,
                  inputs=[mesh.id, state_a.particle_q, 1.0, depth], device="cpu")
        penetration[0] = 1000.0 * float(depth.numpy().max())
        inside[0] = float((depth.numpy() > 0).mean())
    seconds = time.perf_counter() - started
    settings = {"material": mat.to_dict(), "substeps": substeps, "iterations": iterations,
                "preroll_frames": preroll_frames, "contact_stiffness": contact_stiffness,
                "pinned_vertices": int(pinned.size),
                "pin_stiffness": pin_stiffness if soft else None, "solver": "newton.SolverVBD",
                "newton_version": str(getattr(newton, "__version__", "unknown"))}
    return SimulationResult(
        clothing=MeshSequence(out, garment.faces, fps=fps, uvs=garment.uvs,
                              face_uvs=garment.face_uvs, source=name),
        penetration_mm=penetration, inside_fraction=inside,
        stretch=stretch_stats(out, edges, rest_lengths), seconds=seconds,
        seconds_per_frame=seconds / max(len(body_track) - 1, 1), settings=settings,
    )


def _check_frame(x: FloatArray, frame: int, edges: IntArray, rest_lengths: FloatArray,
                 lo: FloatArray, hi: FloatArray, name: str) -> None:
    """Raise :class:`SimulationExploded` if a frame's positions diverged."""
    if not np.isfinite(x).all():
        vertex = int(np.argwhere(~np.isfinite(x).all(axis=1))[0, 0])
        raise SimulationExploded(f"the simulation diverged: vertex {vertex} is not finite",
                                 file=name, frame=frame, field="positions")
    off = np.maximum(lo - x, 0) + np.maximum(x - hi, 0)
    far = float(np.linalg.norm(off, axis=1).max())
    if far > EXPLODED_DISTANCE_M:
        raise SimulationExploded(
            f"the simulation diverged: cloth {far:.2f} m away from the body", file=name,
            frame=frame, field="positions", value=round(far, 3))
    ratio = float((np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) / rest_lengths).max())
    if ratio > EXPLODED_STRETCH:
        raise SimulationExploded(
            f"the simulation diverged: an edge stretched to {ratio:.1f}x its rest length",
            file=name, frame=frame, field="stretch", value=round(ratio, 2))


# ---------------------------------------------------------------------------- datasets


@dataclass(frozen=True)
class SimulationCase:
    """One sequence to simulate: a garment (one size), a material and the recorded fit.

    Attributes
    ----------
    name : str
    garment : GarmentBinding
    material : Material
    fit : dict of str to float
        Garment size as ratios to body measurements (e.g. from :func:`skirt_fit`).
    pose : (T, J, 3) float, optional
        This case's own motion (with ``translation``), for datasets over several motions;
        default the one :func:`simulate_dataset` is given.
    translation : (T, 3) float, optional
    """

    name: str
    garment: GarmentBinding
    material: Material
    fit: dict[str, float] = field(default_factory=dict)
    pose: FloatArray | None = None
    translation: FloatArray | None = None


@dataclass(frozen=True)
class SimulatedDataset:
    """A simulated dataset and the per-sequence simulation reports."""

    dataset: Dataset
    reports: dict[str, dict[str, Any]]
    results: dict[str, SimulationResult]


ProgressFn = Callable[[str, float], None]
#: ``on_frame(case name, frame, n_frames)`` of :func:`simulate_dataset`.
CaseFrameFn = Callable[[str, int, int], None]


def simulate_dataset(
    body: AnnyBody,
    cases: Sequence[SimulationCase],
    *,
    shape: Mapping[str, float] | None = None,
    pose: FloatArray | None = None,
    translation: FloatArray | None = None,
    fps: float = 30.0,
    substeps: int = 10,
    iterations: int = 5,
    pin: PinMode | IntArray = "waistband",
    preroll_frames: int = 10,
    pin_stiffness: float | None = DEFAULT_PIN_STIFFNESS,
    parameters: Sequence[str] = ("material", "fit"),
    garment_body: AnnyBody | None = None,
    name: str = "simulated",
    bundle: str | Path | None = None,
    progress: ProgressFn | None = None,
    on_frame: CaseFrameFn | None = None,
) -> SimulatedDataset:
    """Simulate every case on one body and motion and gather them into a :class:`Dataset`.

    Parameters
    ----------
    body : AnnyBody
    cases : sequence of SimulationCase
        All garments must share one topology (sizes of one pattern).
    shape, pose, translation, fps, substeps, iterations, pin, preroll_frames, pin_stiffness
        As in :func:`simulate_garment` (so is ``garment_body``); pose ``(T, J, 3)``,
        translation ``(T, 3)``: the motion of every case that brings none of its own.
    parameters : sequence of {"material", "fit"}
        The per-sequence semantic parameters to record: ``material`` is
        :meth:`Material.to_vector` (log10 of every parameter, :meth:`Material.names` order),
        ``fit`` the case's fit ratios in sorted-name order.
    name : str
        Dataset name.
    bundle : path, optional
        Also write the dataset as a bundle (``.zip`` or a new folder, see
        ``docs/dataset-format.md``).
    progress : callable(case name, fraction), optional
        Called before each case (fraction of cases done) and once with ``("done", 1.0)``.
    on_frame : callable(case name, frame, n_frames), optional
        :func:`simulate_garment`'s ``on_frame`` with the case's name in front, for progress
        within a sequence and cancellation: an exception it raises propagates and no dataset
        is returned.

    Returns
    -------
    SimulatedDataset
    """
    unknown = sorted(set(parameters) - {"material", "fit"})
    if unknown:
        raise ValidationError("unknown parameter group; expected 'material' or 'fit'",
                              field="parameters", value=unknown[0])
    if not cases:
        raise ValidationError("nothing to simulate", field="cases")
    shape = dict(shape or {})
    sequences, reports, results = [], {}, {}
    for i, case in enumerate(cases):
        case_pose, case_translation = (pose, translation) if case.pose is None else (
            case.pose, case.translation)
        if case_pose is None or case_translation is None:
            raise ValidationError("a case has no motion (give pose and translation)",
                                  field="pose", value=case.name)
        if progress is not None:
            progress(case.name, i / len(cases))
        result = simulate_garment(
            body, case.garment, shape=shape, pose=case_pose, translation=case_translation,
            fps=fps,
            material=case.material, substeps=substeps, iterations=iterations, pin=pin,
            preroll_frames=preroll_frames, pin_stiffness=pin_stiffness,
            garment_body=garment_body, name=case.name,
            on_frame=None if on_frame is None else functools.partial(on_frame, case.name),
        )
        values: dict[str, float | list[float]] = {}
        if "material" in parameters:
            values["material"] = case.material.to_vector()
        if "fit" in parameters:
            values["fit"] = [float(case.fit[k]) for k in sorted(case.fit)] or [1.0]
        sequences.append(ClothSequence(
            name=case.name, clothing=result.clothing,
            body=BodySequence(shape=shape, pose=np.asarray(case_pose, dtype=np.float64),
                              translation=np.asarray(case_translation, dtype=np.float64),
                              model=body.name, source=case.name),
            parameters=values,
        ))
        reports[case.name] = {**result.report(), "fit": dict(case.fit)}
        results[case.name] = result
    if progress is not None:
        progress("done", 1.0)
    dataset = Dataset(tuple(sequences), name=name)
    if bundle is not None:
        from clothlayer.formats import write_bundle

        write_bundle(bundle, dataset)
    return SimulatedDataset(dataset, reports, results)
