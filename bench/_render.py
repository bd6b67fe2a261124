"""A small orthographic z-buffer rasteriser for the report figures (no GPU, no OpenGL).

Meshes are drawn with per-vertex colours (interpolated over each triangle) and shaded by the
facing of the triangle's normal; the error colours are :func:`clothlayer.metrics.error_colors`
(blue 0 mm -> red >= 50 mm), the colour map of the paper's figures. Everything is vectorised:
every triangle's bounding-box pixels are enumerated at once (ragged, by ``np.repeat``), tested
by barycentric coordinates, and the nearest sample wins each pixel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from clothlayer.capture_surface import triangle_pixels
from clothlayer.metrics import ERROR_COLOR_MAX_MM, error_colors
from clothlayer.typed import FloatArray, IntArray

#: Colour of uncoloured meshes (the body).
GREY = (0.78, 0.78, 0.78)
#: Viewing directions (towards the camera) of the named views; Anny faces -Y, Z is up.
VIEWS: dict[str, FloatArray] = {"front": np.array([0.0, -1.0, 0.0]),
                                "side": np.array([1.0, 0.0, 0.0])}


@dataclass(frozen=True)
class DrawMesh:
    """One mesh to draw: vertices (n, 3) metres, faces (F, 3), colours (n, 3) in [0, 1]."""

    vertices: FloatArray
    faces: IntArray
    colours: FloatArray


def grey_mesh(vertices: FloatArray, faces: IntArray) -> DrawMesh:
    """A mesh drawn in :data:`GREY`."""
    return DrawMesh(vertices, faces, np.broadcast_to(np.asarray(GREY), (len(vertices), 3)))


def error_mesh(vertices: FloatArray, faces: IntArray, errors_mm: FloatArray) -> DrawMesh:
    """A mesh coloured by per-vertex error, blue 0 mm -> red >= 50 mm."""
    return DrawMesh(vertices, faces, error_colors(errors_mm))


def rasterise(meshes: Sequence[DrawMesh], view: str, centre: FloatArray, half_extent: float,
              size_px: int = 360) -> FloatArray:
    """Draw meshes into a square RGB image, ``(size_px, size_px, 3)`` floats in [0, 1].

    Parameters
    ----------
    meshes : sequence of DrawMesh
    view : {"front", "side"}
    centre : (3,) float
        World point at the image centre.
    half_extent : float
        Half the image side, metres.
    size_px : int
    """
    towards = VIEWS[view]
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, towards)
    verts = np.concatenate([m.vertices for m in meshes])
    cols = np.concatenate([m.colours for m in meshes])
    starts = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    faces = np.concatenate([m.faces + s for m, s in zip(meshes, starts, strict=True)])
    rel = verts - centre
    scale = size_px / (2 * half_extent)
    px = rel @ right * scale + size_px / 2
    py = size_px / 2 - rel @ up * scale
    depth = rel @ towards  # larger = nearer the camera
    tri = verts[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    shade = 0.3 + 0.7 * np.abs(normal @ towards)

    face, cx, cy, bary = triangle_pixels(px[faces], py[faces], size_px, size_px, 1e-9)
    corners = faces[face]
    z = (bary * depth[corners]).sum(1)
    colour = np.einsum("sk,skc->sc", bary, cols[corners]) * shade[face, None]
    # nearest wins: sort far to near, later writes overwrite earlier ones
    order = np.argsort(z, kind="stable")
    image = np.ones((size_px, size_px, 3))
    image[cy[order], cx[order]] = colour[order]
    return image


def colour_bar(width: int, height: int = 14) -> FloatArray:
    """The error ramp from 0 mm (left) to :data:`ERROR_COLOR_MAX_MM` (right), RGB floats."""
    ramp = error_colors(np.linspace(0.0, ERROR_COLOR_MAX_MM, width))
    return np.broadcast_to(ramp[None], (height, width, 3)).copy()


def save_panel(path: Path, tiles: Sequence[FloatArray], labels: Sequence[str],
               title: str) -> None:
    """Tiles side by side with a label each, a title above and the colour bar below (PNG)."""
    size = tiles[0].shape[0]
    gap, top, bottom = 6, 34, 40
    width = len(tiles) * size + (len(tiles) - 1) * gap
    canvas = np.ones((top + size + bottom, width, 3))
    for i, tile in enumerate(tiles):
        canvas[top:top + size, i * (size + gap):i * (size + gap) + size] = tile
    bar_w = min(width, 300)
    canvas[top + size + 8:top + size + 22, :bar_w] = colour_bar(bar_w)
    img = Image.fromarray((np.clip(canvas, 0, 1) * 255).astype(np.uint8))
    draw = ImageDraw.Draw(img)
    draw.text((4, 2), title, fill=(0, 0, 0))
    for i, label in enumerate(labels):
        draw.text((i * (size + gap) + 4, 18), label, fill=(0, 0, 0))
    draw.text((2, top + size + 24), "0 mm", fill=(0, 0, 0))
    draw.text((bar_w - 56, top + size + 24), f">= {ERROR_COLOR_MAX_MM:.0f} mm", fill=(0, 0, 0))
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
