"""Validation of uploaded scans: features, stereo images and calibration.

Everything here raises ``Invalid`` with a message that says how to fix the input, before
anything is stored.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Literal

import cv2
import numpy as np
import PIL.Image

from roomrec_core.geometry import FloatArray
from roomrec_core.stereo import Camera, StereoView
from service.api.schemas import CameraIn, StereoViewIn
from service.settings import Settings
from service.store import Invalid


@dataclass(frozen=True)
class ScanLimits:
    max_points: int
    max_coordinate_m: float
    max_stereo_views: int = 36
    max_image_side_px: int = 4096
    max_image_pixels: int = 2_097_152
    max_stereo_pixels: int = 36 * 2 * 1280 * 960
    max_clock_skew_s: float = 86400.0


def scan_limits(settings: Settings) -> ScanLimits:
    """The limits of ``settings``."""
    return ScanLimits(
        max_points=settings.max_points,
        max_coordinate_m=settings.max_coordinate_m,
        max_stereo_views=settings.max_stereo_views,
        max_image_side_px=settings.max_image_side_px,
        max_image_pixels=settings.max_image_pixels,
        max_stereo_pixels=settings.max_stereo_pixels,
        max_clock_skew_s=settings.max_clock_skew_s,
    )


def check_taken_at(taken_at: datetime, *, now: datetime, limits: ScanLimits) -> datetime:
    """``taken_at`` if it lies within ``max_clock_skew_s`` of the daemon's clock ``now``:
    time decay and pruning run on these times, so a wrong robot clock is refused."""
    try:
        skew_s = (taken_at - now).total_seconds()
        taken_at.astimezone(UTC)
    except OverflowError:  # e.g. 9999-12-31T23:59:59-23:59 is past year 9999 in UTC
        skew_s = math.inf
    if abs(skew_s) > limits.max_clock_skew_s:
        raise Invalid(
            f"taken_at {taken_at.isoformat()} lies {_duration(skew_s)} "
            f"{'after' if skew_s > 0 else 'before'} the daemon's clock ({now.isoformat()}); at "
            f"most {_duration(limits.max_clock_skew_s)} is accepted: set the robot's clock "
            "(NTP), or leave taken_at out to use the daemon's"
        )
    return taken_at


def time_range(
    since: datetime | None, until: datetime | None
) -> tuple[datetime | None, datetime | None]:
    """A list's time filter ``since <= t < until`` in UTC; ``Invalid`` when a bound has no
    UTC time (past the year 9999) or the range is empty."""
    try:
        bounds = tuple(None if b is None else b.astimezone(UTC) for b in (since, until))
    except OverflowError:
        raise Invalid(
            "since and until must lie within the years 1 to 9999 in UTC; send RFC 3339 "
            "times such as 2026-01-05T08:00:00Z"
        ) from None
    lo, hi = bounds
    if lo is not None and hi is not None and hi <= lo:
        raise Invalid(
            f"until ({hi.isoformat()}) must be after since ({lo.isoformat()}): the range "
            "is since <= taken_at < until"
        )
    return lo, hi


def _duration(seconds: float) -> str:
    s = abs(seconds)
    if not math.isfinite(s):
        return "beyond the year 9999"
    return f"{s / 86400:.1f} days" if s >= 86400 else f"{s:.0f} s"


def check_point(name: str, x: float, y: float, *, limits: ScanLimits) -> None:
    """A coordinate pair within ``max_coordinate_m`` (as scan features are)."""
    bound = limits.max_coordinate_m
    if abs(x) > bound or abs(y) > bound:
        raise Invalid(
            f"{name} ({x:g}, {y:g}) lies beyond {bound:g} m; coordinates are metres and at "
            f"most {bound:g} m from the origin are accepted (ROOMREC_MAX_COORDINATE_M)"
        )


def check_odometry(x: float, y: float, *, limits: ScanLimits) -> None:
    """One step of odometry: at most ``max_coordinate_m`` along each axis (the heading is
    bounded by the schema, |theta| <= 2 pi)."""
    check_point("odometry (x, y)", x, y, limits=limits)


def parse_features(
    points: Sequence[Sequence[float]] | None,
    segments: Sequence[Sequence[float]] | None,
    *,
    limits: ScanLimits,
) -> tuple[Literal["points", "segments"], FloatArray]:
    """The scan's features as (N, 2) points or (N, 6) segments, validated."""
    if (points is None) == (segments is None):
        raise Invalid(
            "send exactly one of points ([[x, y], ...]) or segments "
            "([[x1, y1, z1, x2, y2, z2], ...])"
            + ("; both were given" if points is not None else "; neither was given")
        )
    kind: Literal["points", "segments"] = "points" if points is not None else "segments"
    rows = points if points is not None else segments
    assert rows is not None
    width = 2 if kind == "points" else 6
    if len(rows) > limits.max_points:
        raise Invalid(
            f"{kind} holds {len(rows)} entries, at most {limits.max_points} are accepted; "
            "reduce the scan (one point per 0.3 m cell is all recognition uses)"
        )
    for i, row in enumerate(rows):
        if len(row) != width:
            example = "[x, y]" if kind == "points" else "[x1, y1, z1, x2, y2, z2]"
            raise Invalid(
                f"{kind}[{i}] has {len(row)} numbers, each entry must be {example} "
                f"({width} numbers)"
            )
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, width)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise Invalid(
            f"{kind}[{int(np.argmax(bad))}] holds NaN or infinite values "
            f"({int(bad.sum())} entries do); drop those entries"
        )
    far = (np.abs(arr) > limits.max_coordinate_m).any(axis=1)
    if far.any():
        raise Invalid(
            f"{kind}[{int(np.argmax(far))}] lies beyond {limits.max_coordinate_m:g} m of the "
            f"robot ({int(far.sum())} entries do); coordinates are metres in the scan frame, "
            "drop features that far away"
        )
    return kind, arr


