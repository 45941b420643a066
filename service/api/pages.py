"""The dashboard's HTML: Jinja2 templates shipped in the package (``templates/``), rendered
with autoescape, answered with a strict Content-Security-Policy: scripts, styles and pictures
from this daemon only (``/static/...``), nothing inline, forms sent back here only."""

from __future__ import annotations

import functools
import math
from datetime import datetime
from typing import Any

from fastapi.responses import HTMLResponse
from jinja2 import Environment, PackageLoader, StrictUndefined

from roomrec_core.geometry import Pose2

PAGE_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)


def ago(seconds: float | None) -> str:
    """``42 s``, ``5 min``, ``3.2 h``, ``2.0 d`` (``-`` for none)."""
    if seconds is None:
        return "-"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} d"


def pose(p: Pose2 | None) -> str:
    """``1.23 m, -0.50 m, 12.3°`` (``-`` for none)."""
    if p is None:
        return "-"
    return f"{p.x:.2f} m, {p.y:.2f} m, {math.degrees(p.theta):.1f}°"


def share(fraction: float | None) -> str:
    """``83.4 %`` (``-`` for none)."""
    return "-" if fraction is None else f"{100 * fraction:.1f} %"


def m2(variance: float | None) -> str:
    """A variance, ``0.00123 m²`` (``-`` for none or an infinite one: too few points)."""
    if variance is None or not math.isfinite(variance):
        return "-"
    return f"{variance:.5f} m²"


def ms(milliseconds: float | None) -> str:
    return "-" if milliseconds is None else f"{milliseconds:.0f} ms"


def when(at: datetime | None) -> str:
    return "-" if at is None else at.strftime("%Y-%m-%d %H:%M:%S")


def size(n_bytes: int) -> str:
    """``512 B``, ``3.4 MiB``, ``1.2 GiB``."""
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB"):
        if value < 1024:
            return f"{value:.0f} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GiB"


@functools.cache
def environment() -> Environment:
    """The templates' environment (built on first use, then shared: it holds no state)."""
    env = Environment(
        loader=PackageLoader("service.api", "templates"),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters.update(ago=ago, when=when, size=size, pose=pose, share=share, m2=m2, ms=ms)
    return env


def page(template: str, status_code: int = 200, **context: Any) -> HTMLResponse:
    """Render ``template`` with ``context`` into an HTML answer with :data:`PAGE_CSP`."""
    html = environment().get_template(template).render(**context)
    return HTMLResponse(
        html, status_code=status_code, headers={"Content-Security-Policy": PAGE_CSP}
    )
