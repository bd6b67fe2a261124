"""Length units and up axis of an uploaded sequence: declared, or detected from its size.

A dressed person standing or walking is 1-2.2 m tall and much taller than deep or wide, so on
every frame the longest bounding-box extent is the up axis, and its magnitude tells metres
(~1.7), centimetres (~170) and millimetres (~1700) apart. Uploads that declare ``"auto"`` get
the detected values with a sentence for the job log; uploads that declare their units get a
warning in that sentence when the data disagree.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from clothlayer.errors import ValidationError
from clothlayer.sequence import Units, UpAxis
from clothlayer.typed import FloatArray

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
    idx = np.unique(np.linspace(0, len(v) - 1, min(len(v), _SAMPLE_FRAMES)).astype(int))
    sample = v[idx]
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
    vertices: FloatArray, units: str = "auto", up_axis: str = "auto",
) -> tuple[Units, UpAxis, str]:
    """Declared units and up axis, with ``"auto"`` filled in by :func:`detect_units_and_axis`.

    Parameters
    ----------
    vertices : (T, n, 3) float
    units : {"auto", "m", "cm", "mm"}
    up_axis : {"auto", "y", "z"}

    Returns
    -------
    units, up_axis, message
        The message confirms detected values and flags declared ones the data contradict.
    """
    if units not in ("auto", "m", "cm", "mm"):
        raise ValidationError("units must be 'auto', 'm', 'cm' or 'mm'", field="units",
                              value=units)
    if up_axis not in ("auto", "y", "z"):
        raise ValidationError("up_axis must be 'auto', 'y' or 'z'", field="up_axis",
                              value=up_axis)
    try:
        d_units, d_axis, detected = detect_units_and_axis(vertices)
    except ValidationError:
        if units == "auto" or up_axis == "auto":
            raise
        return cast(Units, units), cast(UpAxis, up_axis), "units and up axis as declared"
    out_units = d_units if units == "auto" else cast(Units, units)
    out_axis = d_axis if up_axis == "auto" else cast(UpAxis, up_axis)
    notes = []
    if units == "auto" or up_axis == "auto":
        notes.append(detected)
    if units != "auto" and units != d_units:
        notes.append(f"warning: declared units {units!r} but the size suggests {d_units!r}")
    if up_axis != "auto" and up_axis != d_axis:
        notes.append(f"warning: declared up axis {up_axis!r} but the shape suggests "
                     f"{d_axis!r}")
    return out_units, out_axis, "; ".join(notes) or "units and up axis as declared (confirmed)"
