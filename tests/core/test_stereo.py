"""Stereo pipeline: known geometry in, known disparities, depths and features out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.features import keep_mask
from roomrec_core.geometry import Pose2
from roomrec_core.sim.render import RenderSettings, default_camera, render_scan, render_view
from roomrec_core.sim.rooms import SimRoom, VerticalFeature
from roomrec_core.stereo import (
    Camera,
    StereoConfig,
    StereoView,
    detect_edges,
    extract_segments,
    match_edges,
    view_segments,
)
from roomrec_core.stereo.segments import rotate_segments, triangulate

CAMERA = default_camera(width=320, height=240)


def _box_room(features: list[tuple[float, float, float]], *, height_m: float = 2.6) -> SimRoom:
    """An 8 x 6 m room; ``features`` are (x, y, grey level), full height, on the walls."""
    walls = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 6.0], [0.0, 6.0]])
    feats = tuple(VerticalFeature(x, y, 0.0, height_m, "seam", g) for x, y, g in features)
    return SimRoom(walls, height_m, feats, "box")


def _step_pair(
    edges_px: list[float], levels: list[float], disparity_px: float, *, width: int = 240
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of an anti-aliased step profile, and the same profile shifted left by the disparity."""

    def profile(shift: float) -> np.ndarray:
        x = np.arange(width) - 0.5 + (np.arange(16)[:, None] + 0.5) / 16  # 16 samples per pixel
        grey = np.full(x.shape, levels[0])
        for edge, level in zip(edges_px, levels[1:], strict=True):
            grey = np.where(x >= edge - shift, level, grey)
        return grey.mean(axis=0)

    left = np.tile(profile(0.0), (40, 1))
    right = np.tile(profile(disparity_px), (40, 1))
    return np.rint(left).astype(np.uint8), np.rint(right).astype(np.uint8)


def test_triangulate_inverts_the_pinhole_projection() -> None:
    rng = np.random.default_rng(0)
    p = np.column_stack(
        [rng.uniform(1, 8, 50), rng.uniform(-3, 3, 50), rng.uniform(0, 2.5, 50)]
    )  # robot frame
    cam = CAMERA
    # Robot frame -> left camera frame (z forward, x right, y down) -> pixels.
    z_c, x_c, y_c = p[:, 0], -p[:, 1], cam.height_m - p[:, 2]
    u = cam.cx + cam.fx * x_c / z_c
    v = cam.cy + cam.fy * y_c / z_c
    d = cam.fx * cam.baseline_m / z_c
    assert_allclose(triangulate(u, v, d, cam), p, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    disparity=st.floats(2.0, 60.0),
    first_edge=st.floats(70.0, 90.0),
    gaps=st.lists(st.floats(12.0, 30.0), min_size=2, max_size=4),
)
def test_match_edges_recovers_a_known_subpixel_disparity(
    disparity: float, first_edge: float, gaps: list[float]
) -> None:
    edges = list(first_edge + np.cumsum([0.0, *gaps]))
    levels = [40.0 + 160.0 * (i % 2) + 10.0 * i for i in range(len(edges) + 1)]
    left, right = _step_pair(edges, levels, disparity)
    el, er = detect_edges(left), detect_edges(right)
    m = match_edges(el, er, width=left.shape[1], min_disparity_px=1.0, max_disparity_px=70.0)
    visible = [e for e in edges if e - disparity > 4]  # edges clear of the right image border
    assert len(m) >= 0.9 * 40 * len(visible)
    assert_allclose(m.disparity_px, disparity, atol=0.15)


def test_match_edges_rejects_contrast_of_the_wrong_sign() -> None:
    left, _ = _step_pair([100.0], [50.0, 200.0], 10.0)
    right = 255 - _step_pair([100.0], [50.0, 200.0], 10.0)[1]  # same edge, inverted contrast
    m = match_edges(
        detect_edges(left),
        detect_edges(right),
        width=left.shape[1],
        min_disparity_px=1,
        max_disparity_px=40,
    )
    assert len(m) == 0


def test_a_rendered_edge_is_found_at_its_true_depth_and_bearing() -> None:
    # Two seams on the wall x = 8, seen from (4, 3) looking along +x: 4 m ahead.
    room = _box_room([(8.0, 3.5, 0.85), (8.0, 2.0, 0.2)])
    view = render_view(
        room, Pose2(4.0, 3.0, 0.0), CAMERA, np.random.default_rng(1), width=320, height=240
    )
    seg = view_segments(view, CAMERA)
    seg = seg[keep_mask(seg)]
    mid = 0.5 * (seg[:, :3] + seg[:, 3:])
    for y_true in (0.5, -1.0):  # robot frame: y left
        near = mid[np.abs(mid[:, 1] - y_true) < 0.1]
        assert len(near) >= 1
        assert_allclose(near[:, 0], 4.0, atol=0.1)  # sigma_z = z^2 * 0.2 px / (fx B) = 0.07 m
        assert_allclose(near[:, 1], y_true, atol=0.03)


