"""A room's model over time: its point count and its total weight at each version, as two
step lines on one time axis (points on the left scale, weight on the right)."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime
from xml.sax.saxutils import escape

from service.drawing.svg import INK, num

WIDTH, HEIGHT, PAD = 640.0, 220.0, 48.0
POINTS = "#333333"
WEIGHT = "#e08214"


def _steps(ts: Sequence[float], vs: Sequence[float], t0: float, t1: float, top: float) -> str:
    """A step line's ``d``: each value holds until the next version."""
    span_t = max(t1 - t0, 1e-9)

    def u(t: float) -> float:
        return PAD + (WIDTH - 2 * PAD) * (t - t0) / span_t

    def v(value: float) -> float:
        return HEIGHT - PAD - (HEIGHT - 2 * PAD) * (value / top if top > 0 else 0.0)

    d = f"M{num(u(ts[0]))} {num(v(vs[0]))}"
    for t, value in zip(ts[1:], vs[1:], strict=True):
        d += f"H{num(u(t))}V{num(v(value))}"
    return d + f"H{num(u(t1))}"


def _label(u: float, v: float, text: str, *, anchor: str = "start", fill: str = INK) -> str:
    return (
        f'<text x="{num(u)}" y="{num(v)}" font-size="12" text-anchor="{anchor}" '
        f'fill="{fill}">{escape(text)}</text>'
    )


def history_svg(versions: Sequence[tuple[float, int, float]]) -> str:
    """The chart of ``(time s since the epoch, points, total weight)`` per version, oldest
    first; a note instead of lines when there is no version."""
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" class="history" width="{WIDTH:.0f}" '
        f'height="{HEIGHT:.0f}" viewBox="0 0 {WIDTH:.0f} {HEIGHT:.0f}" font-family="sans-serif">'
        "<title>the model over time</title>"
    )
    if not versions:
        return head + _label(PAD, HEIGHT / 2, "no version recorded") + "</svg>"
    ts = [t for t, _, _ in versions]
    points = [float(n) for _, n, _ in versions]
    weights = [w for _, _, w in versions]
    t0, t1 = ts[0], max(ts[-1], ts[0] + 1.0)
    top_n, top_w = max(points) * 1.1 or 1.0, max(weights) * 1.1 or 1.0

    def when(t: float) -> str:
        return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%d %H:%M:%S")

    bottom = HEIGHT - PAD
    return "".join(
        [
            head,
            f'<path d="M{PAD} {PAD / 2}V{bottom}H{WIDTH - PAD}V{PAD / 2}" fill="none" '
            f'stroke="{INK}" stroke-width="1"/>',
            f'<path class="points" d="{_steps(ts, points, t0, t1, top_n)}" fill="none" '
            f'stroke="{POINTS}" stroke-width="2"/>',
            f'<path class="weight" d="{_steps(ts, weights, t0, t1, top_w)}" fill="none" '
            f'stroke="{WEIGHT}" stroke-width="2"/>',
            _label(PAD - 4, PAD, f"{top_n:.0f}", anchor="end"),
            _label(PAD - 4, bottom, "0", anchor="end"),
            _label(WIDTH - PAD + 4, PAD, f"{top_w:.3g}", fill=WEIGHT),
            _label(PAD, bottom + 16, when(t0)),
            _label(WIDTH - PAD, bottom + 16, when(t1), anchor="end"),
            _label(PAD, 14, f"points ({len(versions)} versions)"),
            _label(WIDTH - PAD, 14, "total weight", anchor="end", fill=WEIGHT),
            "</svg>",
        ]
    )
