"""Pictures of a weighted room model, darker = heavier (as in the memo's figures)."""

from __future__ import annotations

import io
import math
from xml.sax.saxutils import escape

import numpy as np
from PIL import Image, ImageDraw

from roomrec_core.geometry import FloatArray
from service.store import Invalid

MARGIN_M = 0.5


def _frame(points_xy: FloatArray, cell_size_m: float) -> tuple[float, float, float, float]:
    """Bounds (x0, y0, width, height) of the drawing, metres, room frame."""
    if len(points_xy) == 0:
        return -1.0, -1.0, 2.0, 2.0
    lo = points_xy.min(axis=0) - MARGIN_M - cell_size_m / 2
    hi = points_xy.max(axis=0) + MARGIN_M + cell_size_m / 2
    size = np.maximum(hi - lo, 1.0)
    return float(lo[0]), float(lo[1]), float(size[0]), float(size[1])


def _greys(weights: FloatArray) -> np.ndarray:
    """Grey level 0 (black, heaviest) .. 220 (light, lightest) per point."""
    if len(weights) == 0:
        return np.empty(0, dtype=np.int64)
    top = float(weights.max()) if float(weights.max()) > 0 else 1.0
    share = np.clip(weights / top, 0.0, 1.0)
    return np.round(220.0 * (1.0 - share)).astype(np.int64)


def room_svg(
    points_xy: FloatArray, weights: FloatArray, *, cell_size_m: float, title: str = ""
) -> str:
    """An SVG of the model: one square per point, y up, 100 px per metre."""
    x0, y0, w, h = _frame(points_xy, cell_size_m)
    scale = 100.0
    half = cell_size_m / 2
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w * scale:.0f}" '
        f'height="{h * scale:.0f}" viewBox="0 0 {w * scale:.1f} {h * scale:.1f}">',
        f"<title>{escape(title)}</title>",
        f'<rect width="{w * scale:.1f}" height="{h * scale:.1f}" fill="white"/>',
        f'<circle cx="{(0 - x0) * scale:.1f}" cy="{(y0 + h - 0) * scale:.1f}" r="4" '
        'fill="none" stroke="red"/>',
    ]
    for (x, y), g in zip(points_xy, _greys(weights), strict=True):
        px = (x - half - x0) * scale
        py = (y0 + h - (y + half)) * scale
        out.append(
            f'<rect x="{px:.1f}" y="{py:.1f}" width="{cell_size_m * scale:.1f}" '
            f'height="{cell_size_m * scale:.1f}" fill="rgb({g},{g},{g})"/>'
        )
    out.append("</svg>")
    return "\n".join(out)


def room_png(
    points_xy: FloatArray,
    weights: FloatArray,
    *,
    cell_size_m: float,
    px_per_m: float = 40.0,
    max_pixels: int | None = None,
) -> bytes:
    """A PNG of the model: one square per point, y up, ``px_per_m`` pixels per metre.

    ``Invalid`` (nothing drawn) when the picture would hold more than ``max_pixels``.
    """
    x0, y0, w, h = _frame(points_xy, cell_size_m)
    width, height = max(int(w * px_per_m), 1), max(int(h * px_per_m), 1)
    if max_pixels is not None and width * height > max_pixels:
        fits = int(math.sqrt(max_pixels / (w * h)) * 100) / 100
        raise Invalid(
            f"the picture of this {w:.0f} x {h:.0f} m room at px_per_m={px_per_m:g} would be "
            f"{width}x{height} pixels, at most {max_pixels} are drawn "
            f"(ROOMREC_MAX_RENDER_PIXELS); ask for px_per_m={fits:g} or less, or the SVG"
        )
    img = Image.new("L", (width, height), 255)
    draw = ImageDraw.Draw(img)
    half = cell_size_m / 2
    for (x, y), g in zip(points_xy, _greys(weights), strict=True):
        left = (x - half - x0) * px_per_m
        top = (y0 + h - (y + half)) * px_per_m
        side = cell_size_m * px_per_m
        draw.rectangle([left, top, left + side, top + side], fill=int(g))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
