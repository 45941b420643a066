"""The stereo rig and one view of a scan, and the checks that reject unusable input."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

MAX_VIEWS = 36
MIN_IMAGE_PX = 16


@dataclass(frozen=True)
class Camera:
    """A rectified stereo rig; the left camera is the reference, optical axis horizontal."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    height_m: float


@dataclass(frozen=True, eq=False)
class StereoView:
    """One rectified pair taken at ``heading_rad`` (counter-clockwise from view 0)."""

    heading_rad: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]


def check_camera(camera: Camera, *, width: int, height: int) -> None:
    """Raise ``ValueError`` when the calibration cannot belong to ``width`` x ``height`` images.

    Accepted: focal lengths between 0.1 and 20 image widths with ``fx / fy`` within
    1:3, the principal point inside the image, a baseline of 1 cm to 2 m and a camera
    height of 5 cm to 5 m above the floor.
    """
    values = {k: getattr(camera, k) for k in ("fx", "fy", "cx", "cy", "baseline_m", "height_m")}
    bad = [k for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise ValueError(f"camera {', '.join(bad)} must be finite numbers")
    for name in ("fx", "fy"):
        f = float(values[name])
        if not 0.1 * width <= f <= 20.0 * width:
            raise ValueError(
                f"camera {name}={f:g} px is absurd for {width}-pixel-wide images; give the "
                f"focal length in pixels (between {0.1 * width:g} and {20.0 * width:g})"
            )
    if not 1.0 / 3.0 <= camera.fx / camera.fy <= 3.0:
        raise ValueError(f"camera fx/fy={camera.fx / camera.fy:g}; fx and fy must be similar")
    if not (0.0 <= camera.cx <= width - 1 and 0.0 <= camera.cy <= height - 1):
        raise ValueError(
            f"principal point ({camera.cx:g}, {camera.cy:g}) lies outside the {width}x{height} "
            "image; give cx, cy in pixels of the rectified image"
        )
    if not 0.01 <= camera.baseline_m <= 2.0:
        raise ValueError(
            f"baseline_m={camera.baseline_m:g} must be the distance between the cameras in "
            "metres (0.01 to 2)"
        )
    if not 0.05 <= camera.height_m <= 5.0:
        raise ValueError(
            f"height_m={camera.height_m:g} must be the camera height above the floor in metres "
            "(0.05 to 5)"
        )


def check_views(views: Sequence[StereoView]) -> tuple[int, int]:
    """Raise ``ValueError`` for unusable views; return the common image ``(height, width)``."""
    if len(views) == 0:
        raise ValueError("no views given; pass at least one StereoView (left and right image)")
    if len(views) > MAX_VIEWS:
        raise ValueError(f"{len(views)} views given; a scan has at most {MAX_VIEWS} views")
    shape: tuple[int, ...] | None = None
    for k, view in enumerate(views):
        if not math.isfinite(float(view.heading_rad)):
            raise ValueError(f"view {k}: heading_rad must be a finite angle in radians")
        for side in ("left", "right"):
            img = np.asarray(getattr(view, side))
            if img.dtype != np.uint8 or img.ndim != 2:
                raise ValueError(
                    f"view {k}: {side} image must be grayscale uint8 of shape (height, width), "
                    f"got dtype {img.dtype} and shape {img.shape}; convert colour images to grey"
                )
            if min(img.shape) < MIN_IMAGE_PX:
                raise ValueError(
                    f"view {k}: {side} image is {img.shape[1]}x{img.shape[0]} pixels; images "
                    f"must be at least {MIN_IMAGE_PX}x{MIN_IMAGE_PX}"
                )
            if shape is None:
                shape = img.shape
            elif img.shape != shape:
                raise ValueError(
                    f"view {k}: {side} image is {img.shape[1]}x{img.shape[0]} but view 0's left "
                    f"image is {shape[1]}x{shape[0]}; all images of a scan must have one size"
                )
    assert shape is not None
    return int(shape[0]), int(shape[1])
