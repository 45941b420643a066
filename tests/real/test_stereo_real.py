"""Edge disparities on a real rectified pair with ground truth (Middlebury 2014 "Motorcycle").

scikit-image ships the pair (down-sampled by 4) with its ground-truth disparity map
inside its wheel (``skimage/data/motorcycle_*.png``, ``motorcycle_disp.npz``), so no
download is needed. Ground truth: D. Scharstein et al., "High-resolution stereo datasets
with subpixel-accurate ground truth", GCPR 2014.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from roomrec_core.stereo import detect_edges, match_edges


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
