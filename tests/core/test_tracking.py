"""Tracking with hypotheses: the corridor overrun, neighbours linked by transforms, recovery
from a false fix, pending scans, and the transforms the map learns."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roomrec_core import RoomModel, decide
from roomrec_core import tracking as tr
from roomrec_core.geometry import Pose2
from roomrec_core.recognize import Candidate, Decision, Match

LENGTH_M = 60.0


def corridor(rng: np.random.Generator) -> np.ndarray:
    """A long corridor's vertical features (world frame): door frames and pillars along two
    walls 3 m apart, irregularly spaced, plus some clutter."""
    xs = np.cumsum(rng.uniform(0.6, 1.6, size=int(LENGTH_M)))
    xs = xs[xs < LENGTH_M]
    walls = [
        np.column_stack((xs, np.full(len(xs), y) + rng.normal(0, 0.05, len(xs))))
        for y in (-1.5, 1.5)
    ]
    clutter = rng.uniform([0.0, -1.2], [LENGTH_M, 1.2], size=(int(LENGTH_M / 3), 2))
    return np.concatenate([*walls, clutter])


def view(
    world_xy: np.ndarray, world_from_scan: Pose2, rng: np.random.Generator, reach_m: float = 8.0
) -> np.ndarray:
    """What a robot at ``world_from_scan`` sees: features within ``reach_m``, scan frame."""
    local = world_from_scan.inverse().apply(world_xy)
    local = local[np.hypot(local[:, 0], local[:, 1]) <= reach_m]
    return local + rng.normal(0.0, 0.02, local.shape)


def at(x: float, theta: float = 0.0) -> Pose2:
    return Pose2(x, 0.0, theta)


def odometry(a: Pose2, b: Pose2) -> tr.Motion:
    return tr.odometry_motion(a.inverse() @ b)


def _step(hyps, motion, pts, models, edges, serial=0):
    res = tr.step(hyps, motion, pts, models, edges, serial=serial)
    if res is None:
        d = decide(models, pts, 0.7) if models else None
        res = tr.step(
            hyps, motion, pts, models, edges, serial=serial, global_decision=d or decide({}, pts)
        )
    return res


@pytest.fixture
def world() -> np.ndarray:
    return corridor(np.random.default_rng(3))


def test_a_view_past_the_modelled_end_is_not_recognized_along_the_corridor(world):
    rng = np.random.default_rng(0)
    # the model covers the first 16 m (views at 0..8 m); the robot walks on to 14 m
    model = RoomModel.from_points(
        np.concatenate([at(x).apply(view(world, at(x), rng)) for x in (4.0, 6.0, 8.0)])
    )
    room_from_scan = at(12.0)
    hyps = [tr.Hypothesis(1, at(10.0), 1.0, True, 0.9)]
    pts = view(world, room_from_scan, rng)
    # the corridor slides: the model fits this view best somewhere it is not
    slid = [
        c
        for c in decide({1: model}, pts, 0.7).fits
        if c.match.pose.distance_to(room_from_scan)[0] > 1.0
    ]
    assert slid, "the simulated corridor does not alias; the test would prove nothing"
    res = _step(hyps, odometry(at(10.0), room_from_scan), pts, {1: model}, [])
    # the motion allows only where the robot is: recognized there, or a new linked room
    assert res.outcome in ("recognized", "new_room")
    if res.outcome == "recognized":
        dt, dr = res.pose.distance_to(room_from_scan)
        assert dt < 0.3 and dr < math.radians(3)
    else:
        assert res.new_edge is not None
        assert res.new_edge.a_from_b.distance_to(room_from_scan)[0] < 0.3


def test_a_tracked_robot_leaving_the_model_founds_a_linked_room(world):
    rng = np.random.default_rng(1)
    model = RoomModel.from_points(view(world, at(0.0), rng))
    hyps = [tr.Hypothesis(1, at(0.0), 1.0, True, 0.9)]
    models = {1: model}
    prev = at(0.0)
    founded = None
    for x in np.arange(2.0, 30.0, 2.0):
        here = at(float(x))
        res = _step(hyps, odometry(prev, here), view(world, here, rng), models, [])
        assert res.outcome in ("recognized", "new_room")
        if res.outcome == "recognized":
            truth = here  # room 1's frame is the world frame here
            dt, dr = res.pose.distance_to(truth)
            assert dt < 0.3 and dr < math.radians(3)
        else:
            founded = (here, res.new_edge)
            break
        hyps = list(res.hypotheses)
        prev = here
    assert founded is not None, "the robot never left the first room's model"
    here, edge = founded
    assert edge is not None and edge.a == 1 and edge.b == -1
    dt, dr = edge.a_from_b.distance_to(here)
    assert dt < 0.1 and dr < math.radians(1.0)


def test_overlapping_neighbours_linked_by_the_map_are_not_rivals(world):
    rng = np.random.default_rng(2)
    a = RoomModel.from_points(view(world, at(10.0), rng))
    b = RoomModel.from_points(view(world, at(14.0), rng))
    edges = [tr.EdgeTransform(1, 2, at(10.0).inverse() @ at(14.0))]
    hyps = [tr.Hypothesis(1, Pose2.identity(), 1.0, True, 0.9)]  # at world x = 10: its origin
    here = at(12.0)
    res = _step(hyps, odometry(at(10.0), here), view(world, here, rng), {1: a, 2: b}, edges)
    assert res.outcome == "recognized"
    truth = (at(10.0) if res.room_id == 1 else at(14.0)).inverse() @ here
    assert res.pose.distance_to(truth)[0] < 0.3
    assert tr.same_place(
        edges,
        tr.Hypothesis(1, at(10.0).inverse() @ here, 1, True),
        tr.Hypothesis(2, at(14.0).inverse() @ here, 1, True),
    )


def test_a_false_fix_is_overruled_within_five_scans(world):
    rng = np.random.default_rng(4)
    model = RoomModel.from_points(
        np.concatenate([at(x).apply(view(world, at(x), rng)) for x in (10.0, 14.0, 18.0)])
    )
    # the robot believes it is 6 m further along than it is
    hyps = [tr.Hypothesis(1, at(16.0), 1.0, True, 0.9)]
    models = {1: model}
    edges: list[tr.EdgeTransform] = []
    prev = at(10.0)
    right = False
    next_id = 2
    world_from_room = {1: Pose2.identity()}
    for k, x in enumerate((12.0, 14.0, 16.0, 18.0, 20.0)):
        here = at(x)
        pts = view(world, here, rng)
        res = _step(hyps, odometry(prev, here), pts, models, edges, serial=k)
        if res.outcome == "new_room":
            models[next_id] = RoomModel.from_points(pts)
            world_from_room[next_id] = here
            hyps = [tr.Hypothesis(next_id, Pose2.identity(), 1.0, True, 1.0)]
            next_id += 1
        else:
            hyps = list(res.hypotheses)
        if res.outcome == "recognized":
            truth = world_from_room[res.room_id].inverse() @ here
            dt, dr = res.pose.distance_to(truth)
            if dt < 0.5 and dr < math.radians(5):
                right = True
                break
        prev = here
    assert right


def test_a_lost_robot_keeps_its_scans_pending_until_the_next_confirm_them(world):
    rng = np.random.default_rng(5)
    model = RoomModel.from_points(
        np.concatenate(
            [at(x).apply(view(world, at(x), rng)) for x in (16.0, 20.0, 24.0, 28.0, 32.0)]
        )
    )
    prev = at(18.0)
    res = _step([], None, view(world, prev, rng), {1: model}, [], serial=1)
    # answered (ambiguous, or recognized when one place fits), but nothing merged yet
    assert res.outcome in ("ambiguous", "recognized") and res.pending
    assert res.merge_now is False
    pending = {1: res.pending}
    for k, x in enumerate((20.0, 22.0, 24.0, 26.0), start=2):
        here = at(x)
        res = _step(
            list(res.hypotheses),
            odometry(prev, here),
            view(world, here, rng),
            {1: model},
            [],
            serial=k,
        )
        if res.outcome == "recognized" and res.merge_now:
            break
        pending[k] = res.pending
        prev = here
    assert res.outcome == "recognized" and res.confirm is not None
    assert res.pose.distance_to(here)[0] < 0.3
    # every pending scan of the confirmed hypothesis lies where its view was taken
    mine = [(k, p) for k, ps in pending.items() for p in ps if p[0] == res.confirm.lineage]
    assert mine
    for k, (_, room, pose) in mine:
        assert room == 1 and pose.distance_to(at(18.0 + 2.0 * (k - 1)))[0] < 0.5


def test_a_refuted_hypothesis_leaves_its_scan_unapplied(world):
    rng = np.random.default_rng(6)
    model = RoomModel.from_points(view(world, at(20.0), rng))
    # an unconfirmed hypothesis at the wrong place: the next scan's motion refutes it
    hyps = [tr.Hypothesis(1, at(30.0), 0.8, False, 0.8, 1, lineage=5)]
    here = at(22.0)
    res = _step(hyps, odometry(at(20.0), here), view(world, here, rng), {1: model}, [], serial=9)
    assert res.confirm is None or res.confirm.lineage != 5


def test_path_transform_composes_edges():
    edges = [
        tr.EdgeTransform(1, 2, Pose2(2.0, 0.0, math.pi / 2)),
        tr.EdgeTransform(3, 2, Pose2(0.0, 1.0, 0.0)),
    ]
    found = tr.path_transform(edges, 1, 3)
    assert found is not None
    three_from_one, length = found
    one_from_three = Pose2(2.0, 0.0, math.pi / 2) @ Pose2(0.0, 1.0, 0.0).inverse()
    dt, dr = three_from_one.distance_to(one_from_three.inverse())
    assert dt < 1e-9 and dr < 1e-9 and length == pytest.approx(3.0)
    assert tr.path_transform(edges, 1, 4) is None


def _walk(hyps, models, edges, frames, world, rng, xs, start):
    """A robot walking the corridor from ``start`` through ``xs`` with odometry, the caller's
    part played here: rooms founded where the tracker says, hypotheses carried. Yields
    ``(here, result)`` for every scan."""
    prev = at(start)
    for k, x in enumerate(xs):
        here = at(float(x))
        pts = view(world, here, rng)
        res = _step(hyps, odometry(prev, here), pts, models, edges, serial=k + 1)
        hyps = list(res.hypotheses)
        new_id = max(models) + 1
        if res.outcome == "new_room" or res.found:
            models[new_id] = RoomModel.from_points(pts)
            frames[new_id] = here
            hyps = [replace(h, room_id=new_id) if h.room_id == -1 else h for h in hyps]
        if res.new_edge is not None:
            b = new_id if res.new_edge.b == -1 else res.new_edge.b
            edges.append(replace(res.new_edge, b=b))
        yield here, res, hyps
        prev = here


def test_a_known_room_the_map_does_not_link_is_recognized_once_two_scans_agree(world):
    rng = np.random.default_rng(9)
    # room 1 models the corridor from 18 m to 44 m; the robot is tracked in room 2, founded
    # at 10 m, which the map does not link to room 1
    known = RoomModel.from_points(np.concatenate(
        [at(x).apply(view(world, at(x), rng)) for x in (26.0, 30.0, 34.0, 38.0)]))
    models = {1: known, 2: RoomModel.from_points(view(world, at(10.0), rng))}
    frames = {1: Pose2.identity(), 2: at(10.0)}
    edges: list[tr.EdgeTransform] = []
    hyps = [tr.Hypothesis(2, Pose2.identity(), 1.0, True, 1.0)]  # at 10 m: its origin
    pinned_once = False
    walk = _walk(hyps, models, edges, frames, world, rng, np.arange(12.0, 40.0, 2.0), 10.0)
    for here, res, carried in walk:
        if res.outcome == "recognized" and res.room_id == 1:
            assert pinned_once, "recognized in the unlinked room on its first sight"
            assert res.reason == "closure" and res.merge_now
            assert res.pose.distance_to(here)[0] < 0.3
            edge = res.new_edge
            assert edge is not None and edge.b == 1
            truth = frames[edge.a].inverse() @ frames[1]
            dt, dr = edge.a_from_b.distance_to(truth)
            assert dt < 0.1 and dr < math.radians(1.0)
            return
        if res.outcome == "recognized":  # where it is tracked: right
            assert res.pose.distance_to(frames[res.room_id].inverse() @ here)[0] < 0.3
        pinned_once |= any(h.room_id == 1 and not h.confirmed for h in carried)
    pytest.fail("the robot never came back into room 1")


def test_a_lost_robot_whose_places_all_fall_short_searches_on(world):
    rng = np.random.default_rng(10)
    area = np.concatenate([at(x).apply(view(world, at(x), rng)) for x in (16.0, 20.0, 24.0)])
    # room 1 holds one wall of the place (its frame: the world's), room 2 all of it (its
    # frame: the world's at 20 m); the lost robot's first search saw room 1 only
    models = {
        1: RoomModel.from_points(area[area[:, 1] < 0.0]),
        2: RoomModel.from_points(at(20.0).inverse().apply(area)),
    }
    hyps = [tr.Hypothesis(1, at(18.0), 0.5, False, 0.5, 1, lineage=7)]
    prev = at(18.0)
    for k, x in enumerate((19.0, 20.0, 21.0), start=1):
        here = at(x)
        res = _step(hyps, odometry(prev, here), view(world, here, rng), models, [], serial=k)
        assert not (res.outcome == "recognized" and res.room_id == 1)
        if res.outcome == "recognized":
            assert res.room_id == 2 and res.confirm is not None
            assert res.pose.distance_to(at(20.0).inverse() @ here)[0] < 0.3
            return
        assert any(h.room_id == 1 for h in res.hypotheses), "a place the motion explains"
        hyps, prev = list(res.hypotheses), here
    pytest.fail("the place the robot is in never joined its hypotheses")


def test_scan_motion_recovers_the_motion_between_two_views(world):
    rng = np.random.default_rng(11)
    a, b = Pose2(10.0, 0.1, 0.05), Pose2(11.8, 0.4, 0.12)
    first = tr.scan_model(view(world, a, rng))
    second = tr.scan_model(view(world, b, rng))
    motion = tr.scan_motion(first, second, dt_s=2.0)
    assert motion is not None and motion.source == "scan"
    dt, dr = motion.delta.distance_to(a.inverse() @ b)
    assert dt < 0.1 and dr < math.radians(1.0)


def test_a_lost_robots_hypotheses_each_start_a_line_of_their_own(world):
    rng = np.random.default_rng(12)
    model = RoomModel.from_points(np.concatenate(
        [at(x).apply(view(world, at(x), rng)) for x in (16.0, 20.0, 24.0, 28.0)]))
    few = view(world, at(20.0), rng)[::6]  # a sparse view: several places fit it
    res = _step([], None, few, {1: model}, [], serial=3)
    lineages = [h.lineage for h in res.hypotheses]
    assert len(set(lineages)) == len(lineages)
    assert all(3 * tr.LINEAGES_PER_SCAN <= n < 4 * tr.LINEAGES_PER_SCAN for n in lineages)


def test_a_lost_robot_searches_every_room_again_only_after_its_confirmation_step(world):
    rng = np.random.default_rng(13)
    seen = view(world, at(20.0), rng)
    # two places look the same: what the robot sees at 20 m, and a copy of it 30 m on
    twins = np.concatenate([at(20.0).apply(seen), at(50.0).apply(seen)])
    models = {1: RoomModel.from_points(twins)}
    hyps = [
        tr.Hypothesis(1, at(20.0), 0.9, False, 0.9, 1, lineage=1),
        tr.Hypothesis(1, at(50.0), 0.9, False, 0.9, 1, lineage=2),
    ]
    prev = at(20.0)
    confirm_scans = tr.DEFAULT_TRACKING.confirm_scans
    for k in range(1, confirm_scans):
        here = at(20.0 + 0.4 * k)
        pts = view(twins, here, rng)
        res = tr.step(hyps, odometry(prev, here), pts, models, [], serial=k)
        if k < confirm_scans - 1:
            # both places still fit and may yet be told apart: no search of every room yet
            assert res is not None and res.outcome == "ambiguous"
            assert {h.lineage for h in res.hypotheses} == {1, 2}
            hyps, prev = list(res.hypotheses), here
        else:
            # the confirmation step left both: now the search of every room goes on
            assert res is None
            searched = tr.step(
                hyps,
                odometry(prev, here),
                pts,
                models,
                [],
                serial=k,
                global_decision=decide(models, pts, 0.7),
            )
            assert searched is not None and searched.outcome == "ambiguous"


def bare_corridor(rng: np.random.Generator, *, side_at_m: float | None) -> np.ndarray:
    """Two plain walls 3 m apart, 10 points a metre at random, as one look of a laser
    samples them (each look its own points); with ``side_at_m``, a side corridor 2 m wide
    opens there, the only thing that tells where along the corridor a look was taken."""
    xs = np.sort(rng.uniform(0.0, LENGTH_M, int(10 * LENGTH_M)))
    parts = [np.column_stack((xs, np.full(len(xs), -1.5)))]
    if side_at_m is None:
        parts.append(np.column_stack((xs, np.full(len(xs), 1.5))))
    else:
        upper = xs[np.abs(xs - side_at_m) > 1.0]
        ys = rng.uniform(1.5, 4.5, (2, 30))
        parts += [
            np.column_stack((upper, np.full(len(upper), 1.5))),
            np.column_stack((np.full(30, side_at_m - 1.0), ys[0])),
            np.column_stack((np.full(30, side_at_m + 1.0), ys[1])),
        ]
    walls = np.concatenate(parts)
    return walls + rng.normal(0.0, 0.02, walls.shape)


def test_a_corridor_that_slides_is_pinned_where_a_side_corridor_opens():
    rng = np.random.default_rng(20)
    previous = tr.scan_model(view(bare_corridor(rng, side_at_m=21.0), at(18.0), rng))
    here = tr.scan_model(view(bare_corridor(rng, side_at_m=21.0), at(20.0), rng))
    # the share cannot tell: every motion along the corridor matches the walls
    slid = Pose2(0.5, 0.0, 0.0)
    pinned = tr.pin_slide(previous, here, slid, (1.0, 0.0), bound_m=4.0)
    assert pinned is not None
    assert pinned.distance_to(at(2.0))[0] < 0.15


def test_a_bare_corridor_beyond_the_lasers_reach_is_a_slide_not_a_guess():
    rng = np.random.default_rng(21)
    previous = tr.scan_model(view(bare_corridor(rng, side_at_m=None), at(18.0), rng))
    here = tr.scan_model(view(bare_corridor(rng, side_at_m=None), at(20.0), rng))
    # slid back onto the last scan, the new one overlaps it best: only the cells each scan
    # could have seen tell, and they tell nothing
    assert tr.pin_slide(previous, here, Pose2(0.5, 0.0, 0.0), (1.0, 0.0), bound_m=4.0) is None
    motion = tr.scan_motion(previous, here, dt_s=2.0)
    assert motion is None or motion.source == "slide"
    if motion is not None:
        assert motion.axis is not None and abs(motion.axis[1]) < 0.1  # along the walls
        assert abs(motion.delta.y) < 0.2 and abs(motion.delta.theta) < math.radians(2.0)


def test_a_place_that_joined_later_is_not_outlived_by_the_scans_before_it():
    old = tr.Hypothesis(1, at(5.0), 3.8, False, 0.8, scans=5)
    fresh = tr.Hypothesis(2, at(9.0), 0.8, False, 0.8, scans=1)
    aged = tr.Hypothesis(3, at(9.0), 2.0, False, 0.4, scans=5)
    assert tr._lead(old, fresh) < tr.DEFAULT_TRACKING.confirm_margin
    assert tr._lead(old, aged) >= tr.DEFAULT_TRACKING.confirm_margin


def test_a_lost_robot_left_alone_in_a_corridor_that_slides_is_not_confirmed():
    rng = np.random.default_rng(22)
    xs = np.arange(10.0, 42.0, 4.0)
    looks = [at(x).apply(view(bare_corridor(rng, side_at_m=None), at(x), rng)) for x in xs]
    model = RoomModel.from_points(np.concatenate(looks))
    # the one place the search kept is 5 m along the corridor from the truth (18 m)
    hyps = [tr.Hypothesis(1, at(23.0), 0.8, False, 0.8, 1, lineage=9)]
    here = at(20.0)
    seen = view(bare_corridor(rng, side_at_m=None), here, rng)
    res = _step(hyps, odometry(at(18.0), here), seen, {1: model}, [], serial=2)
    assert res.outcome != "recognized"


def _one_place_fits(share: float, n_cells: int) -> Decision:
    """A search of every room that recognized one place, at ``share`` of ``n_cells``."""
    m = Match(Pose2(1.6, 3.3, 1.7), share, round(share * n_cells), n_cells, 0.01)
    return Decision("recognized", 8, m, (Candidate(8, m),), fits=(Candidate(8, m),))


@pytest.mark.parametrize(("share", "n_cells"), [(0.72, 160), (0.73, 100)])
def test_a_lost_robots_first_view_near_the_threshold_waits_for_the_next(
    world, share, n_cells
):
    # the share is within one standard error (sqrt(p (1 - p) / N), 0.036 and 0.044) of
    # the 0.70 threshold: one view does not tell this place from one not in the map yet
    seen = view(world, at(20.0), np.random.default_rng(23))
    res = tr.step([], None, seen, {}, [], global_decision=_one_place_fits(share, n_cells))
    assert res is not None and res.outcome == "ambiguous" and res.lost
    assert [(h.room_id, h.confirmed) for h in res.hypotheses] == [(8, False)]
    assert [room for _, room, _ in res.pending] == [8], "its scan waits for the next"


def test_a_lost_robots_first_view_clear_of_the_threshold_is_recognized_pending(world):
    # 0.80 of 160 cells: two standard errors (0.032 each) above the threshold
    seen = view(world, at(20.0), np.random.default_rng(24))
    res = tr.step([], None, seen, {}, [], global_decision=_one_place_fits(0.80, 160))
    assert res is not None and res.outcome == "recognized" and res.room_id == 8 and res.lost
    assert not res.merge_now and res.confirm is None
    assert [room for _, room, _ in res.pending] == [8], "the model waits for the next scan"
