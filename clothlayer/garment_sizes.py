"""Sized procedural garments beyond the skirt: dress, T-shirt and trousers.

As :func:`clothlayer.simulation.sized_skirt` / :func:`~clothlayer.simulation.skirt_fit` do
for the skirt, every ``sized_*`` constructor takes target sizes as ratios to body measurements
and every ``*_fit`` measures the ratios a built garment realises on a body (what a simulated
dataset records as its ``fit`` parameters, paper §5.3):

========  =====================================================  ===========================
garment   ratio                                                  reference
========  =====================================================  ===========================
dress     ``length``: top band to hem                            top band to floor
dress     ``width``: hem circumference                           hip girth
tshirt    ``length``: neck base to hem                           neck base to crotch
tshirt    ``sleeve``: sleeve length along the arm                shoulder seam to wrist
tshirt    ``girth``: girth just above the hem                    body girth there
trousers  ``length``: waistband to hem                           waist to floor
trousers  ``width``: one leg's girth just above the hem          that leg's girth there
========  =====================================================  ===========================

Girths are convex-hull perimeters of horizontal sections (a tape measure's reading), taken
on the torso or per leg with arms and hands left out.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np
from scipy.spatial import ConvexHull

from clothlayer.body.anny_model import AnnyBody
from clothlayer.errors import ValidationError
from clothlayer.garments import (
    GarmentBinding,
    arm_progress,
    connected_pieces,
    procedural_dress,
    procedural_trousers,
    procedural_tshirt,
)
from clothlayer.simulation import (
    measure_body,
    ring_measure,
    sized_skirt,
    skirt_fit,
    unique_edges,
)
from clothlayer.typed import FloatArray, IntArray

#: Every procedural garment's size ratios, in the order ``LENGTHxWIDTH``-style sizes give them.
SIZE_KEYS: dict[str, tuple[str, ...]] = {
    "skirt": ("length", "width"),
    "dress": ("length", "width"),
    "tshirt": ("length", "sleeve", "girth"),
    "trousers": ("length", "width"),
}
#: A default size per garment (the sized constructors' defaults).
DEFAULT_SIZES: dict[str, dict[str, float]] = {
    "skirt": {"length": 0.45, "width": 1.6},
    "dress": {"length": 0.55, "width": 1.8},
    "tshirt": {"length": 0.85, "sleeve": 0.3, "girth": 1.2},
    "trousers": {"length": 0.8, "width": 1.4},
}
#: The accepted interval of every ratio (the skirt's as :func:`~clothlayer.simulation.sized_skirt`
#: checks them).
SIZE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "skirt": {"length": (0.1, 0.95), "width": (1.0, 4.0)},
    "dress": {"length": (0.2, 0.95), "width": (1.0, 4.0)},
    "tshirt": {"length": (0.4, 1.0), "sleeve": (0.05, 0.9), "girth": (1.0, 2.0)},
    "trousers": {"length": (0.2, 0.95), "width": (1.0, 3.0)},
}


def check_size(kind: str, size: Mapping[str, float]) -> dict[str, float]:
    """A garment's complete size: ``size`` over :data:`DEFAULT_SIZES`, names and ranges checked.

    Needs no body, so a service can refuse a request before queueing it.

    Parameters
    ----------
    kind : {"skirt", "dress", "tshirt", "trousers"}
    size : mapping of ratio name to value

    Returns
    -------
    dict of every ratio of the garment (:data:`SIZE_KEYS` order)

    Raises
    ------
    ValidationError
        ``field="garment"`` for an unknown garment, ``field="fit.<name>"`` for a ratio the
        garment does not have or a value out of range.
    """
    if kind not in SIZE_KEYS:
        raise ValidationError(f"unknown garment; expected one of {sorted(SIZE_KEYS)}",
                              field="garment", value=kind)
    unknown = sorted(set(size) - set(SIZE_KEYS[kind]))
    if unknown:
        raise ValidationError(f"a {kind} size has the ratios {list(SIZE_KEYS[kind])}",
                              field=f"fit.{unknown[0]}", value=unknown[0])
    values = {k: float(size.get(k, DEFAULT_SIZES[kind][k])) for k in SIZE_KEYS[kind]}
    _check(kind, **values)
    return values



#: Arm and hand bones: their vertices are left out of torso and leg girths.
_ARM = re.compile(r"(clavicle|shoulder|arm|wrist|finger|metacarpal|hand)")
#: Neck and head bones: where a T-shirt's length is measured from.
_NECK = re.compile(r"(neck|head)")
#: Dress top band height as a fraction of the body height (the chest under Anny's arms).
DRESS_TOP = 0.72
#: Trouser waistband height as a fraction of the body height (the skirt's waist).
TROUSER_WAIST = 0.60


def _share(body: AnnyBody, pattern: re.Pattern[str]) -> FloatArray:
    """Per vertex, the share of its skinning weight on the bones ``pattern`` matches."""
    cols = [i for i, n in enumerate(body.joint_names) if pattern.search(n)]
    return np.asarray(body.skinning_weights[:, cols].sum(axis=1)).ravel()


def _section_girth(vertices: FloatArray, edges: IntArray, z: float,
                   side: int = 0) -> float:
    """Convex-hull perimeter of where ``edges`` cross height ``z`` (metres).

    Parameters
    ----------
    vertices : (V, 3) float
    edges : (E, 2) int
    z : float
    side : {0, 1, -1}
        Keep only crossings with ``x > 0`` (1) or ``x < 0`` (-1): one leg.
    """
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    dz = b[:, 2] - a[:, 2]
    t = (z - a[:, 2]) / np.where(dz == 0, np.nan, dz)  # a level edge crosses nowhere
    cross = (t >= 0) & (t <= 1)
    pts = (a + t[:, None] * (b - a))[cross, :2]
    if side:
        pts = pts[np.sign(pts[:, 0]) == side]
    if len(pts) < 3:
        return 0.0
    return float(ConvexHull(pts).area)  # in 2-D, "area" is the perimeter


def _body_edges(body: AnnyBody, keep: np.ndarray) -> IntArray:
    """Edges of the body's skin (its largest piece: Anny's eyeballs are separate pieces whose
    edges would cross every section) with both ends kept, ``(E, 2)``."""
    piece = connected_pieces(body.faces, body.n_vertices)
    skin = piece == np.bincount(piece).argmax()
    edges = unique_edges(body.faces)
    return edges[(keep & skin)[edges].all(axis=1)]


def _garment_edges(binding: GarmentBinding, body_keep: np.ndarray) -> IntArray:
    """Garment edges whose anchors both lie on kept body vertices (on average), ``(E, 2)``."""
    share = (body_keep[binding.triangles] * binding.barycentric).sum(axis=1)
    edges = unique_edges(binding.faces)
    return edges[(share[edges] > 0.5).all(axis=1)]


def _above_hem(garment: FloatArray, faces: IntArray, mask: np.ndarray) -> float:
    """A height just above a garment's hem: 1 cm over the highest hem boundary vertex.

    The hem vertices are the boundary vertices in ``mask`` (the torso, the legs) in the lower
    half of the garment; on a coarse body the hem is jagged, and a section under its top
    would cut through the gaps.
    """
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    boundary = np.zeros(len(garment), dtype=bool)
    boundary[edges[counts == 1].ravel()] = True
    z = garment[:, 2]
    low = boundary & mask & (z < 0.5 * (z[mask].max() + z[mask].min()))
    return float(z[low].max() if low.any() else z[mask].min()) + 0.01


def _check(kind: str, **size: float) -> None:
    """Refuse ratios outside :data:`SIZE_RANGES` (``field="fit.<name>"``)."""
    for key, value in size.items():
        low, high = SIZE_RANGES[kind][key]
        if not (np.isfinite(value) and low <= value <= high):
            raise ValidationError(f"{kind} {key} ratio must lie in [{low:g}, {high:g}]",
                                  field=f"fit.{key}", value=value)


# ---------------------------------------------------------------------------- dress


def dress_fit(binding: GarmentBinding, body: AnnyBody, rest: FloatArray, n_around: int
              ) -> dict[str, float]:
    """Measured fit of a ring-grid dress on a body, as ratios to body measurements.

    Parameters
    ----------
    binding : GarmentBinding
        From :func:`sized_dress` (ring grid, ``n_around`` vertices per ring).
    body : AnnyBody
    rest : (V, 3) float
        The body's rest vertices.
    n_around : int

    Returns
    -------
    dict with ``length`` (top band to hem / top band to floor) and ``width`` (hem
    circumference / hip girth).
    """
    m = measure_body(body, rest)
    top_z, hem_z, hem_perimeter = ring_measure(binding, rest, n_around)
    return {"length": (top_z - hem_z) / (top_z - m.floor_z), "width": hem_perimeter / m.hip_girth}


def sized_dress(
    body: AnnyBody, rest: FloatArray, *, length: float = 0.55, width: float = 1.8,
    n_rings: int = 20, n_around: int = 48, ease: float = 0.02,
) -> GarmentBinding:
    """A loose A-line dress from the chest, sized relative to the body.

    Parameters
    ----------
    body : AnnyBody
    rest : (V, 3) float
        The body it is built on.
    length : float
        Top band to hem as a fraction of the top band's height over the floor (0.55: above
        the knee).
    width : float
        Target hem circumference as a multiple of the hip girth; the dress falls straight
        from the chest, so the realised ratio (:func:`dress_fit`) is at least that of the
        straight (unflared) dress, 1.3-1.6 on Anny (more for longer dresses, which
        reach down over the spread legs).
    n_rings, n_around : int
        Resolution: ``n_rings * n_around`` vertices, the same for every size.
    ease : float
        Clearance over the chest, metres.

    Returns
    -------
    GarmentBinding
    """
    _check("dress", length=length, width=width)
    m = measure_body(body, rest)
    length_m = length * DRESS_TOP * m.height  # the top band is DRESS_TOP over the floor

    def build(flare: float) -> GarmentBinding:
        return procedural_dress(rest, body.faces, body.joint_names, body.skinning_weights,
                                n_rings=n_rings, n_around=n_around, top=DRESS_TOP,
                                length=length_m / m.height, flare=flare, ease=ease)

    # the straight dress's hem, then the flare that widens it to the target (adding ``f``
    # metres per metre of drop to both radii lengthens the hem by about 2 pi f length)
    straight = dress_fit(build(0.0), body, rest, n_around)["width"] * m.hip_girth
    return build(max(width * m.hip_girth - straight, 0.0) / (2 * np.pi * length_m))


# ---------------------------------------------------------------------------- T-shirt


def _torso_marks(body: AnnyBody, rest: FloatArray) -> tuple[float, float]:
    """Neck base and crotch heights, metres.

    The neck base is the lowest vertex mostly skinned to neck or head bones; the crotch the
    lowest non-arm vertex on the body's midline (``|x| < 1 cm``) above 30 % of the height.
    """
    m = measure_body(body, rest)
    neck = _share(body, _NECK) > 0.5
    mid = (np.abs(rest[:, 0]) < 0.01) & (_share(body, _ARM) < 0.2) \
        & (rest[:, 2] > m.floor_z + 0.3 * m.height)
    neck_z = float(rest[neck, 2].min()) if neck.any() else m.floor_z + 0.84 * m.height
    crotch_z = float(rest[mid, 2].min()) if mid.any() else m.floor_z + 0.47 * m.height
    return neck_z, crotch_z


def tshirt_fit(binding: GarmentBinding, body: AnnyBody, rest: FloatArray
               ) -> dict[str, float]:
    """Measured fit of a T-shirt on a body, as ratios to body measurements.

    Parameters
    ----------
    binding : GarmentBinding
        From :func:`sized_tshirt`.
    body : AnnyBody
    rest : (V, 3) float

    Returns
    -------
    dict with ``length`` (neck base to hem / neck base to crotch), ``sleeve`` (how far the
    sleeves reach along the arm / shoulder seam to wrist, mean of both arms) and ``girth``
    (torso girth 1 cm above the top of the hem / the body's there).
    """
    neck_z, crotch_z = _torso_marks(body, rest)
    garment = binding.rest_vertices(rest)
    torso = _share(body, _ARM) < 0.5
    on_torso = (torso[binding.triangles] * binding.barycentric).sum(axis=1) > 0.5
    hem_z = float(garment[on_torso, 2].min())
    along, arm_length = arm_progress(rest, body.joint_names, body.skinning_weights)
    reach = (along / arm_length)[binding.triangles]
    reach = (reach * binding.barycentric).sum(axis=1)
    sleeves = [float(reach[~on_torso & (np.sign(garment[:, 0]) == s)].max(initial=0.0))
               for s in (1, -1)]
    z = _above_hem(garment, binding.faces, on_torso)
    girth = _section_girth(garment, _garment_edges(binding, torso), z) / \
        max(_section_girth(rest, _body_edges(body, torso), z), 1e-9)
    return {"length": (neck_z - hem_z) / (neck_z - crotch_z),
            "sleeve": float(np.mean(sleeves)), "girth": girth}


def sized_tshirt(
    body: AnnyBody, rest: FloatArray, *, length: float = 0.85, sleeve: float = 0.3,
    girth: float = 1.2, subdivisions: int = 0,
) -> GarmentBinding:
    """A loose T-shirt sized relative to the body.

    Parameters
    ----------
    body : AnnyBody
    rest : (V, 3) float
        The body it is built on.
    length : float
        Neck base to hem as a fraction of neck base to crotch (1.0: down to the crotch).
    sleeve : float
        Sleeve length as a fraction of the arm, shoulder seam to wrist.
    girth : float
        Target girth just above the hem as a multiple of the body's there (the clearance at
        the hem is ``(girth - 1) * body girth / 2 pi``; the shoulders keep 1.2 cm). The
        realised ratio (:func:`tshirt_fit`) is smaller where the arms cut the clearance.
    subdivisions : int
        Midpoint subdivisions of the body's triangles (resolution).

    Returns
    -------
    GarmentBinding
    """
    _check("tshirt", length=length, sleeve=sleeve, girth=girth)
    m = measure_body(body, rest)
    neck_z, crotch_z = _torso_marks(body, rest)
    hem_z = neck_z - length * (neck_z - crotch_z)
    torso = _share(body, _ARM) < 0.5
    body_girth = _section_girth(rest, _body_edges(body, torso), hem_z + 0.02)
    ease_hem = max((girth - 1.0) * body_girth / (2 * np.pi), 0.006)
    return procedural_tshirt(rest, body.faces, body.joint_names, body.skinning_weights,
                             hem=(hem_z - m.floor_z) / m.height, sleeve=sleeve,
                             ease_top=min(0.012, ease_hem), ease_hem=ease_hem,
                             subdivisions=subdivisions)


# ---------------------------------------------------------------------------- trousers


def trousers_fit(binding: GarmentBinding, body: AnnyBody, rest: FloatArray
                 ) -> dict[str, float]:
    """Measured fit of trousers on a body, as ratios to body measurements.

    Parameters
    ----------
    binding : GarmentBinding
        From :func:`sized_trousers`.
    body : AnnyBody
    rest : (V, 3) float

    Returns
    -------
    dict with ``length`` (waistband to hem / waist to floor) and ``width`` (a leg's girth
    1 cm above the top of the hem / the body leg's there, mean of both legs).
    """
    m = measure_body(body, rest)
    garment = binding.rest_vertices(rest)
    top_z, hem_z = float(garment[:, 2].max()), float(garment[:, 2].min())
    not_arm = _share(body, _ARM) < 0.2
    g_edges, b_edges = _garment_edges(binding, not_arm), _body_edges(body, not_arm)
    z = _above_hem(garment, binding.faces, np.ones(len(garment), dtype=bool))
    ratios = [_section_girth(garment, g_edges, z, s)
              / max(_section_girth(rest, b_edges, z, s), 1e-9) for s in (1, -1)]
    return {"length": (top_z - hem_z) / (m.waist_z - m.floor_z),
            "width": float(np.mean(ratios))}


def sized_trousers(
    body: AnnyBody, rest: FloatArray, *, length: float = 0.8, width: float = 1.4,
    subdivisions: int = 0,
) -> GarmentBinding:
    """Trousers sized relative to the body.

    Parameters
    ----------
    body : AnnyBody
    rest : (V, 3) float
        The body it is built on.
    length : float
        Waistband to hem as a fraction of the waist-to-floor distance (the hem stays above the
        ankles: about 0.85 at most on Anny).
    width : float
        Target leg girth at the hem as a multiple of the body leg's girth there (the
        clearance at the hem is ``(width - 1) * leg girth / 2 pi``; the waistband keeps 1 cm).
    subdivisions : int
        Midpoint subdivisions of the body's triangles (resolution).

    Returns
    -------
    GarmentBinding
    """
    _check("trousers", length=length, width=width)
    m = measure_body(body, rest)
    waist_z = m.floor_z + TROUSER_WAIST * m.height
    hem_z = waist_z - length * (waist_z - m.floor_z)
    b_edges = _body_edges(body, _share(body, _ARM) < 0.2)
    leg_girth = np.mean([_section_girth(rest, b_edges, hem_z + 0.02, s) for s in (1, -1)])
    ease_hem = max((width - 1.0) * float(leg_girth) / (2 * np.pi), 0.006)
    try:
        return procedural_trousers(rest, body.faces, body.joint_names, body.skinning_weights,
                                   waist=TROUSER_WAIST, length=(waist_z - hem_z) / m.height,
                                   ease_waist=min(0.01, ease_hem), ease_hem=ease_hem,
                                   subdivisions=subdivisions)
    except ValidationError as exc:
        raise ValidationError(exc.message, field="fit.length", value=length) from None


# ---------------------------------------------------------------------------- by name

def sized_garment(
    kind: str, body: AnnyBody, rest: FloatArray, size: Mapping[str, float], *,
    n_rings: int = 16, n_around: int = 48, subdivisions: int = 0,
) -> GarmentBinding:
    """A procedural garment by name, sized by its ratios (:data:`SIZE_KEYS`).

    Parameters
    ----------
    kind : {"skirt", "dress", "tshirt", "trousers"}
    body : AnnyBody
    rest : (V, 3) float
        The body it is built on.
    size : mapping
        The garment's ratios by name; missing ones take :data:`DEFAULT_SIZES`.
    n_rings, n_around : int
        Ring-grid resolution of the skirt and the dress.
    subdivisions : int
        Resolution of the T-shirt and trousers (which follow the body's triangles).

    Raises
    ------
    ValidationError
        For an unknown garment (``field="garment"``) or size name (``field="fit.<name>"``),
        or a ratio out of range.
    """
    s = check_size(kind, size)
    if kind == "skirt":
        return sized_skirt(body, rest, length=s["length"], width=s["width"], n_rings=n_rings,
                           n_around=n_around)
    if kind == "dress":
        return sized_dress(body, rest, length=s["length"], width=s["width"], n_rings=n_rings,
                           n_around=n_around)
    if kind == "tshirt":
        return sized_tshirt(body, rest, length=s["length"], sleeve=s["sleeve"],
                            girth=s["girth"], subdivisions=subdivisions)
    return sized_trousers(body, rest, length=s["length"], width=s["width"],
                          subdivisions=subdivisions)


def garment_fit(kind: str, binding: GarmentBinding, body: AnnyBody, rest: FloatArray,
                n_around: int = 48) -> dict[str, float]:
    """The measured fit ratios of a garment :func:`sized_garment` built (``n_around``: the
    ring-grid resolution of a skirt or dress)."""
    if kind == "skirt":
        return skirt_fit(binding, body, rest, n_around)
    if kind == "dress":
        return dress_fit(binding, body, rest, n_around)
    if kind == "tshirt":
        return tshirt_fit(binding, body, rest)
    if kind == "trousers":
        return trousers_fit(binding, body, rest)
    raise ValidationError(f"unknown garment; expected one of {sorted(SIZE_KEYS)}",
                          field="garment", value=kind)
