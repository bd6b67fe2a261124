"""Length units and up axis of an uploaded sequence: declared, or detected from its size.

A dressed person standing or walking is 1-2.2 m tall and much taller than deep or wide, so on
every frame the longest bounding-box extent is the up axis, and its magnitude tells metres
(~1.7), centimetres (~170) and millimetres (~1700) apart (:func:`resolve_units_and_axis`, for a
raw capture of the whole dressed person).

A garment alone says neither (a skirt is wider than tall), but it is worn by a body in metres,
Z-up: :func:`resolve_on_body` tries every unit and axis and keeps the ones that put the
clothing on its body, at most 1.6 times the body's size and not a speck beside it (a unit that
is 10 or 100 times too small shrinks the garment towards the origin; one too large or a wrong
axis puts it metres away). A clothing already converted by its declared units (a bundle) is
judged the same way with ``units="m", up_axis="z"``.

The rule is one for every path: ``"auto"`` (the default) gets the detected value with a
sentence for the job log, and a declared value that the data contradict is refused with a
:class:`ValidationError` naming the field, the file and the frame (never a logged warning).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from clothlayer.errors import ValidationError
from clothlayer.sequence import Units, UpAxis
from clothlayer.typed import FloatArray, IntArray

#: Heights (in the detected unit) accepted as a person: a child to a tall adult with hair,
#: raised arms or a hat.
PERSON_HEIGHT_RANGE_M = (0.5, 2.6)
#: Candidate units, tried from the largest to the smallest unit.
_UNITS: tuple[tuple[Units, float], ...] = (("m", 1.0), ("cm", 0.01), ("mm", 0.001))
#: Frames looked at (evenly spaced): enough to see past a crouch or a lying frame.
_SAMPLE_FRAMES = 16


def _frame_extents(vertices: FloatArray) -> FloatArray:
    """Per-frame bounding-box extents of evenly spaced frames, ``(k, 3)``."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[-1] != 3 or v.shape[0] == 0 or v.shape[1] == 0:
        raise ValidationError("vertices must have shape (frames, vertices, 3)",
                              field="vertices", value=tuple(v.shape))
    sample = v[_sample_index(len(v))]
    if not np.isfinite(sample).all():
        raise ValidationError("vertices are not finite", field="vertices")
    return np.asarray(sample.max(axis=1) - sample.min(axis=1))


def detect_units_and_axis(vertices: FloatArray) -> tuple[Units, UpAxis, str]:
    """Detect the length unit and up axis of a person's mesh sequence from its size.

    Parameters
    ----------
    vertices : (T, n, 3) float
        Positions as uploaded (any unit, Y-up or Z-up).

    Returns
    -------
    units : {"m", "cm", "mm"}
    up_axis : {"y", "z"}
    message : str
        The detection and its evidence, for the job log.

    Raises
    ------
    ValidationError
        When no unit gives a person-sized height, or X is the longest extent (lying actor or
        an X-up file, which the library does not accept).
    """
    ext = _frame_extents(vertices)
    median = np.median(ext, axis=0)
    longest = int(np.argmax(median))
    if longest == 0:
        raise ValidationError(
            "the longest extent of the person is along X; only Y-up and Z-up data are "
            "accepted (declare up_axis, or rotate the data)", field="up_axis",
            value=[round(float(x), 4) for x in median])
    up_axis = cast(UpAxis, "yz"[longest - 1])
    other = median[3 - longest]
    height = float(median[longest])
    fits = [(u, s) for u, s in _UNITS
            if PERSON_HEIGHT_RANGE_M[0] <= height * s <= PERSON_HEIGHT_RANGE_M[1]]
    if not fits:
        raise ValidationError(
            f"a person {height:g} units tall is not 0.5-2.6 m in metres, centimetres or "
            "millimetres; declare the units", field="units", value=round(height, 4))
    units, scale = fits[0]
    ratio = height / max(float(other), 1e-12)
    message = (
        f"detected units {units!r} and up axis {up_axis!r}: the person is "
        f"{height * scale:.3f} m tall along {up_axis.upper()} (median over "
        f"{len(ext)} frames), {ratio:.1f}x the other vertical-candidate extent"
    )
    if ratio < 1.5:
        message += "; the up axis is ambiguous (the person may be lying or crouching)"
    return units, up_axis, message


