"""Units and up-axis detection from a person's size and shape."""

from __future__ import annotations

import numpy as np
import pytest

from clothlayer.errors import ValidationError
from clothlayer.sequence import to_canonical_frame
from clothlayer.units import detect_units_and_axis, resolve_units_and_axis


def _person(n_frames: int = 10, seed: int = 0) -> np.ndarray:
    """A walking box person in metres, Z-up: 0.45 m wide, 0.3 m deep, 1.75 m tall."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([-0.225, -0.15, 0.0], [0.225, 0.15, 1.75], size=(500, 3))
    pts[:2] = [[-0.225, -0.15, 0.0], [0.225, 0.15, 1.75]]
    walk = np.stack([np.zeros(n_frames), -np.linspace(0, 3.0, n_frames),
                     np.zeros(n_frames)], 1)
    return pts[None] + walk[:, None]


def _from_canonical(v: np.ndarray, units: str, up_axis: str) -> np.ndarray:
    """Inverse of to_canonical_frame: (x, y, z)_zup -> (x, z, -y)_yup, then scale."""
    out = v.copy()
    if up_axis == "y":
        out = np.stack([v[..., 0], v[..., 2], -v[..., 1]], -1)
    return out / {"m": 1.0, "cm": 0.01, "mm": 0.001}[units]


@pytest.mark.parametrize("units", ["m", "cm", "mm"])
@pytest.mark.parametrize("up_axis", ["y", "z"])
def test_detects_and_round_trips(units: str, up_axis: str) -> None:
    person = _person()
    raw = _from_canonical(person, units, up_axis)
    got_units, got_axis, message = detect_units_and_axis(raw)
    assert (got_units, got_axis) == (units, up_axis)
    assert "1.750 m tall" in message
    np.testing.assert_allclose(to_canonical_frame(raw, got_units, got_axis), person, atol=1e-9)


def test_walking_far_does_not_fool_the_axis() -> None:
    # 3 m of travel along Y exceeds the height over the whole clip, not on any frame
    assert detect_units_and_axis(_person(40))[1] == "z"


def test_resolve_fills_auto_and_flags_contradictions() -> None:
    raw = _from_canonical(_person(), "cm", "y")
    units, axis, message = resolve_units_and_axis(raw, "auto", "auto")
    assert (units, axis) == ("cm", "y") and "detected units 'cm'" in message
    with pytest.raises(ValidationError, match="declared units 'mm'") as info:
        resolve_units_and_axis(raw, "mm", "y", source="take.zip")
    assert (info.value.field, info.value.file, info.value.frame) == ("units", "take.zip", 0)
    with pytest.raises(ValidationError, match="declared up axis 'z'") as info:
        resolve_units_and_axis(raw, "cm", "z")
    assert info.value.field == "up_axis"
    assert resolve_units_and_axis(raw, "cm", "y")[2].endswith("(confirmed)")
    with pytest.raises(ValidationError):
        resolve_units_and_axis(raw, "inch", "y")


def test_implausible_sizes_are_refused() -> None:
    with pytest.raises(ValidationError, match="declare the units"):
        detect_units_and_axis(_person() * 1e5)
    lying = _person()[..., [2, 1, 0]]
    with pytest.raises(ValidationError, match="along X"):
        detect_units_and_axis(lying)


def test_crane_capture(shared_dir) -> None:  # type: ignore[no-untyped-def]
    from clothlayer.formats import read_mesh_sequence

    seq = read_mesh_sequence(shared_dir / "data" / "capture" / "crane_obj.zip")
    assert detect_units_and_axis(seq.vertices[:20])[:2] == ("m", "y")


def _skirt_on(person: np.ndarray, width: float = 1.6) -> np.ndarray:
    """A skirt band around the box person's hips (0.55-1.0 m), its hem ``width`` x the hips."""
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    z = np.linspace(1.0, 0.55, 8)
    grow = 1 + (width - 1) * (1.0 - z) / 0.45
    ring = np.stack([np.cos(t) * 0.23, np.sin(t) * 0.16, np.zeros_like(t)], 1)
    band = (ring[None] * np.stack([grow, grow, np.zeros_like(grow)], 1)[:, None]
            + np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)[:, None]).reshape(-1, 3)
    centre = person.mean(axis=1, keepdims=True) * [1, 1, 0]
    return band[None] + centre


@pytest.mark.parametrize("units", ["m", "cm", "mm"])
@pytest.mark.parametrize("up_axis", ["y", "z"])
@pytest.mark.parametrize("width", [1.0, 3.0])
def test_garment_units_and_axis_from_its_body(units: str, up_axis: str, width: float) -> None:
    from clothlayer.units import resolve_on_body

    body = _person()
    raw = _from_canonical(_skirt_on(body, width), units, up_axis)
    got = resolve_on_body(raw, body, units="auto", up_axis="auto")
    assert got[:2] == (units, up_axis), got[2]
    assert resolve_on_body(raw, body, units=units, up_axis=up_axis)[:2] == (units, up_axis)
    root = body.mean(axis=1)
    assert resolve_on_body(raw, None, root, units=units, up_axis=up_axis)[:2] == (units, up_axis)


@pytest.mark.parametrize(("data", "declared", "field"), [
    ("m", ("mm", "z"), "units"), ("m", ("cm", "z"), "units"), ("mm", ("m", "z"), "units"),
    ("cm", ("m", "z"), "units"), ("m", ("m", "y"), "up_axis"), ("cm", ("mm", "z"), "units"),
])
def test_garment_declared_wrong_is_refused(data: str, declared: tuple[str, str],
                                           field: str) -> None:
    from clothlayer.units import resolve_on_body

    body = _person()
    raw = _from_canonical(_skirt_on(body), data, "z")
    with pytest.raises(ValidationError) as info:
        resolve_on_body(raw, body, units=declared[0], up_axis=declared[1], source="skirt.zip")
    assert (info.value.field, info.value.file) == (field, "skirt.zip"), info.value
    assert info.value.frame is not None


def test_garment_elsewhere_fits_no_unit() -> None:
    from clothlayer.units import resolve_on_body

    body = _person()
    far = _skirt_on(body) + [5.0, 0.0, 0.0]
    with pytest.raises(ValidationError, match="no unit"):
        resolve_on_body(far, body)
