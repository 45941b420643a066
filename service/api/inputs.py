"""Validation of uploaded scans: features, stereo images and calibration.

Everything here raises ``Invalid`` with a message that says how to fix the input, before
anything is stored.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import PIL.Image

from roomrec_core.geometry import FloatArray
from roomrec_core.stereo import Camera, StereoView
from service.api.schemas import CameraIn, StereoViewIn
from service.store import Invalid


@dataclass(frozen=True)
class ScanLimits:
    max_points: int
    max_coordinate_m: float
    max_stereo_views: int = 36
    max_image_side_px: int = 4096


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


def decode_image(name: str, data: bytes, *, max_side_px: int) -> np.ndarray:
    """An uploaded PNG or JPEG as a uint8 grayscale image (H, W)."""
    if not data:
        raise Invalid(f"image part {name!r} is empty; send a PNG or JPEG")
    try:
        with PIL.Image.open(io.BytesIO(data)) as probe:  # reads the header only
            w, h = probe.size
            fmt = probe.format
    except (PIL.UnidentifiedImageError, OSError) as exc:
        raise Invalid(f"image part {name!r} is not a PNG or JPEG image") from exc
    if fmt not in ("PNG", "JPEG"):
        raise Invalid(f"image part {name!r} is {fmt}; send PNG or JPEG")
    if h > max_side_px or w > max_side_px:
        raise Invalid(
            f"image part {name!r} is {w}x{h} pixels, at most {max_side_px} pixels a side are "
            "accepted; downscale it (and the calibration with it)"
        )
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise Invalid(f"image part {name!r} is a damaged {fmt} that cannot be decoded")
    return np.ascontiguousarray(img, dtype=np.uint8)


def parse_stereo(
    views: Sequence[StereoViewIn],
    camera: CameraIn,
    parts: Mapping[str, bytes],
    *,
    limits: ScanLimits,
) -> tuple[list[StereoView], Camera]:
    """Decode and check the views' image pairs and the calibration."""
    if len(views) > limits.max_stereo_views:
        raise Invalid(
            f"{len(views)} views sent, at most {limits.max_stereo_views} are accepted "
            "(one every 10 degrees)"
        )
    out: list[StereoView] = []
    size: tuple[int, int] | None = None
    for i, view in enumerate(views):
        for side in (view.left, view.right):
            if side not in parts:
                raise Invalid(
                    f"views[{i}] names image part {side!r}, but no such part was uploaded; "
                    f"uploaded parts: {sorted(parts) or 'none'}"
                )
        left = decode_image(view.left, parts[view.left], max_side_px=limits.max_image_side_px)
        right = decode_image(view.right, parts[view.right], max_side_px=limits.max_image_side_px)
        if left.shape != right.shape:
            raise Invalid(
                f"views[{i}]: left image is {left.shape[1]}x{left.shape[0]} and right is "
                f"{right.shape[1]}x{right.shape[0]}; a rectified pair has one size"
            )
        if size is None:
            size = (left.shape[1], left.shape[0])
        elif size != (left.shape[1], left.shape[0]):
            raise Invalid(
                f"views[{i}] is {left.shape[1]}x{left.shape[0]} but views[0] is "
                f"{size[0]}x{size[1]}; one camera takes every view"
            )
        out.append(StereoView(heading_rad=math.radians(view.heading_deg), left=left, right=right))
    assert size is not None
    return out, parse_camera(camera, width_px=size[0], height_px=size[1])