def resolve_units_and_axis(
    vertices: FloatArray, units: str = "auto", up_axis: str = "auto", *,
    source: str | None = None,
) -> tuple[Units, UpAxis, str]:
    """Units and up axis of a raw capture: ``"auto"`` detected, declared values checked.

    Parameters
    ----------
    vertices : (T, n, 3) float
        The dressed person as uploaded.
    units : {"auto", "m", "cm", "mm"}
    up_axis : {"auto", "y", "z"}
    source : str, optional
        The file, for errors.

    Returns
    -------
    units, up_axis, message
        The message confirms the detected values (for the job log).

    Raises
    ------
    ValidationError
        ``field="units"``: the declared unit makes the person implausibly tall on a frame
        (named) while another unit makes them person-sized; ``field="up_axis"``: the declared
        axis is not the person's clearly longest extent on a frame; or a detection failure.
    """
    _check_choices(units, up_axis)
    try:
        d_units, d_axis, detected = detect_units_and_axis(vertices)
    except ValidationError as exc:
        if units == "auto" or up_axis == "auto":
            raise ValidationError(exc.message, file=source, field=exc.field,
                                  value=exc.value) from None
        # nothing is person-sized in any unit: the height check after conversion decides
        return cast(Units, units), cast(UpAxis, up_axis), "units and up axis as declared"
    ext = _frame_extents(vertices)
    frames = _sample_index(len(np.asarray(vertices)) if np.asarray(vertices).ndim == 3 else 1)
    if units != "auto" and units != d_units:
        scale = dict(_UNITS)[cast(Units, units)]
        heights = ext.max(axis=1) * scale
        bad = int(np.argmax((heights < PERSON_HEIGHT_RANGE_M[0])
                            | (heights > PERSON_HEIGHT_RANGE_M[1])))
        raise ValidationError(
            f"declared units {units!r} make the person {heights[bad]:.4g} m tall; the data are "
            f"in {d_units!r} ({detected})", file=source, frame=int(frames[bad]),
            field="units", value=units)
    if up_axis != "auto" and up_axis != d_axis and "ambiguous" not in detected:
        axis = "yz".index(up_axis) + 1
        bad = int(np.argmax(ext[:, axis] < ext.max(axis=1)))
        raise ValidationError(
            f"declared up axis {up_axis!r}, but the person's height is along "
            f"{d_axis.upper()} ({detected})", file=source, frame=int(frames[bad]),
            field="up_axis", value=up_axis)
    out_units = d_units if units == "auto" else cast(Units, units)
    out_axis = d_axis if up_axis == "auto" else cast(UpAxis, up_axis)
    if units == "auto" or up_axis == "auto":
        return out_units, out_axis, detected
    return out_units, out_axis, "units and up axis as declared (confirmed)"


def _check_choices(units: str, up_axis: str) -> None:
    if units not in ("auto", "m", "cm", "mm"):
        raise ValidationError("units must be 'auto', 'm', 'cm' or 'mm'", field="units",
                              value=units)
    if up_axis not in ("auto", "y", "z"):
        raise ValidationError("up_axis must be 'auto', 'y' or 'z'", field="up_axis",
                              value=up_axis)


def _sample_index(n_frames: int) -> IntArray:
    """The frames :func:`_frame_extents` looks at."""
    return np.unique(np.linspace(0, n_frames - 1, min(n_frames, _SAMPLE_FRAMES)).astype(int))


#: A garment on its body: the median distance from a clothing vertex to the nearest body vertex,
#: as a share of the body's height. Tight clothing is within millimetres, a wide skirt's hem
#: some 0.3 m out; a wrong axis or unit puts most of it 0.6 m or more away.
ON_BODY_DISTANCE = 0.25
#: The garment's largest extent as a share of the body's: above, it is larger than any garment
#: (a unit too large); below, a speck (a unit 10 or 100 times too small).
GARMENT_SIZE_RANGE = (0.04, 1.6)
#: Without body vertices (pose-only bodies): the clothing's centre is this close to the root
#: (metres), and its largest extent within this range (metres).
ROOT_DISTANCE_M = 1.0
GARMENT_EXTENT_RANGE_M = (0.05, 3.0)
#: Vertices compared per frame (random but seeded: the decision is reproducible).
_ON_BODY_SAMPLES = 2000
_ON_BODY_FRAMES = 4


@dataclass(frozen=True)
class _Fit:
    units: Units
    up_axis: UpAxis
    size: float  # largest clothing extent / the body's (or metres without body vertices)
    distance: float  # median distance to the body / its height (or root distance, metres)
    worst_frame: int
    fits: bool


def _fits_on_body(clothing: FloatArray, body_vertices: FloatArray | None,
                  body_root: FloatArray | None, units: Units, up_axis: UpAxis) -> _Fit:
    from scipy.spatial import cKDTree

    from clothlayer.sequence import to_canonical_frame

    n = min(len(clothing), len(body_vertices) if body_vertices is not None
            else len(body_root) if body_root is not None else len(clothing))
    idx = np.unique(np.linspace(0, n - 1, min(n, _ON_BODY_FRAMES)).astype(int))
    rng = np.random.default_rng(0)
    sizes, distances = [], []
    for t in idx:
        c = to_canonical_frame(clothing[t], units, up_axis)
        if len(c) > _ON_BODY_SAMPLES:
            c = c[rng.choice(len(c), _ON_BODY_SAMPLES, replace=False)]
        extent = float(np.ptp(c, axis=0).max())
        if body_vertices is not None:
            b = np.asarray(body_vertices[t], dtype=np.float64)
            height = max(float(np.ptp(b, axis=0).max()), 1e-9)
            sizes.append(extent / height)
            distances.append(float(np.median(cKDTree(b).query(c)[0])) / height)
        else:
            assert body_root is not None
            sizes.append(extent)
            distances.append(float(np.linalg.norm(c.mean(axis=0) - body_root[t])))
    size_range = GARMENT_SIZE_RANGE if body_vertices is not None else GARMENT_EXTENT_RANGE_M
    limit = ON_BODY_DISTANCE if body_vertices is not None else ROOT_DISTANCE_M
    bad = [(distances[k] > limit or not size_range[0] <= sizes[k] <= size_range[1])
           for k in range(len(idx))]
    worst = int(idx[bad.index(True)]) if any(bad) else int(idx[int(np.argmax(distances))])
    return _Fit(units, up_axis, float(np.median(sizes)), float(np.median(distances)), worst,
                not any(bad))