def parse_camera(camera: CameraIn, *, width_px: int, height_px: int) -> Camera:
    """The calibration, checked against the images' size."""
    if camera.fx <= 0 or camera.fy <= 0:
        raise Invalid(f"camera fx and fy must be positive pixels, got {camera.fx}, {camera.fy}")
    if not (0.01 <= camera.baseline_m <= 2.0):
        raise Invalid(
            f"camera.baseline_m must be between 0.01 and 2 m, got {camera.baseline_m}; "
            "it is the distance between the two cameras in metres"
        )
    if not (0.0 <= camera.cx < width_px and 0.0 <= camera.cy < height_px):
        raise Invalid(
            f"camera principal point ({camera.cx}, {camera.cy}) lies outside the "
            f"{width_px}x{height_px} images; cx, cy are pixels"
        )
    if not (0.0 < camera.height_m < 10.0):
        raise Invalid(f"camera.height_m must be between 0 and 10 m, got {camera.height_m}")
    return Camera(
        fx=camera.fx,
        fy=camera.fy,
        cx=camera.cx,
        cy=camera.cy,
        baseline_m=camera.baseline_m,
        height_m=camera.height_m,
    )


@dataclass(frozen=True)
class ImageHeader:
    """What an image part's header says: its size and format (nothing decoded)."""

    width: int
    height: int
    format: str

    @property
    def pixels(self) -> int:
        return self.width * self.height


