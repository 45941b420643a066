"""SVG pieces shared by every drawing: the frame (metres, y up, to SVG units, y down), number
formatting, cells as paths, text, scale bars and legends.

Every drawing computes its coordinates here and writes presentation attributes only (no
``style`` attribute, no script): the pages' Content-Security-Policy forbids inline styles.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2

MATCHED = "#1a9850"  # green
UNMATCHED = "#d73027"  # red
ROBOT = "#2166ac"  # blue
AXIS_X = "#d73027"
AXIS_Y = "#1a9850"
INK = "#333333"


def num(value: float) -> str:
    """A coordinate in SVG units: at most one decimal (a tenth of a pixel)."""
    text = f"{value:.1f}"
    return text[:-2] if text.endswith(".0") else text


@dataclass(frozen=True)
class Frame:
    """The drawn part of the plane: ``x0, y0`` (lower left) and ``width_m, height_m``,
    metres, drawn at ``px_per_m`` SVG units per metre with y up."""

    x0: float
    y0: float
    width_m: float
    height_m: float
    px_per_m: float

    @staticmethod
    def around(points_xy: FloatArray, *, margin_m: float, px_per_m: float) -> Frame:
        """The box round ``points_xy`` (at least 1 m a side), ``margin_m`` beyond them."""
        if len(points_xy) == 0:
            return Frame(-1.0, -1.0, 2.0, 2.0, px_per_m)
        lo = points_xy.min(axis=0) - margin_m
        hi = points_xy.max(axis=0) + margin_m
        size = np.maximum(hi - lo, 1.0)
        return Frame(float(lo[0]), float(lo[1]), float(size[0]), float(size[1]), px_per_m)

    def with_legend(self, entries: int) -> Frame:
        """The frame grown upwards to hold a legend of ``entries`` lines above the drawing
        (:func:`legend` draws there), so that the legend hides nothing."""
        extra_px = self.font_px() * (0.6 + 1.3 * entries)
        return Frame(
            self.x0, self.y0, self.width_m, self.height_m + extra_px / self.px_per_m, self.px_per_m
        )

    @property
    def width(self) -> float:
        return self.width_m * self.px_per_m

    @property
    def height(self) -> float:
        return self.height_m * self.px_per_m

    def u(self, x: float | np.ndarray) -> float | np.ndarray:
        """SVG x of plane x."""
        return (x - self.x0) * self.px_per_m

    def v(self, y: float | np.ndarray) -> float | np.ndarray:
        """SVG y of plane y (down)."""
        return (self.y0 + self.height_m - y) * self.px_per_m

    def uv(self, x: float, y: float) -> str:
        return f"{num(float(self.u(x)))} {num(float(self.v(y)))}"

    def font_px(self) -> float:
        """A text size that reads at the picture's own scale, SVG units."""
        return max(12.0, 0.018 * max(self.width, self.height))

    def open(
        self, title: str, *, css_class: str = "", display_px_per_m: float | None = None
    ) -> str:
        """The ``<svg>`` start tag and title; shown at ``display_px_per_m`` pixels per metre
        (the drawing's own scale by default)."""
        cls = f" class={quoteattr(css_class)}" if css_class else ""
        shown = (display_px_per_m or self.px_per_m) / self.px_per_m
        return (
            f'<svg xmlns="http://www.w3.org/2000/svg"{cls} width="{self.width * shown:.0f}" '
            f'height="{self.height * shown:.0f}" viewBox="0 0 {self.width:.1f} {self.height:.1f}" '
            f'font-family="sans-serif"><title>{escape(title)}</title>'
        )


def cells_path(frame: Frame, points_xy: FloatArray, side_m: float) -> str:
    """The ``d`` of one path holding a square of ``side_m`` centred on each point, in whole
    SVG units (a centimetre at 100 units per metre: fast to write for 100,000s of cells)."""
    if len(points_xy) == 0:
        return ""
    side = max(1, round(side_m * frame.px_per_m))
    left = np.rint(frame.u(points_xy[:, 0] - side_m / 2)).astype(np.int64).tolist()
    top = np.rint(frame.v(points_xy[:, 1] + side_m / 2)).astype(np.int64).tolist()
    step = f"h{side}v{side}h-{side}z"
    return "".join([f"M{a} {b}{step}" for a, b in zip(left, top, strict=True)])


def attributes(**attrs: str) -> str:
    """Presentation attributes as text (``text_anchor="middle"`` -> ``text-anchor="middle"``,
    ``class_`` -> ``class``), to pass to :func:`text` once for many labels."""
    return "".join(f" {k.rstrip('_').replace('_', '-')}={quoteattr(v)}" for k, v in attrs.items())


