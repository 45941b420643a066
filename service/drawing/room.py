"""A room model as the memo draws it (Figures 10-12): one square per model point, darker =
heavier, with the room frame's origin and axes, a scale bar in metres, a legend of the
weights and the annotations (doors and the like) as symbols; as SVG, or as PNG from the same
geometry."""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from xml.sax.saxutils import escape

import numpy as np
from PIL import Image, ImageDraw

from roomrec_core.geometry import FloatArray
from service.drawing import svg
from service.drawing.svg import Frame, num

MARGIN_M = 0.5
PX_PER_M = 100.0
LIGHTEST_GREY = 220
MARK_INK = svg.attributes(fill="#8c510a")


class PictureTooLarge(ValueError):
    """The raster would hold more pixels than allowed; the message names a scale that fits."""


@dataclass(frozen=True)
class Mark:
    """An annotation to draw: ``kind`` (``door`` has its own symbol), a label, where (room
    frame, metres)."""

    kind: str
    label: str
    x: float
    y: float


@dataclass(frozen=True, eq=False)
class RoomPicture:
    """What is drawn of one room, in its own frame: the model's points and their current
    weights, the grid's cell size, the annotations."""

    room_id: int
    title: str
    points_xy: FloatArray
    weights: FloatArray
    cell_size_m: float
    marks: tuple[Mark, ...] = ()
    extra_xy: FloatArray = field(default_factory=lambda: np.empty((0, 2)))

    def frame(self, px_per_m: float = PX_PER_M) -> Frame:
        """The drawn box: the points, the origin, the marks and ``extra_xy`` (an overlay's
        points), with a margin."""
        marks = np.array([[m.x, m.y] for m in self.marks]).reshape(-1, 2)
        every = np.vstack([self.points_xy, marks, self.extra_xy.reshape(-1, 2)])
        if len(self.points_xy):
            every = np.vstack([every, [[0.0, 0.0]]])
        return Frame.around(every, margin_m=MARGIN_M + self.cell_size_m / 2, px_per_m=px_per_m)


def greys(weights: FloatArray) -> np.ndarray:
    """Grey level 0 (black, the heaviest) .. 220 (light, the lightest) per point."""
    if len(weights) == 0:
        return np.empty(0, dtype=np.int64)
    top = float(weights.max()) if float(weights.max()) > 0 else 1.0
    share = np.clip(weights / top, 0.0, 1.0)
    return np.round(LIGHTEST_GREY * (1.0 - share)).astype(np.int64)


def weight_legend(weights: FloatArray, frame: Frame) -> str:
    """Swatches of three grey levels with the weight each stands for."""
    if len(weights) == 0:
        return ""
    top = float(weights.max())
    entries = []
    for share in (1.0, 0.5, 0.1):
        g = round(LIGHTEST_GREY * (1.0 - share))
        entries.append((f"#{g:02x}{g:02x}{g:02x}", f"weight {share * top:.3g}"))
    return svg.legend(frame, entries)


def mark_symbol(frame: Frame, mark: Mark) -> str:
    """A door as a brown door leaf and swing; anything else as a ringed dot; with its label."""
    size = frame.font_px()
    u, v = float(frame.u(mark.x)), float(frame.v(mark.y))
    label = mark.label or mark.kind
    if mark.kind.lower() == "door":
        r = size * 1.2
        shape = (
            f'<path d="M{num(u)} {num(v)}h{num(r)}M{num(u)} {num(v)}v{num(-r)}'
            f'A{num(r)} {num(r)} 0 0 1 {num(u + r)} {num(v)}" fill="none" stroke="#8c510a" '
            f'stroke-width="{num(size / 6)}"/>'
        )
    else:
        shape = (
            f'<circle cx="{num(u)}" cy="{num(v)}" r="{num(size / 2)}" fill="#fdb863" '
            f'stroke="#8c510a" stroke-width="{num(size / 8)}"/>'
        )
    return (
        f'<g class="mark"><title>{escape(mark.kind)}: {escape(label)}</title>{shape}'
        + svg.text(frame, mark.x, mark.y, f" {label}", size=size * 0.9, extra=MARK_INK)
        + "</g>"
    )