def probe_image(name: str, data: bytes, *, limits: ScanLimits) -> ImageHeader:
    """Read an uploaded image's header (PIL reads nothing else) and check its size."""
    if not data:
        raise Invalid(f"image part {name!r} is empty; send a PNG or JPEG")
    try:
        with PIL.Image.open(io.BytesIO(data)) as probe:  # reads the header only
            header = ImageHeader(probe.size[0], probe.size[1], str(probe.format))
    except (PIL.UnidentifiedImageError, OSError, PIL.Image.DecompressionBombError) as exc:
        raise Invalid(f"image part {name!r} is not a PNG or JPEG image of a usable size") from exc
    if header.format not in ("PNG", "JPEG"):
        raise Invalid(f"image part {name!r} is {header.format}; send PNG or JPEG")
    w, h = header.width, header.height
    if h > limits.max_image_side_px or w > limits.max_image_side_px:
        raise Invalid(
            f"image part {name!r} is {w}x{h} pixels, at most {limits.max_image_side_px} pixels "
            "a side are accepted; downscale it (and the calibration with it)"
        )
    if header.pixels > limits.max_image_pixels:
        raise Invalid(
            f"image part {name!r} is {w}x{h} = {header.pixels} pixels, at most "
            f"{limits.max_image_pixels} are accepted (ROOMREC_MAX_IMAGE_PIXELS); downscale it "
            "(and the calibration with it)"
        )
    return header


def decode_image(name: str, data: bytes, header: ImageHeader) -> np.ndarray:
    """An uploaded PNG or JPEG, its header checked by :func:`probe_image`, as a uint8
    grayscale image (H, W)."""
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None or img.shape != (header.height, header.width):
        raise Invalid(f"image part {name!r} is a damaged {header.format} that cannot be decoded")
    return np.ascontiguousarray(img, dtype=np.uint8)


def probe_views(
    views: Sequence[StereoViewIn], parts: Mapping[str, bytes], *, limits: ScanLimits
) -> dict[str, ImageHeader]:
    """Every view's images, from their headers: named parts, each within the size limits,
    all of them together within the pixel budget. Nothing is decoded."""
    if len(views) > limits.max_stereo_views:
        raise Invalid(
            f"{len(views)} views sent, at most {limits.max_stereo_views} are accepted "
            "(one every 10 degrees)"
        )
    headers: dict[str, ImageHeader] = {}
    for i, view in enumerate(views):
        for side in (view.left, view.right):
            if side not in parts:
                raise Invalid(
                    f"views[{i}] names image part {side!r}, but no such part was uploaded; "
                    f"uploaded parts: {sorted(parts) or 'none'}"
                )
            if side not in headers:
                headers[side] = probe_image(side, parts[side], limits=limits)
    total = sum(h.pixels for h in headers.values())
    if total > limits.max_stereo_pixels:
        raise Invalid(
            f"the images hold {total} pixels together, at most {limits.max_stereo_pixels} are "
            "accepted in one stereo scan (ROOMREC_MAX_STEREO_PIXELS); send fewer views or "
            "smaller images"
        )
    return headers


def parse_stereo(
    views: Sequence[StereoViewIn],
    camera: CameraIn,
    parts: Mapping[str, bytes],
    *,
    limits: ScanLimits,
) -> tuple[list[StereoView], Camera]:
    """Check the views' image pairs from their headers, then decode them; check the
    calibration."""
    headers = probe_views(views, parts, limits=limits)
    out: list[StereoView] = []
    size: tuple[int, int] | None = None
    for i, view in enumerate(views):
        lh, rh = headers[view.left], headers[view.right]
        if (lh.width, lh.height) != (rh.width, rh.height):
            raise Invalid(
                f"views[{i}]: left image is {lh.width}x{lh.height} and right is "
                f"{rh.width}x{rh.height}; a rectified pair has one size"
            )
        if size is None:
            size = (lh.width, lh.height)
        elif size != (lh.width, lh.height):
            raise Invalid(
                f"views[{i}] is {lh.width}x{lh.height} but views[0] is "
                f"{size[0]}x{size[1]}; one camera takes every view"
            )
    assert size is not None
    checked = parse_camera(camera, width_px=size[0], height_px=size[1])
    for view in views:
        left = decode_image(view.left, parts[view.left], headers[view.left])
        right = decode_image(view.right, parts[view.right], headers[view.right])
        out.append(StereoView(heading_rad=math.radians(view.heading_deg), left=left, right=right))
    return out, checked
