"""Stereo on image files: a real rectified pair with ground truth, and the example scan.

Edge disparities on Middlebury 2014 "Motorcycle": scikit-image ships the pair
(down-sampled by 4) with its ground-truth disparity map inside its wheel
(``skimage/data/motorcycle_*.png``, ``motorcycle_disp.npz``), so no download is
needed. Ground truth: D. Scharstein et al., "High-resolution stereo datasets with
subpixel-accurate ground truth", GCPR 2014.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from roomrec_core.features import project_segments
from roomrec_core.geometry import Pose2
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.stereo import Camera, StereoView, detect_edges, extract_segments, match_edges

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "stereo"


def motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Left and right grayscale images (500, 741) and the left image's disparity (NaN: none)."""
    data = pytest.importorskip("skimage.data")
    try:
        left, right, disp = data.stereo_motorcycle()
    except Exception as exc:  # pooch missing or a download needed: no network here
        pytest.skip(f"skimage.data.stereo_motorcycle() is not available offline: {exc}")
    gray = [cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in (left, right)]
    return gray[0], gray[1], np.asarray(disp, dtype=np.float64)


def edge_disparity_errors(
    left: np.ndarray, right: np.ndarray, disp: np.ndarray
) -> tuple[np.ndarray, int]:
    """Matched-edge disparity minus ground truth (px), where the truth is known; and #matches."""
    m = match_edges(
        detect_edges(left),
        detect_edges(right),
        width=left.shape[1],
        min_disparity_px=0.0,
        max_disparity_px=80.0,
    )
    truth = disp[m.row, np.clip(np.rint(m.x_left).astype(int), 0, left.shape[1] - 1)]
    known = np.isfinite(truth)
    return m.disparity_px[known] - truth[known], len(m)


def test_edge_disparities_on_a_real_pair_are_within_a_pixel_of_the_truth() -> None:
    left, right, disp = motorcycle()
    err, n_matches = edge_disparity_errors(left, right, disp)
    assert len(err) >= 3000  # a real scene gives thousands of matched near-vertical edges
    assert np.mean(np.abs(err) <= 1.0) >= 0.75  # "most" matched edges within 1 px
    assert np.median(np.abs(err)) <= 0.5


def test_the_example_scan_files_give_the_features_of_its_room() -> None:
    meta = json.loads((EXAMPLE / "meta.json").read_text())
    truth = json.loads((EXAMPLE / "truth.json").read_text())
    camera = Camera(**meta["camera"])
    views = []
    for v in meta["views"]:
        left, right = (
            np.asarray(cv2.imread(str(EXAMPLE / f"{v[side]}.png"), cv2.IMREAD_UNCHANGED), np.uint8)
            for side in ("left", "right")
        )
        views.append(StereoView(math.radians(v["heading_deg"]), left, right))
    assert len(views) == 18 and views[0].left.shape == (480, 640)
    points = project_segments(extract_segments(views, camera))
    # In the room frame, nearly every point lies within a grid cell of a true feature.
    pose = Pose2(**truth["room_from_scan"])
    d, _ = cKDTree(np.array(truth["features_xy"])).query(pose.apply(points))
    assert len(points) >= 40
    assert np.mean(d <= CELL_SIZE_M) >= 0.9
