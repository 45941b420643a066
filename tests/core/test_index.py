"""The lost-mode index keeps the true room among the few it hands to the full fit."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomrec_core.geometry import Pose2
from roomrec_core.index import (
    IndexConfig,
    RoomIndex,
    _spectrum,
    index_for,
    pair_histogram,
    prerank,
)
from roomrec_core.model import RoomModel
from roomrec_core.recognize import match
from roomrec_core.shortlist import HNSW_NEIGHBOURS, DescriptorSearch, invariant_descriptor
from roomrec_core.sim import make_building, random_pose_in, scan
from roomrec_eval.truth import is_wrong

N_ROOMS = 24


@pytest.fixture(scope="module")
def building() -> tuple[dict[int, RoomModel], list[tuple[int, np.ndarray, Pose2]]]:
    """Room models from one scan each, and queries: (room id, data, model_from_data)."""
    rng = np.random.default_rng(7)
    rooms = make_building(rng, N_ROOMS)
    models: dict[int, RoomModel] = {}
    poses: dict[int, Pose2] = {}
    for i, room in enumerate(rooms):
        poses[100 + i] = random_pose_in(room, rng)
        models[100 + i] = RoomModel.from_points(scan(room, poses[100 + i], rng))
    queries = []
    for i in range(N_ROOMS):
        room = rooms[i]
        pose = random_pose_in(room, rng)
        queries.append((100 + i, scan(room, pose, rng), poses[100 + i].inverse() @ pose))
    return models, queries


def test_true_room_is_kept_whenever_the_full_fit_recognizes_it(building) -> None:
    models, queries = building
    recognizable = kept = 0
    for room_id, data, truth in queries:
        m = match(models[room_id], data)
        if m is None or m.matched_fraction < 0.7:
            continue
        if is_wrong(m.pose, truth):
            continue
        recognizable += 1
        kept += room_id in prerank(models, data, keep=4)
    assert recognizable >= N_ROOMS // 2
    assert kept == recognizable


def test_ranking_ignores_the_pose_of_the_data(building) -> None:
    models, queries = building
    moved = Pose2(3.7, -12.0, 2.1)
    firsts = 0
    for room_id, data, _ in queries[:12]:
        if prerank(models, data, keep=3)[0] != room_id:
            continue  # a view that matches no room well: the order of the rest is noise
        firsts += 1
        assert prerank(models, moved.apply(data), keep=3)[0] == room_id
    assert firsts >= 6


def test_shape_scores_are_invariant_and_estimate_the_rotation(building) -> None:
    models, queries = building
    index = RoomIndex(models)
    column = {rid: n for n, rid in enumerate(models)}
    for room_id, data, truth in queries[:8]:
        score, theta = index.shape_scores(data)
        moved = Pose2(-5.0, 2.5, 0.7)
        score_moved, theta_moved = index.shape_scores(moved.apply(data))
        np.testing.assert_allclose(score_moved, score, atol=0.03)
        # model_from_moved = model_from_data @ data_from_moved rotates by -0.7 more
        n = column[room_id]
        for got, want in ((theta[n], truth.theta), (theta_moved[n], truth.theta - 0.7)):
            err = (got - want) % math.pi
            if score[n] > 0.5:
                assert min(err, math.pi - err) < math.radians(4)


def test_pair_histogram_does_not_change_under_translation_and_counts_pairs() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 6, (40, 2))
    cfg = IndexConfig()
    h = pair_histogram(pts, config=cfg)
    np.testing.assert_allclose(pair_histogram(pts + [10.0, -4.0], config=cfg), h, atol=1e-9)
    d = np.hypot(*(pts[:, None] - pts[None]).T)[np.triu_indices(40, 1)]
    in_range = np.count_nonzero((d >= cfg.min_pair_m) & (d < cfg.max_pair_m))
    assert h.sum() == pytest.approx(in_range)
    # a quarter turn shifts the directions (taken modulo pi) by half the bins
    quarter = Pose2(0.0, 0.0, math.pi / 2).apply(pts)
    np.testing.assert_allclose(
        pair_histogram(quarter, config=cfg), np.roll(h, cfg.angle_bins // 2, axis=1), atol=1e-9
    )


@settings(max_examples=15, deadline=None)
@given(st.permutations(list(range(30))))
def test_ranking_does_not_depend_on_point_order(building, order) -> None:
    models, queries = building
    data = queries[3][1][:30]
    assert prerank(models, data[list(order)], keep=5) == prerank(models, data, keep=5)


def test_repeated_calls_reuse_the_index_and_notice_a_changed_model(building) -> None:
    models, queries = building
    room_id, data, _ = queries[0]
    first = prerank(models, data, keep=3)
    assert prerank(dict(models), data, keep=3) == first
    # a new model object under the same id is seen: it is the data itself, so it wins
    changed = dict(models)
    changed[room_id] = RoomModel.from_points(Pose2(1.0, 2.0, 0.3).apply(queries[1][1]))
    assert prerank(changed, queries[1][1], keep=1) == [room_id]


def test_empty_inputs() -> None:
    model = RoomModel.from_points([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]])
    models = {5: model, 2: RoomModel.from_points(np.empty((0, 2))), 9: model}
    assert prerank({}, [[0.0, 1.0], [2.0, 3.0]], keep=4) == []
    assert prerank(models, [[0.0, 1.0], [2.0, 3.0]], keep=0) == []
    assert prerank(models, np.empty((0, 2)), keep=2) == [5, 2]
    # the empty model matches nothing and is left out; the two others match all the data
    assert sorted(prerank(models, [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]], keep=10)) == [5, 9]
    keep_all = IndexConfig(min_share=-1.0)
    assert len(prerank(models, [[0.0, 0.0], [3.0, 0.0]], keep=10, config=keep_all)) == 3
    with pytest.raises(ValueError, match="keep"):
        prerank(models, [[0.0, 1.0]], keep=-1)
    with pytest.raises(ValueError, match="shape"):
        prerank(models, [0.0, 1.0, 2.0], keep=1)


def test_config_rejects_bad_options() -> None:
    with pytest.raises(ValueError, match="angle_bins"):
        IndexConfig(angle_bins=7)
    with pytest.raises(ValueError, match="max_pair_m"):
        IndexConfig(min_pair_m=5.0, max_pair_m=1.0)


def test_a_building_votes_its_shortlist_minimum_and_a_campus_a_share_of_its_pool() -> None:
    config = IndexConfig()
    # a building's rooms (the real logs hold up to 249 candidates): the 100 of shortlist_min
    for n_rooms in (100, 249, 333):
        assert config.shortlist_size(n_rooms, keep=8) == min(n_rooms, config.shortlist_min)
    # a campus: stage zero's pool of max(2,000, 10 %) rooms, of which 30 % are voted
    pool = max(config.descriptor_shortlist, math.ceil(config.descriptor_fraction * 100_000))
    assert pool == 10_000
    assert config.shortlist_size(pool, keep=8) == 3_000


def test_estimated_share_is_one_for_a_moved_copy_of_a_model(building) -> None:
    models, _ = building
    index = RoomIndex(models)
    room_id = 107
    moved = Pose2(-2.0, 6.0, -1.2)
    ranked = index.rank_scored(moved.apply(models[room_id].points_xy), keep=3)
    assert ranked[0][0] == room_id
    assert ranked[0][1] == pytest.approx(1.0)
    assert all(share <= 1.0 for _, share in ranked)


def _sorted_ranking(index: RoomIndex, data: np.ndarray) -> list[tuple[int, float]]:
    return sorted(index.rank_scored(data, keep=30), key=lambda r: (-r[1], r[0]))


def test_descriptor_stage_keeps_the_true_room_when_the_full_fit_recognizes_it(building) -> None:
    models, queries = building
    few = IndexConfig(descriptor_shortlist=8)  # stage zero on: 8 of the 24 rooms go on
    index = RoomIndex(models, config=few)
    recognizable = kept = 0
    for room_id, data, truth in queries:
        m = match(models[room_id], data)
        if m is None or m.matched_fraction < 0.7 or is_wrong(m.pose, truth):
            continue
        recognizable += 1
        shortlist = index.descriptor_shortlist(data)
        assert len(shortlist) == 8
        kept += room_id in shortlist
    assert recognizable >= N_ROOMS // 2
    assert kept == recognizable


def test_updating_in_place_equals_building_afresh(building) -> None:
    models, queries = building
    ids = list(models)
    few = IndexConfig(descriptor_shortlist=10)
    index = RoomIndex({i: models[i] for i in ids[:10]}, config=few)
    for i in ids[10:]:
        index.add(i, models[i])
    for i in ids[:4]:
        index.remove(i)
    # a changed model replaces the old one under the same id
    changed = RoomModel.from_points(models[ids[20]].points_xy[::2])
    index.add(ids[20], changed)
    final = {i: models[i] for i in ids[4:]} | {ids[20]: changed}
    fresh = RoomIndex(final, config=few)
    assert len(index) == len(fresh) == len(final)
    assert sorted(index.room_ids.tolist()) == sorted(final)
    assert index.holds(final) and index.changes(final) == 0
    for _, data, _ in queries[:8]:
        assert sorted(index.descriptor_shortlist(data)) == sorted(fresh.descriptor_shortlist(data))
        got, want = _sorted_ranking(index, data), _sorted_ranking(fresh, data)
        assert [r for r, _ in got] == [r for r, _ in want]
        np.testing.assert_allclose([s for _, s in got], [s for _, s in want], atol=1e-9)
    # update() reaches the same state from any other set, touching only what differs
    assert index.update(models) == 4 + 1
    assert index.holds(models)


def test_prerank_reuses_its_index_for_a_set_that_differs_by_a_few_rooms(building) -> None:
    models, queries = building
    index = index_for(models)
    fewer = {i: m for i, m in models.items() if i != 105}
    assert index_for(fewer) is index
    assert 105 not in index.room_ids
    room_id, data, _ = queries[3]
    assert prerank(fewer, data, keep=4) == index.rank(data, keep=4)


def test_index_memory_per_room_is_bounded_by_its_parts(building) -> None:
    models, _ = building
    cfg = IndexConfig()
    RoomIndex(dict(list(models.items())[:2]), config=cfg).rank([[0, 0], [1, 2]], keep=1)  # warm
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    index = RoomIndex(models, config=cfg)
    traced = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    n_k = cfg.angle_bins // 2 + 1
    spectrum = n_k * 2 * cfg.radial_bins * 4  # float32
    descriptor = cfg.descriptor_frequencies * ((cfg.radial_bins + 1) // 2) * 4
    links = HNSW_NEIGHBOURS * 2 * 4
    per_room = descriptor + links + 16 + 120  # graph vectors and links, ids, slot map
    # spectra are allocated for at most twice the rooms held (at least 64)
    bound = max(64, 2 * len(models)) * spectrum + len(models) * per_room
    assert index.nbytes <= bound
    # and so does what Python allocated for it (faiss allocates its graph apart), with a
    # few kB of Python objects: the points are the models' own arrays, not copies
    assert traced <= bound + 32_000


def test_a_new_model_costs_its_points_and_little_more() -> None:
    rng = np.random.default_rng(3)
    clouds = [rng.uniform(0.0, 12.0, size=(160, 2)) for _ in range(200)]
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    models = [RoomModel.from_points(c) for c in clouds]
    used = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    points = sum(m.points_xy.nbytes for m in models)
    # weights, sightings and times of a new model are one value each (a broadcast)
    assert used <= points + len(models) * 1200
    m = models[0]
    assert np.array_equal(m.weights, np.ones(len(m)))
    assert np.ascontiguousarray(m.sightings).flags.c_contiguous


@settings(max_examples=25, deadline=None)
@given(
    theta=st.floats(-math.pi, math.pi),
    shift=st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)),
)
def test_descriptor_does_not_change_when_the_points_move(theta, shift) -> None:
    rng = np.random.default_rng(11)
    pts = rng.uniform(0.0, 8.0, size=(60, 2))
    cfg = IndexConfig()
    desc = invariant_descriptor(
        _spectrum(pts, cfg), frequencies=cfg.descriptor_frequencies, angle_bins=cfg.angle_bins
    )
    moved = Pose2(shift[0], shift[1], theta).apply(pts)
    got = invariant_descriptor(
        _spectrum(moved, cfg), frequencies=cfg.descriptor_frequencies, angle_bins=cfg.angle_bins
    )
    # soft binning blurs a rotation by a fraction of a bin a little
    assert float(desc @ got) > 0.98
    assert float(np.linalg.norm(got)) == pytest.approx(1.0, abs=1e-5)


def test_descriptor_search_forgets_dropped_slots_and_compacts() -> None:
    rng = np.random.default_rng(5)
    vectors = rng.normal(size=(3000, 16)).astype(np.float32)
    vectors /= np.linalg.norm(vectors, axis=1, keepdims=True)
    search = DescriptorSearch(16)
    search.put(np.arange(3000), vectors)
    assert search.search(vectors[7], 1).tolist() == [7]
    search.drop(np.arange(0, 3000, 2))  # half dead: not yet compacted
    assert len(search) == 1500
    found = search.search(vectors[9], 50)
    assert found[0] == 9 and len(found) == 50 and not np.any(found % 2 == 0)
    search.drop(np.arange(1, 2999, 2))  # only slot 2999 left: rebuilt from the live
    assert search.search(vectors[8], 5).tolist() == [2999]
    search.put(np.array([2999]), vectors[:1])  # replaced under the same slot
    assert search.search(vectors[0], 5).tolist() == [2999]


def test_an_equal_model_read_again_keeps_its_entry(building) -> None:
    models, queries = building
    index = RoomIndex(models)
    again = {i: RoomModel(m.points_xy.copy(), m.weights) for i, m in models.items()}
    assert index.update(again) == 0
    assert index.holds(again)
    _, data, _ = queries[0]
    assert index.rank(data, keep=4) == RoomIndex(again).rank(data, keep=4)


def test_the_index_of_the_same_models_is_found_without_recomputing() -> None:
    rng = np.random.default_rng(11)
    models = {i: RoomModel.from_points(rng.uniform(0.0, 8.0, size=(60, 2))) for i in range(12)}
    index = index_for(models)
    assert index.is_last(models) and index_for(dict(models)) is index
    changed = dict(models)
    changed[3] = RoomModel.from_points(models[3].points_xy + 0.5)  # another model object
    assert not index.is_last(changed)
    assert index_for(changed).holds(changed)
    assert not index.is_last({k: models[k] for k in reversed(models)})  # same rooms, reordered
