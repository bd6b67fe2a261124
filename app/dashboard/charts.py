"""Small server-side SVG charts and formatters for the dashboard's templates (no JS library)."""

from __future__ import annotations

from typing import Any


def duration(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m {s % 60:02d}s"
    if s < 86400:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    return f"{s // 86400}d {s % 86400 // 3600}h"


def error_curve(curve: dict[str, Any] | None, width: int = 360, height: int = 200
                ) -> dict[str, Any] | None:
    """The mean vertex error against the number of PCA components (the paper's Fig. 3) as SVG
    geometry: a polyline, its points, and axis ticks."""
    if not curve or not curve.get("k"):
        return None
    ks = [float(k) for k in curve["k"]]
    es = [float(e) for e in curve["mean_error_mm"]]
    left, right, top, bottom = 44, 10, 10, 30
    k0, k1 = min(ks), max(ks)
    e1 = max(max(es), 1e-9) * 1.05
    sx = (width - left - right) / max(k1 - k0, 1.0)
    sy = (height - top - bottom) / e1

    def x(k: float) -> float:
        return left + (k - k0) * sx

    def y(e: float) -> float:
        return height - bottom - e * sy

    points = [(round(x(k), 1), round(y(e), 1), int(k), round(e, 2)) for k, e in zip(ks, es,
                                                                                  strict=True)]
    yticks = [(round(y(e1 * i / 4), 1), f"{e1 * i / 4:.1f}") for i in range(5)]
    step = max(1, len(ks) // 6)
    xticks = [(round(x(k), 1), int(k)) for k in ks[::step]]
    return {"width": width, "height": height, "left": left, "bottom": height - bottom,
            "right": width - right, "top": top,
            "polyline": " ".join(f"{px},{py}" for px, py, _, _ in points),
            "points": points, "yticks": yticks, "xticks": xticks}


def fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {fmt(v)}" for k, v in value.items())
    return str(value)