def resolve_on_body(
    clothing: FloatArray, body_vertices: FloatArray | None = None,
    body_root: FloatArray | None = None, units: str = "auto", up_axis: str = "auto", *,
    source: str | None = None,
) -> tuple[Units, UpAxis, str]:
    """Units and up axis of a garment, judged against the body that wears it.

    Parameters
    ----------
    clothing : (T, n, 3) float
        The clothing as uploaded (or already converted: then ``units="m", up_axis="z"``).
    body_vertices : (T, V, 3) float, optional
        The body meshes, metres, Z-up (the canonical body).
    body_root : (T, 3) float, optional
        The body's root translation, metres, Z-up: the reference when the body has no
        vertices (a pose-only body).
    units : {"auto", "m", "cm", "mm"}
    up_axis : {"auto", "y", "z"}
    source : str, optional
        The clothing's file, for errors.

    Returns
    -------
    units, up_axis, message
        The values to convert with and a sentence for the job log.

    Raises
    ------
    ValidationError
        ``field="units"`` or ``"up_axis"`` (the declared one, or ``units`` when nothing fits)
        with the frame where the clothing is off its body: no unit and axis put the clothing
        on the body, or the declared ones do not.
    """
    _check_choices(units, up_axis)
    v = np.asarray(clothing, dtype=np.float64)
    if v.ndim != 3 or v.shape[-1] != 3 or v.shape[0] == 0 or v.shape[1] == 0:
        raise ValidationError("clothing vertices must have shape (frames, vertices, 3)",
                              file=source, field="vertices", value=tuple(v.shape))
    if body_vertices is None and body_root is None:
        raise ValidationError("the body has neither vertices nor a translation to judge the "
                              "clothing's units against", file=source, field="units")
    unit_choices = [u for u, _ in _UNITS] if units == "auto" else [cast(Units, units)]
    axis_choices: list[UpAxis] = ["z", "y"] if up_axis == "auto" else [cast(UpAxis, up_axis)]
    fits = [_fits_on_body(v, body_vertices, body_root, u, a)
            for u in unit_choices for a in axis_choices]
    good = [f for f in fits if f.fits]
    reference = "its body" if body_vertices is not None else "its body's root"
    if not good:
        # is it the declaration? then name it; else nothing fits at all
        everything = [_fits_on_body(v, body_vertices, body_root, u, a)
                      for u, _ in _UNITS for a in ("z", "y")]
        possible = [f for f in everything if f.fits]
        first = fits[0]
        if possible and (units != "auto" or up_axis != "auto"):
            best = possible[0]
            field = "units" if units != "auto" and best.units != units else "up_axis"
            if field == "up_axis" and up_axis == "auto":
                field = "units"
            value = units if field == "units" else up_axis
            raise ValidationError(
                f"declared {field} {value!r} put the clothing off {reference} (size "
                f"{first.size:.3g}, median distance {first.distance:.3g}); the data look like "
                f"units {best.units!r}, up axis {best.up_axis!r}", file=source,
                frame=first.worst_frame, field=field, value=value)
        raise ValidationError(
            f"no unit (m, cm, mm) and up axis (y, z) put the clothing on {reference}: "
            "check that the clothing and the body are the same capture, in the same place",
            file=source, frame=first.worst_frame, field="units", value=units)
    # the largest unit that fits: a 10x smaller one can also sit inside the body
    best = min(good, key=lambda f: (-dict(_UNITS)[f.units], f.distance))
    if units != "auto":
        larger = [_fits_on_body(v, body_vertices, body_root, u, best.up_axis)
                  for u, s in _UNITS if s > dict(_UNITS)[best.units]]
        bigger = [f for f in larger if f.fits]
        if bigger:
            raise ValidationError(
                f"declared units {units!r} make the clothing {best.size:.3g}x the size of "
                f"{reference}; in {bigger[0].units!r} it fits it ({bigger[0].size:.2f}x)",
                file=source, frame=best.worst_frame, field="units", value=units)
    message = (f"units {best.units!r} and up axis {best.up_axis!r}: the clothing is "
               f"{best.size:.2f}x the size of {reference} "
               f"(median distance {best.distance:.3f})")
    detected = [name for name, given in (("units", units), ("up axis", up_axis))
                if given == "auto"]
    if detected:
        message = f"detected {' and '.join(detected)}: " + message
    else:
        message = "declared " + message
    return best.units, best.up_axis, message
