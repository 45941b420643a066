"""Room-model maintenance: weighting schemes, decay, pruning, refinement, model merging."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from roomrec_core.geometry import Pose2
from roomrec_core.model import (
    WEIGHT_SCHEMES,
    MaintenanceConfig,
    RoomModel,
    apply_decay,
    current_weights,
    merge_models,
    merge_scan,
    prune,
)
from roomrec_core.sim import VerticalFeature, make_room, random_pose_in, scan
from roomrec_core.sim.scan import add_features

DAY_S = 86400.0

# Features 1 m apart: no two ever share a 1-ft cell, in any frame.
GRID_XY = np.array([[x, y] for x in range(4) for y in range(3)], dtype=np.float64) + 0.15
ROOM_FROM_SCAN = Pose2(1.2, -0.7, 0.6)


def scan_of(points_room: np.ndarray, room_from_scan: Pose2 = ROOM_FROM_SCAN) -> np.ndarray:
    """What a robot at ``room_from_scan`` sees of room-frame points (in its scan frame)."""
    return room_from_scan.inverse().apply(points_room)


def weight_at(model: RoomModel, xy: np.ndarray, weights: np.ndarray | None = None) -> float:
    w = model.weights if weights is None else weights
    i = int(np.argmin(np.linalg.norm(model.points_xy - xy, axis=1)))
    assert np.linalg.norm(model.points_xy[i] - xy) < 0.05, "no model point there"
    return float(w[i])


def has_point_near(model: RoomModel, xy: np.ndarray) -> bool:
    return bool(len(model)) and float(np.min(np.linalg.norm(model.points_xy - xy, axis=1))) < 0.05


def test_from_points_gives_unit_weights_one_point_per_cell() -> None:
    model = RoomModel.from_points(np.vstack([GRID_XY, GRID_XY + 0.01]), seen_at_s=5.0)
    assert len(model) == len(GRID_XY)
    assert_allclose(model.weights, 1.0)
    assert_allclose(model.last_seen_s, 5.0)
    assert model.uses == 0


def test_increment_adds_one_per_overlap_and_new_points_enter_with_one() -> None:
    model = RoomModel.from_points(GRID_XY)
    extra = np.array([[9.13, 9.13]])
    cfg = MaintenanceConfig(scheme="increment")
    once = merge_scan(model, scan_of(GRID_XY), ROOM_FROM_SCAN, now_s=10.0, config=cfg)
    twice = merge_scan(
        once, scan_of(np.vstack([GRID_XY, extra])), ROOM_FROM_SCAN, now_s=20.0, config=cfg
    )
    assert len(twice) == len(GRID_XY) + 1
    assert twice.uses == 2
    for xy in GRID_XY:
        assert weight_at(twice, xy) == pytest.approx(3.0)
    assert weight_at(twice, extra[0]) == pytest.approx(1.0)
    assert_allclose(twice.last_seen_s, 20.0)
    assert_allclose(np.sort(twice.points_xy, axis=0), np.sort(np.vstack([GRID_XY, extra]), axis=0))


def test_increment_never_prunes_but_a_vanished_point_fades_relative_to_the_rest() -> None:
    cfg = MaintenanceConfig(scheme="increment")
    model = RoomModel.from_points(GRID_XY)
    for k in range(5):
        model = merge_scan(model, scan_of(GRID_XY[1:]), ROOM_FROM_SCAN, now_s=k, config=cfg)
    assert weight_at(model, GRID_XY[0]) == pytest.approx(1.0)
    assert weight_at(model, GRID_XY[1]) == pytest.approx(6.0)


def test_recency_weighs_current_data_over_memory() -> None:
    cfg = MaintenanceConfig(scheme="recency", recency_gain=2.0)
    model = RoomModel.from_points(GRID_XY)
    data = scan_of(GRID_XY[1:])
    once = merge_scan(model, data, ROOM_FROM_SCAN, now_s=1.0, config=cfg)
    assert weight_at(once, GRID_XY[1]) == pytest.approx(1.5)
    assert weight_at(once, GRID_XY[0]) == pytest.approx(0.5)
    twice = merge_scan(once, data, ROOM_FROM_SCAN, now_s=2.0, config=cfg)
    assert weight_at(twice, GRID_XY[1]) == pytest.approx(1.75)
    # 0.25 < prune_below = 0.3: the point no longer seen is gone after two uses.
    assert not has_point_near(twice, GRID_XY[0])


def test_time_decay_halves_weights_every_half_life() -> None:
    cfg = MaintenanceConfig(scheme="time_decay", half_life_s=2 * DAY_S)
    model = RoomModel.from_points(GRID_XY, seen_at_s=100.0)
    assert_allclose(current_weights(model, now_s=100.0, config=cfg), 1.0)
    assert_allclose(current_weights(model, now_s=100.0 + 2 * DAY_S, config=cfg), 0.5)
    assert_allclose(current_weights(model, now_s=100.0 + 4 * DAY_S, config=cfg), 0.25)
    # Other schemes do not fade with the clock.
    assert_allclose(current_weights(model, now_s=1e9, config=MaintenanceConfig()), 1.0)


def test_time_decay_merge_adds_one_to_the_decayed_weight() -> None:
    cfg = MaintenanceConfig(scheme="time_decay", half_life_s=DAY_S)
    model = RoomModel.from_points(GRID_XY, seen_at_s=0.0)
    merged = merge_scan(model, scan_of(GRID_XY[1:]), ROOM_FROM_SCAN, now_s=DAY_S, config=cfg)
    now = current_weights(merged, now_s=DAY_S, config=cfg)
    assert weight_at(merged, GRID_XY[1], now) == pytest.approx(1.5)
    assert weight_at(merged, GRID_XY[0], now) == pytest.approx(0.5)
    assert weight_at(merged, GRID_XY[1], merged.last_seen_s) == pytest.approx(DAY_S)
    assert weight_at(merged, GRID_XY[0], merged.last_seen_s) == pytest.approx(0.0)


def test_time_decay_job_prunes_a_vanished_point_and_never_decays_twice() -> None:
    cfg = MaintenanceConfig(scheme="time_decay", half_life_s=DAY_S, prune_below=0.3)
    model = RoomModel.from_points(GRID_XY, seen_at_s=0.0)
    # The robot keeps seeing everything but the first feature.
    for day in range(1, 4):
        model = merge_scan(
            model, scan_of(GRID_XY[1:]), ROOM_FROM_SCAN, now_s=day * DAY_S, config=cfg
        )
    assert has_point_near(model, GRID_XY[0]) is False  # 1/8 < 0.3 at day 3
    # The decay job run hourly gives the same as one run at the end.
    once = apply_decay(model, now_s=5 * DAY_S, config=cfg)
    hourly = model
    for hour in range(3 * 24, 5 * 24 + 1):
        hourly = apply_decay(hourly, now_s=hour * 3600.0, config=cfg)
    assert_allclose(hourly.weights, once.weights)
    assert_allclose(
        current_weights(once, now_s=5 * DAY_S, config=cfg),
        current_weights(model, now_s=5 * DAY_S, config=cfg)[: len(once)],
    )


def test_use_decay_prunes_a_point_that_vanished_from_the_world() -> None:
    cfg = MaintenanceConfig(scheme="use_decay", use_decay_factor=0.9, prune_below=0.3)
    model = RoomModel.from_points(GRID_XY)
    for k in range(11):  # 0.9**11 = 0.314
        model = merge_scan(model, scan_of(GRID_XY[1:]), ROOM_FROM_SCAN, now_s=k, config=cfg)
    assert weight_at(model, GRID_XY[0]) == pytest.approx(0.9**11)
    assert weight_at(model, GRID_XY[1]) == pytest.approx(12.0)
    model = merge_scan(model, scan_of(GRID_XY[1:]), ROOM_FROM_SCAN, now_s=11, config=cfg)
    assert not has_point_near(model, GRID_XY[0])  # 0.9**12 = 0.282 < 0.3
    assert len(model) == len(GRID_XY) - 1


@pytest.mark.parametrize("scheme", WEIGHT_SCHEMES)
def test_every_scheme_keeps_weights_positive_and_drops_a_one_off_hallucination(scheme: str) -> None:
    cfg = MaintenanceConfig(scheme=scheme, half_life_s=10.0)
    ghost = np.array([[7.5, 7.5]])
    model = RoomModel.from_points(np.vstack([GRID_XY, ghost]))
    for k in range(1, 40):
        model = merge_scan(model, scan_of(GRID_XY), ROOM_FROM_SCAN, now_s=10.0 * k, config=cfg)
        assert np.all(model.weights > 0)
    if scheme == "increment":
        assert weight_at(model, ghost[0]) == pytest.approx(1.0)
    else:
        assert not has_point_near(model, ghost[0])
    assert len(prune(model, min_weight=0.3)) >= len(GRID_XY)


def test_location_refinement_converges_to_the_true_place() -> None:
    rng = np.random.default_rng(7)
    true_xy = np.array([[2.05, 1.1]])
    model = RoomModel.from_points(true_xy + [[0.2, -0.15]])  # a poor first sighting
    sigma_m = 0.06
    for k in range(300):
        pose = Pose2(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        seen = true_xy + rng.normal(0.0, sigma_m, size=(1, 2))
        model = merge_scan(model, scan_of(seen, pose), pose, now_s=float(k))
    assert len(model) == 1
    assert model.sightings[0] == pytest.approx(301)
    # Standard error is sigma / sqrt(301) = 3.5 mm; the first sighting's bias fades as 1/301.
    assert_allclose(model.points_xy[0], true_xy[0], atol=0.015)


def test_merge_models_adds_overlapping_weights_in_the_survivor_frame() -> None:
    survivor_from_absorbed = Pose2(-0.4, 2.0, -1.1)
    survivor = RoomModel(
        points_xy=GRID_XY,
        weights=np.full(len(GRID_XY), 3.0),
        last_seen_s=np.full(len(GRID_XY), 50.0),
        sightings=np.full(len(GRID_XY), 3.0),
        uses=2,
    )
    # The absorbed model saw the first 6 features (1 cm off) and one feature the survivor lacks.
    absorbed_room = np.vstack([GRID_XY[:6] + [0.01, 0.0], [[-3.0, 5.0]]])
    absorbed = RoomModel(
        points_xy=survivor_from_absorbed.inverse().apply(absorbed_room),
        weights=np.full(7, 1.0),
        last_seen_s=np.full(7, 80.0),
        sightings=np.full(7, 1.0),
        uses=1,
    )
    merged = merge_models(survivor, absorbed, survivor_from_absorbed)
    assert len(merged) == len(GRID_XY) + 1
    assert merged.uses == 3
    assert weight_at(merged, GRID_XY[0] + [0.0025, 0.0]) == pytest.approx(4.0)
    assert weight_at(merged, GRID_XY[8]) == pytest.approx(3.0)
    assert weight_at(merged, np.array([-3.0, 5.0])) == pytest.approx(1.0)
    # Location: mean weighted by sightings (3 at x, 1 at x + 1 cm).
    assert_allclose(merged.points_xy[:6], GRID_XY[:6] + [0.0025, 0.0], atol=1e-9)
    assert_allclose(merged.last_seen_s[:6], 80.0)
    assert_allclose(merged.last_seen_s[6 : len(GRID_XY)], 50.0)


def test_merge_models_under_time_decay_adds_weights_at_a_common_time() -> None:
    cfg = MaintenanceConfig(scheme="time_decay", half_life_s=100.0)
    a = RoomModel.from_points(GRID_XY[:1], seen_at_s=0.0)
    b = RoomModel.from_points(GRID_XY[:1], seen_at_s=100.0)
    merged = merge_models(a, b, Pose2.identity(), config=cfg)
    assert merged.weights[0] == pytest.approx(1.5)
    assert merged.last_seen_s[0] == pytest.approx(100.0)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-5, 5),
    y=st.floats(-5, 5),
    theta=st.floats(-math.pi, math.pi),
    seed=st.integers(0, 2**16),
)
def test_merging_a_rescan_of_the_model_doubles_weights_for_any_pose(
    x: float, y: float, theta: float, seed: int
) -> None:
    room_from_scan = Pose2(x, y, theta)
    model = RoomModel.from_points(GRID_XY)
    data = scan_of(GRID_XY, room_from_scan)
    data = data[np.random.default_rng(seed).permutation(len(data))]  # order does not matter
    merged = merge_scan(model, data, room_from_scan, now_s=1.0)
    assert len(merged) == len(model)
    assert_allclose(merged.weights, 2.0)
    assert_allclose(merged.points_xy, model.points_xy, atol=1e-9)


def test_empty_scan_only_counts_a_use() -> None:
    model = RoomModel.from_points(GRID_XY)
    merged = merge_scan(model, np.empty((0, 2)), Pose2(), now_s=3.0)
    assert merged.uses == 1
    assert_allclose(merged.weights, 1.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scheme": "linear"}, "scheme must be one of"),
        ({"half_life_s": 0.0}, "half_life_s"),
        ({"use_decay_factor": 1.5}, "use_decay_factor"),
        ({"recency_gain": 0.5}, "recency_gain"),
        ({"prune_below": -1.0}, "prune_below"),
        ({"match_radius_m": 0.0}, "match_radius_m"),
    ],
)
def test_config_rejects_bad_values_saying_what_to_fix(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MaintenanceConfig(**kwargs)


def test_prune_rejects_negative_threshold() -> None:
    with pytest.raises(ValueError, match="min_weight"):
        prune(RoomModel.from_points(GRID_XY), min_weight=-0.1)


def test_appendix_replay_a_wire_seen_in_three_scans_fades_and_is_pruned() -> None:
    # The memo's Appendix: a wire hanging in room 914 for the first three data sets is
    # gone later; its points fade away while the room's stable features gain weight.
    rng = np.random.default_rng(21)
    room = make_room(rng, width_m=7.0, depth_m=5.5, n_furniture=0)
    wire_xy = np.array([5.0, 3.5])
    wired = add_features(room, (VerticalFeature(*wire_xy, 0.3, 2.6, "wire"),))
    poses = [random_pose_in(room, rng) for _ in range(16)]
    opts = {"hallucinations": 0.0, "blind_spot_prob": 0.05}
    origin = poses[0]  # the room frame is the first scan's frame
    wire_in_room = origin.inverse().apply(wire_xy[None, :])[0]
    cfg = MaintenanceConfig(scheme="use_decay", use_decay_factor=0.8)
    model = RoomModel.from_points(scan(wired, origin, rng, **opts))
    assert has_point_near_m(model, wire_in_room, 0.3)
    for k, pose in enumerate(poses[1:], start=1):
        world = wired if k < 3 else room
        model = merge_scan(
            model, scan(world, pose, rng, **opts), origin.inverse() @ pose, now_s=k, config=cfg
        )
    assert not has_point_near_m(model, wire_in_room, 0.3)
    # A room corner seen throughout is still there and heavy.
    corner = origin.inverse().apply(room.walls_xy[:1])[0]
    i = int(np.argmin(np.linalg.norm(model.points_xy - corner, axis=1)))
    assert np.linalg.norm(model.points_xy[i] - corner) < 0.1
    assert model.weights[i] > 5.0


def has_point_near_m(model: RoomModel, xy: np.ndarray, radius_m: float) -> bool:
    return (
        bool(len(model)) and float(np.min(np.linalg.norm(model.points_xy - xy, axis=1))) < radius_m
    )
