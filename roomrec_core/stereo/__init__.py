"""Stereo scans: rectified image pairs -> edge features -> long vertical 3-D segments.

The memo's pipeline (section 2): intensity edges of each rectified pair are matched
along epipolar rows, matched edge pixels are linked into chains, straight segments are
fitted and triangulated, the views are pasted together by heading, and only long
vertical segments that are neither floor nor ceiling features are kept.

Rig geometry: the left camera is the reference; its optical centre lies on the
robot's vertical axis at ``Camera.height_m`` above the floor, optical axis horizontal
along the robot's x axis, and the right camera sits ``baseline_m`` to its right.
Camera frame (z forward, x right, y down) -> robot frame (x forward, y left, z up).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roomrec_core.features import keep_mask
from roomrec_core.geometry import FloatArray
from roomrec_core.stereo.camera import MAX_VIEWS, Camera, StereoView, check_camera, check_views
from roomrec_core.stereo.config import DEFAULT_CONFIG, StereoConfig
from roomrec_core.stereo.edges import Edges, detect_edges
from roomrec_core.stereo.matching import EdgeMatches, match_edges
from roomrec_core.stereo.segments import fit_segments, link_chains, rotate_segments


def view_segments(
    view: StereoView, camera: Camera, *, config: StereoConfig = DEFAULT_CONFIG
) -> FloatArray:
    """Unfiltered 3-D segments of one view: edges, matches, chains, fitted segments.

    Returns
    -------
    ndarray, shape (N, 6)
        ``x1, y1, z1, x2, y2, z2`` in the robot frame at this view's heading, metres;
        the memo's filter is not applied (see :func:`extract_segments`).
    """
    height, width = view.left.shape
    fb = camera.fx * camera.baseline_m
    left = detect_edges(view.left, config=config)
    right = detect_edges(view.right, config=config)
    busiest = max(len(left), len(right))
    if config.max_edges is not None and busiest > config.max_edges:
        raise ValueError(
            f"a view's image has {busiest} edge pixels, at most {config.max_edges} can be "
            "matched; the image is too busy (noise or fine texture): send the camera's "
            "plain frames"
        )
    matches = match_edges(
        left,
        right,
        width=width,
        min_disparity_px=fb / config.max_depth_m,
        max_disparity_px=fb / config.min_depth_m,
        config=config,
    )
    labels = link_chains(matches, left, width=width, config=config)
    return fit_segments(matches, labels, camera, config=config)


def extract_segments(
    views: Sequence[StereoView], camera: Camera, *, config: StereoConfig = DEFAULT_CONFIG
) -> FloatArray:
    """3-D segments (N, 6) ``x1, y1, z1, x2, y2, z2`` in the scan frame (view 0's).

    Parameters
    ----------
    views : sequence of StereoView
        1 to 36 rectified grayscale uint8 pairs, all of one size; ``heading_rad`` is the
        robot's counter-clockwise rotation from view 0.
    camera : Camera
        The rig's calibration (pixels, metres).
    config : StereoConfig
        Depth range, depth-error growth, edge and matching settings, and the memo's
        segment filter (``config.limits``; ``None`` keeps every fitted segment).

    Returns
    -------
    ndarray, shape (N, 6)
        Segments in metres, scan frame (x forward, y left, z up from the floor).

    Raises
    ------
    ValueError
        If there are no views or more than 36, an image is not grayscale uint8, the
        images differ in size, or the calibration is absurd for the image size.
    """
    height, width = check_views(views)
    check_camera(camera, width=width, height=height)
    # Per view: edges -> matches -> chains -> segments, then paste by heading.
    parts = [
        rotate_segments(view_segments(view, camera, config=config), float(view.heading_rad))
        for view in views
    ]
    segments = np.concatenate(parts, axis=0) if parts else np.empty((0, 6))
    if config.limits is not None:
        segments = segments[keep_mask(segments, config.limits)]
    return segments


__all__ = [
    "MAX_VIEWS",
    "Camera",
    "EdgeMatches",
    "Edges",
    "StereoConfig",
    "StereoView",
    "detect_edges",
    "extract_segments",
    "match_edges",
    "view_segments",
]