def text(
    frame: Frame, x: float, y: float, label: str, *, size: float, extra: str = "", **attrs: str
) -> str:
    """A label at plane point ``(x, y)``, with a white halo so that it reads over cells;
    ``extra`` is :func:`attributes` text, ``attrs`` more of them."""
    if attrs:
        extra += attributes(**attrs)
    return (
        f'<text x="{num(float(frame.u(x)))}" y="{num(float(frame.v(y)))}" '
        f'font-size="{num(size)}" paint-order="stroke" stroke="white" '
        f'stroke-width="{num(size / 5)}"{extra}>{escape(label)}</text>'
    )


def nice_length_m(span_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) of about a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1e-3)
    power = 10.0 ** math.floor(math.log10(target))
    return next(k * power for k in (5.0, 2.0, 1.0) if k * power <= target)


def scale_bar(frame: Frame) -> str:
    """A bar of a round length in metres at the lower left, labelled."""
    length_m = nice_length_m(frame.width_m)
    size = frame.font_px()
    u0, v0 = size * 0.8, frame.height - size * 0.8
    u1 = u0 + length_m * frame.px_per_m
    tick = size * 0.4
    label = f"{length_m:g} m"
    return (
        f'<g class="scale" stroke="{INK}" stroke-width="{num(size / 8)}">'
        f'<path fill="none" d="M{num(u0)} {num(v0 - tick)}V{num(v0)}H{num(u1)}V{num(v0 - tick)}"/>'
        f'<text x="{num((u0 + u1) / 2)}" y="{num(v0 - tick * 1.3)}" font-size="{num(size)}" '
        f'text-anchor="middle" stroke="none" fill="{INK}">{escape(label)}</text></g>'
    )


def axes(frame: Frame, at: Pose2 | None = None, *, length_m: float = 1.0) -> str:
    """The frame's origin and axes: x red, y green, ``length_m`` long, at pose ``at`` (the
    frame's own origin by default)."""
    width = num(frame.font_px() / 6)
    ends = (at or Pose2()).apply([[0.0, 0.0], [length_m, 0.0], [0.0, length_m]])
    o, ex, ey = (frame.uv(float(p[0]), float(p[1])) for p in ends)
    return (
        f'<g class="axes" stroke-width="{width}" fill="none">'
        f'<path stroke="{AXIS_X}" d="M{o}L{ex}"/><path stroke="{AXIS_Y}" d="M{o}L{ey}"/>'
        f'<circle cx="{o.split()[0]}" cy="{o.split()[1]}" r="{num(frame.font_px() / 4)}" '
        f'stroke="{INK}"/></g>'
    )


def robot(frame: Frame, pose: Pose2, *, size_m: float, colour: str = ROBOT, label: str = "") -> str:
    """A robot as a triangle pointing along its heading (x forward)."""
    tri = pose.apply([[size_m, 0.0], [-size_m * 0.6, size_m * 0.5], [-size_m * 0.6, -size_m * 0.5]])
    d = "M" + "L".join(frame.uv(float(p[0]), float(p[1])) for p in tri) + "Z"
    title = f"<title>{escape(label)}</title>" if label else ""
    return (
        f'<path class="robot" d="{d}" fill="{colour}" stroke="white" stroke-width="1">'
        f"{title}</path>"
    )


def legend(frame: Frame, entries: Sequence[tuple[str, str]]) -> str:
    """Swatches and labels at the upper left: ``(colour, label)`` each."""
    size = frame.font_px()
    rows = []
    for k, (colour, label) in enumerate(entries):
        v = size * (1.0 + 1.3 * k)
        rows.append(
            f'<rect x="{num(size * 0.6)}" y="{num(v - size * 0.8)}" width="{num(size * 0.8)}" '
            f'height="{num(size * 0.8)}" fill="{colour}" stroke="{INK}" stroke-width="0.5"/>'
            f'<text x="{num(size * 1.7)}" y="{num(v)}" font-size="{num(size)}" fill="{INK}">'
            f"{escape(label)}</text>"
        )
    width = size * (2.2 + 0.55 * max((len(label) for _, label in entries), default=0))
    height = size * (0.5 + 1.3 * len(entries))
    back = (
        f'<rect x="{num(size * 0.3)}" y="0" width="{num(width)}" height="{num(height)}" '
        'fill="white" fill-opacity="0.85"/>'
    )
    return '<g class="legend">' + back + "".join(rows) + "</g>"


def join(parts: Iterable[str]) -> str:
    return "\n".join(p for p in parts if p)