def test_views_are_rotated_into_the_scan_frame_by_their_heading() -> None:
    room = _box_room([(8.0, 3.5, 0.85), (8.0, 2.0, 0.2)])
    rng = np.random.default_rng(2)
    heading = math.radians(70.0)
    # The robot at heading 70 deg in the scan frame; the scan frame is rotated -70 deg in
    # the room, so this view looks along the room's +x axis.
    view = render_view(
        room, Pose2(4.0, 3.0, -heading), CAMERA, rng, width=320, height=240, heading_rad=heading
    )
    assert view.heading_rad == pytest.approx(heading)
    in_view = view_segments(view, CAMERA)
    pasted = extract_segments([view], CAMERA, config=StereoConfig(limits=None))
    assert_allclose(pasted, rotate_segments(in_view, heading), atol=1e-9)
    # And back in the room frame the seams are where they were built.
    kept = pasted[keep_mask(pasted)]
    mid = 0.5 * (kept[:, :2] + kept[:, 3:5])
    room_xy = Pose2(4.0, 3.0, -heading).apply(mid)
    for y in (3.5, 2.0):
        assert np.min(np.hypot(room_xy[:, 0] - 8.0, room_xy[:, 1] - y)) < 0.15


def test_segments_are_long_and_vertical_per_the_memo_filter() -> None:
    rng = np.random.default_rng(3)
    room = _box_room([(8.0, 1.0, 0.8), (8.0, 2.5, 0.3), (8.0, 4.0, 0.9), (5.0, 6.0, 0.1)])
    views = render_scan(room, Pose2(4.0, 3.0, 0.0), CAMERA, rng, n_views=6, width=320, height=240)
    seg = extract_segments(views, CAMERA)
    assert len(seg) > 0
    assert np.all(keep_mask(seg))
    d = seg[:, 3:] - seg[:, :3]
    assert np.all(np.abs(d[:, 2]) >= 4.0 * np.hypot(d[:, 0], d[:, 1]))


def test_no_features_from_a_plain_room() -> None:
    # No vertical features, only corners painted alike: nothing to find (no hallucinations).
    walls = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 5.0], [0.0, 5.0]])
    room = SimRoom(walls, 2.6, (), "plain")
    views = render_scan(
        room,
        Pose2(3.0, 2.5, 0.3),
        CAMERA,
        np.random.default_rng(4),
        n_views=6,
        width=320,
        height=240,
        settings=RenderSettings(noise_sigma=2.5, blur_sigma_px=0.7),
    )
    assert extract_segments(views, CAMERA).shape == (0, 6)


# --- bad input ---------------------------------------------------------------------------


def _view(h: int = 120, w: int = 160, *, dtype: type = np.uint8) -> StereoView:
    img: np.ndarray = np.zeros((h, w), dtype=dtype)
    return StereoView(0.0, img, img.copy())


@pytest.mark.parametrize(
    ("views", "message"),
    [
        ([], "at least one"),
        ([_view()] * 37, "at most 36"),
        (
            [StereoView(0.0, np.zeros((120, 160), np.uint8), np.zeros((120, 150), np.uint8))],
            "one size",
        ),
        ([_view(), _view(100, 160)], "one size"),
        (
            [StereoView(0.0, np.zeros((120, 160, 3), np.uint8), np.zeros((120, 160, 3), np.uint8))],
            "grayscale",
        ),
        ([_view(dtype=np.float32)], "uint8"),
        ([_view(8, 8)], "at least"),
        ([StereoView(float("nan"), _view().left, _view().right)], "heading"),
    ],
)
def test_bad_views_are_rejected_with_a_fix(views: list[StereoView], message: str) -> None:
    cam = default_camera(width=160, height=120)
    with pytest.raises(ValueError, match=message):
        extract_segments(views, cam)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"fx": 0.0}, "fx"),
        ({"fy": 1e6}, "fy"),
        ({"fx": float("nan")}, "finite"),
        ({"cx": -40.0}, "principal point"),
        ({"cy": 500.0}, "principal point"),
        ({"baseline_m": 0.0}, "baseline_m"),
        ({"baseline_m": 120.0}, "baseline_m"),
        ({"height_m": -1.0}, "height_m"),
    ],
)
def test_absurd_calibration_is_rejected(change: dict[str, float], message: str) -> None:
    cam = default_camera(width=160, height=120)
    bad = Camera(**{**cam.__dict__, **change})
    with pytest.raises(ValueError, match=message):
        extract_segments([_view()], bad)


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="min_depth_m"):
        StereoConfig(min_depth_m=5.0, max_depth_m=2.0)


@pytest.mark.parametrize(
    ("config", "kept_depths_m"),
    [
        (StereoConfig(), [2.5, 5.0]),
        (StereoConfig(max_depth_m=4.0), [2.5]),  # the depth limit
        (StereoConfig(min_depth_m=3.0), [5.0]),
        # sigma_z = z^2 * 0.2 px / (fx b) = 0.11 m at 5 m, 0.03 m at 2.5 m (320 px wide)
        (StereoConfig(max_depth_sigma_m=0.05), [2.5]),
    ],
)
def test_depth_limits_and_depth_error_growth_drop_far_segments(
    config: StereoConfig, kept_depths_m: list[float]
) -> None:
    # Seams on the wall x = 8 seen from x = 5.5 (2.5 m away) and from x = 3 (5 m away).
    room = _box_room([(8.0, 3.5, 0.85), (8.0, 2.0, 0.2)])
    found = []
    for x_robot in (5.5, 3.0):
        view = render_view(
            room, Pose2(x_robot, 3.0, 0.0), CAMERA, np.random.default_rng(6), width=320, height=240
        )
        seg = extract_segments([view], CAMERA, config=config)
        if len(seg):
            assert_allclose(0.5 * (seg[:, 0] + seg[:, 3]), 8.0 - x_robot, atol=0.3)
            found.append(8.0 - x_robot)
    assert found == kept_depths_m
