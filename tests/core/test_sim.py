"""The simulator: rooms, visibility, scan counts, noise, determinism."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial import cKDTree

from roomrec_core.features import keep_mask
from roomrec_core.geometry import Pose2
from roomrec_core.grid import occupied_cells
from roomrec_core.sim import (
    Obstacle,
    SimRoom,
    VerticalFeature,
    make_building,
    make_room,
    move_objects,
    random_pose_in,
    scan,
    scan_segments,
    similar_rooms,
)
from roomrec_core.sim.rooms import contains, feature_array
from roomrec_core.sim.scan import visible_spans

SQUARE = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]])
NOISELESS: dict[str, Any] = {
    "range_noise_m": 0.0,
    "bearing_noise_rad": 0.0,
    "blind_spot_prob": 0.0,
    "hallucinations": 0.0,
}


def pillar_room(*features: VerticalFeature, obstacles: tuple[Obstacle, ...] = ()) -> SimRoom:
    return SimRoom(SQUARE, 2.7, tuple(features), "test", obstacles)


def test_make_room_features_are_inside_or_on_the_walls_and_have_height() -> None:
    rng = np.random.default_rng(0)
    for shape in ("rect", "L"):
        room = make_room(rng, width_m=7.0, depth_m=5.5, shape=shape)
        f = feature_array(room)
        assert len(f) > 40
        assert np.all(f[:, 3] > f[:, 2])
        assert np.all(f[:, 2] >= 0) and np.all(f[:, 3] <= room.height_m)
        lo, hi = room.walls_xy.min(axis=0), room.walls_xy.max(axis=0)
        assert np.all(f[:, :2] >= lo - 1e-9) and np.all(f[:, :2] <= hi + 1e-9)
        assert {"corner", "door", "window", "shelf"} <= {x.kind for x in room.features}
    assert len(make_room(rng, width_m=9, depth_m=6, shape="L").walls_xy) == 6


def test_make_room_rejects_bad_sizes() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="larger than 1.5 m"):
        make_room(rng, width_m=1.0, depth_m=5.0)
    with pytest.raises(ValueError, match="shape"):
        make_room(rng, width_m=5.0, depth_m=5.0, shape="round")


def test_noiseless_scan_puts_a_pillar_where_it_is_in_the_scan_frame() -> None:
    room = pillar_room(VerticalFeature(4.0, 3.0, 0.0, 2.5, "pipe"))
    pose = Pose2(1.0, 1.0, math.pi / 2)
    pts = scan(room, pose, np.random.default_rng(1), **NOISELESS)
    # Seen in two or three overlapping views, always at the same place.
    assert 2 <= len(pts) <= 3
    assert_allclose(pts, np.tile(pose.inverse().apply([[4.0, 3.0]]), (len(pts), 1)), atol=0.03)


def test_walls_hide_features_in_an_l_shaped_room() -> None:
    walls = np.array([[0, 0], [6, 0], [6, 3], [3, 3], [3, 6], [0, 6]], dtype=float)
    room = SimRoom(walls, 2.7, (VerticalFeature(5.5, 3.0, 0.0, 2.5, "pipe"),))
    hidden = visible_spans(room, np.array([1.0, 5.5]))
    seen = visible_spans(room, np.array([1.0, 1.0]))
    assert hidden[0, 1] <= hidden[0, 0]
    assert seen[0, 1] - seen[0, 0] > 0.61


def test_furniture_hides_the_lower_part_of_what_is_behind_it() -> None:
    box = np.array([[2.8, 2.8], [3.2, 2.8], [3.2, 3.2], [2.8, 3.2]])
    room = pillar_room(
        VerticalFeature(5.0, 3.0, 0.0, 2.5, "pipe"), obstacles=(Obstacle(box, 1.2, 0),)
    )
    span = visible_spans(room, np.array([1.0, 3.0]), camera_height_m=1.2)
    # Camera and box top at 1.2 m: everything below 1.2 m is hidden, the rest is seen.
    assert_allclose(span[0], [1.2, 2.5], atol=1e-9)


def test_far_features_are_out_of_range() -> None:
    room = pillar_room(VerticalFeature(5.5, 5.5, 0.0, 2.5, "pipe"))
    rng = np.random.default_rng(0)
    assert len(scan(room, Pose2(0.5, 0.5, 0.0), rng, max_range_m=5.0, **NOISELESS)) == 0
    assert len(scan(room, Pose2(0.5, 0.5, 0.0), rng, max_range_m=8.0, **NOISELESS)) > 0


def test_range_noise_grows_with_the_square_of_range() -> None:
    pose = Pose2(1.0, 1.0, 0.0)
    opts: dict[str, Any] = {
        "blind_spot_prob": 0.0,
        "hallucinations": 0.0,
        "range_noise_m": 0.004,
        "tilt_noise_m": 0.0,
        "bearing_noise_rad": 0.0,
        "break_prob": 0.0,
        "distractors": 0,
    }
    rng = np.random.default_rng(3)
    spread = []
    for x_m, range_m in ((2.0, 1.0), (5.8, 4.8)):
        room = pillar_room(VerticalFeature(x_m, 1.0, 0.0, 2.5, "pipe"))
        x_scan = np.concatenate([scan_segments(room, pose, rng, **opts)[:, 0] for _ in range(300)])
        assert abs(np.mean(x_scan) - range_m) < 0.02
        spread.append(np.std(x_scan))
    # Standard deviation 0.004 m * r^2: 4 mm at 1 m, 9.2 cm at 4.8 m.
    assert spread[0] == pytest.approx(0.004, rel=0.15)
    assert spread[1] == pytest.approx(0.004 * 4.8**2, rel=0.15)


def test_scans_of_office_rooms_have_memo_like_cell_counts() -> None:
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(4):
        room = make_room(rng, width_m=float(rng.uniform(6, 8)), depth_m=float(rng.uniform(5, 6)))
        for _ in range(5):
            counts.append(len(occupied_cells(scan(room, random_pose_in(room, rng), rng))))
    assert 45 <= np.min(counts) and np.max(counts) <= 200
    assert 60 <= np.median(counts) <= 120


def test_scan_is_deterministic_for_a_seed() -> None:
    room = make_room(np.random.default_rng(2), width_m=7.0, depth_m=5.5)
    pose = Pose2(2.0, 2.0, 0.3)
    a = scan_segments(room, pose, np.random.default_rng(9), moved_objects=1)
    b = scan_segments(room, pose, np.random.default_rng(9), moved_objects=1)
    c = scan_segments(room, pose, np.random.default_rng(10), moved_objects=1)
    assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_scan_segments_include_distractors_that_the_memo_filter_drops() -> None:
    room = make_room(np.random.default_rng(4), width_m=7.0, depth_m=5.5)
    segs = scan_segments(room, Pose2(3.0, 2.5, 0.0), np.random.default_rng(4), distractors=30)
    assert segs.shape[1] == 6
    kept = keep_mask(segs)
    assert 0 < kept.sum() < len(segs)
    d = segs[:, 3:] - segs[:, :3]
    assert np.all(np.abs(d[kept, 2]) >= 0.6)


def test_scan_points_lie_near_true_features_except_hallucinations() -> None:
    rng = np.random.default_rng(6)
    room = make_room(rng, width_m=7.0, depth_m=5.5)
    pose = random_pose_in(room, rng)
    pts = pose.apply(scan(room, pose, rng, hallucinations=0.0))
    dist, _ = cKDTree(feature_array(room)[:, :2]).query(pts)
    assert np.mean(dist < 0.3) > 0.9


def test_moved_objects_move_whole_pieces_of_furniture_inside_the_room() -> None:
    room = make_room(np.random.default_rng(8), width_m=7.0, depth_m=5.5, n_furniture=3)
    moved = move_objects(room, np.random.default_rng(8), 1)
    before = feature_array(room)
    after = feature_array(moved)
    changed = np.any(before != after, axis=1)
    groups = {f.group for f, c in zip(room.features, changed, strict=True) if c}
    assert len(groups) == 1 and -1 not in groups
    assert np.all(contains(moved.walls_xy, after[changed, :2]))


def test_random_poses_are_inside_and_clear_of_walls() -> None:
    rng = np.random.default_rng(11)
    for room in make_building(rng, 4):
        for _ in range(5):
            p = random_pose_in(room, rng, clearance_m=0.5)
            assert contains(room.walls_xy, np.array([[p.x, p.y]]))[0]


def test_similar_rooms_have_nearly_the_same_size_but_differ_inside() -> None:
    a, b = similar_rooms(np.random.default_rng(12), 2, width_m=7.0, depth_m=5.5, jitter_m=0.2)
    size_a = np.ptp(a.walls_xy, axis=0)
    size_b = np.ptp(b.walls_xy, axis=0)
    assert np.all(np.abs(size_a - [7.0, 5.5]) <= 0.2) and np.all(np.abs(size_b - [7.0, 5.5]) <= 0.2)
    assert len(a.features) != len(b.features) or not np.allclose(feature_array(a), feature_array(b))