def room_svg(picture: RoomPicture, *, px_per_m: float = PX_PER_M) -> str:
    """The model as SVG: a ``<rect>`` per point (direct children of the root, grey by
    weight), origin and axes, scale bar, weight legend and annotations."""
    frame = picture.frame(px_per_m)
    frame = frame.with_legend(3) if len(picture.weights) else frame
    return svg.join(
        [
            frame.open(picture.title, css_class="room-model"),
            f'<rect width="{frame.width:.1f}" height="{frame.height:.1f}" fill="white"/>',
            svg.axes(frame),
            *_cell_rects(frame, picture),
            *(mark_symbol(frame, m) for m in picture.marks),
            svg.scale_bar(frame),
            weight_legend(picture.weights, frame),
            "</svg>",
        ]
    )


def _cell_rects(frame: Frame, picture: RoomPicture) -> list[str]:
    side = num(picture.cell_size_m * frame.px_per_m)
    half = picture.cell_size_m / 2
    return [
        f'<rect x="{num(float(frame.u(x - half)))}" y="{num(float(frame.v(y + half)))}" '
        f'width="{side}" height="{side}" fill="rgb({g},{g},{g})"/>'
        for (x, y), g in zip(
            picture.points_xy.tolist(), greys(picture.weights).tolist(), strict=True
        )
    ]


def room_png(picture: RoomPicture, *, px_per_m: float, max_pixels: int | None = None) -> bytes:
    """The model as a greyscale PNG from the same frame and cells as :func:`room_svg`: the
    axes beneath the cells, a scale bar at the lower left.

    Raises
    ------
    PictureTooLarge
        Nothing drawn: the picture would hold more than ``max_pixels`` pixels.
    """
    frame = picture.frame(px_per_m)
    width, height = max(int(frame.width), 1), max(int(frame.height), 1)
    if max_pixels is not None and width * height > max_pixels:
        fits = int(math.sqrt(max_pixels / (frame.width_m * frame.height_m)) * 100) / 100
        raise PictureTooLarge(
            f"the picture of this {frame.width_m:.0f} x {frame.height_m:.0f} m room at "
            f"px_per_m={px_per_m:g} would be {width}x{height} pixels, at most {max_pixels} are "
            f"drawn (ROOMREC_MAX_RENDER_PIXELS); ask for px_per_m={fits:g} or less, or the SVG"
        )
    img = Image.new("L", (width, height), 255)
    draw = ImageDraw.Draw(img)
    _png_axes(draw, frame)
    half = picture.cell_size_m / 2
    side = picture.cell_size_m * px_per_m
    for (x, y), g in zip(picture.points_xy.tolist(), greys(picture.weights).tolist(), strict=True):
        left, top = float(frame.u(x - half)), float(frame.v(y + half))
        draw.rectangle([left, top, left + side, top + side], fill=int(g))
    _png_scale_bar(draw, frame)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def _png_axes(draw: ImageDraw.ImageDraw, frame: Frame) -> None:
    o = (float(frame.u(0.0)), float(frame.v(0.0)))
    width = max(1, round(frame.px_per_m / 40))
    draw.line([o, (float(frame.u(1.0)), o[1])], fill=120, width=width)
    draw.line([o, (o[0], float(frame.v(1.0)))], fill=170, width=width)


def _png_scale_bar(draw: ImageDraw.ImageDraw, frame: Frame) -> None:
    length_m = svg.nice_length_m(frame.width_m)
    pad = max(4.0, frame.px_per_m * 0.1)
    u0, v0 = pad, frame.height - pad
    u1 = u0 + length_m * frame.px_per_m
    draw.line([(u0, v0 - pad / 2), (u0, v0), (u1, v0), (u1, v0 - pad / 2)], fill=0, width=1)
    if frame.height >= 80 and frame.width >= 80:  # a label only where it leaves room
        draw.text((u0, v0 - pad / 2 - 12), f"{length_m:g} m", fill=0)


def marks_of(annotations: Sequence[tuple[str, str, float, float]]) -> tuple[Mark, ...]:
    """Marks from ``(kind, label, x, y)`` tuples."""
    return tuple(Mark(k, label, x, y) for k, label, x, y in annotations)
