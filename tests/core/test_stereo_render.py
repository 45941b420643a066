"""The stereo renderer: known grey levels at known columns, the true visible features."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.geometry import Pose2
from roomrec_core.sim.render import (
    RenderSettings,
    default_camera,
    render_scan,
    render_view,
    visible_features,
)
from roomrec_core.sim.rooms import Obstacle, SimRoom, VerticalFeature
from roomrec_core.stereo import StereoView, extract_segments

CAMERA = default_camera(width=320, height=240)
FLAT = RenderSettings(noise_sigma=0.0, texture_amplitude=0.0)
WALLS = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 6.0], [0.0, 6.0]])


def _two_seams(obstacles: tuple[Obstacle, ...] = ()) -> SimRoom:
    # On the wall x = 8 (walked counter-clockwise with y growing): dark from y = 2 to 3.5.
    feats = (
        VerticalFeature(8.0, 2.0, 0.0, 2.6, "seam", 0.2),
        VerticalFeature(8.0, 3.5, 0.0, 2.6, "seam", 0.85),
    )
    return SimRoom(WALLS, 2.6, feats, "two seams", obstacles)


def _column(y_robot_m: float, depth_m: float, *, baseline_m: float = 0.0) -> float:
    """Image column of a point ``y_robot_m`` left of the left camera's axis."""
    return CAMERA.cx - CAMERA.fx * (y_robot_m + baseline_m) / depth_m


def test_render_paints_each_panel_with_its_feature_grey_level() -> None:
    view = render_view(
        _two_seams(),
        Pose2(4.0, 3.0, 0.0),
        CAMERA,
        np.random.default_rng(0),
        width=320,
        height=240,
        settings=FLAT,
    )
    row = int(CAMERA.cy)  # the horizon: the wall 4 m ahead
    for side, img in (("left", view.left), ("right", view.right)):
        b = CAMERA.baseline_m if side == "right" else 0.0
        dark = round(_column(0.0, 4.0, baseline_m=b))  # y = 3 in the room: between the seams
        light = round(_column(1.0, 4.0, baseline_m=b))  # y = 4: past the seam at y = 3.5
        assert img[row, dark] == round(0.2 * 255)
        assert img[row, light] == round(0.85 * 255)
    # Floor below the wall's foot, ceiling above its top (rows by elevation angle).
    foot = CAMERA.cy + CAMERA.fy * CAMERA.height_m / 4.0
    top = CAMERA.cy - CAMERA.fy * (2.6 - CAMERA.height_m) / 4.0
    assert view.left[int(foot) + 3, 160] == round(FLAT.floor_intensity * 255)
    assert view.left[int(top) - 3, 160] == round(FLAT.ceiling_intensity * 255)


def test_render_puts_the_seam_at_its_subpixel_column_in_both_images() -> None:
    view = render_view(
        _two_seams(),
        Pose2(4.0, 3.0, 0.0),
        CAMERA,
        np.random.default_rng(0),
        width=320,
        height=240,
        settings=RenderSettings(noise_sigma=0.0, texture_amplitude=0.0, supersample=16),
    )
    row = int(CAMERA.cy)
    for img, b in ((view.left, 0.0), (view.right, CAMERA.baseline_m)):
        u_true = _column(0.5, 4.0, baseline_m=b)  # the seam at y = 3.5: light to its left
        i = round(u_true)
        light_share = float(np.clip(u_true - (i - 0.5), 0.0, 1.0))  # of pixel [i-0.5, i+0.5]
        expected = 255 * (0.85 * light_share + 0.2 * (1 - light_share))
        # 16 rays per pixel: the share is known to 1/32 px, i.e. 0.65 * 255 / 32 grey levels.
        assert float(img[row, i]) == pytest.approx(expected, abs=0.65 * 255 / 32 + 0.5)
        assert img[row, i - 2] == round(0.85 * 255)
        assert img[row, i + 2] == round(0.2 * 255)


def test_visible_features_drops_hidden_short_and_unseen_edges() -> None:
    base = RenderSettings().wall_intensity
    feats = (
        VerticalFeature(8.0, 1.0, 0.0, 2.6, "seam", 0.8),  # in plain view
        VerticalFeature(8.0, 3.0, 0.0, 2.6, "seam", base),  # behind the cabinet
        VerticalFeature(8.0, 5.0, 0.0, 0.4, "radiator", 0.9),  # an edge shorter than 2 ft
        VerticalFeature(8.0, 5.5, 0.0, 2.6, "seam", base),  # above the radiator: no contrast
    )
    cabinet = Obstacle(np.array([[5.5, 2.5], [6.0, 2.5], [6.0, 3.5], [5.5, 3.5]]), 2.5, 0)
    room = SimRoom(WALLS, 2.6, feats, "hidden", (cabinet,))
    shown = visible_features(room, Pose2(3.0, 3.0, 0.0), CAMERA, width=320, height=240)
    assert list(shown) == [0]


def test_render_scan_rejects_a_camera_for_another_image_size() -> None:
    with pytest.raises(ValueError, match="principal point"):
        render_scan(
            _two_seams(),
            Pose2(4.0, 3.0, 0.0),
            default_camera(width=640, height=480),
            np.random.default_rng(0),
            n_views=1,
            width=320,
            height=240,
        )


@functools.cache
def _four_views() -> tuple[StereoView, ...]:
    room = _two_seams()
    views = render_scan(
        room,
        Pose2(4.0, 3.0, 0.3),
        CAMERA,
        np.random.default_rng(5),
        n_views=4,
        width=320,
        height=240,
    )
    return tuple(views)


@settings(max_examples=6, deadline=None)
@given(order=st.permutations(range(4)))
def test_segments_do_not_depend_on_the_order_of_the_views(order: list[int]) -> None:
    views = _four_views()
    base = extract_segments(list(views), CAMERA)
    shuffled = extract_segments([views[i] for i in order], CAMERA)

    def rows(a: np.ndarray) -> np.ndarray:
        return a[np.lexsort(a.T[::-1])]

    assert len(base) > 0
    assert_allclose(rows(shuffled), rows(base), atol=1e-12)
    assert math.isfinite(float(np.sum(base)))
