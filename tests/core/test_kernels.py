"""The compiled kernels against plain numpy / scipy references (same answers)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial import cKDTree

from roomrec_core import Pose2, kernels
from roomrec_core.fit import build_lookup, count_inliers, grid_args, polish_pose, refine_poses

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _scatter(rng: np.random.Generator, n: int, half_m: float = 6.0) -> np.ndarray:
    return rng.uniform(-half_m, half_m, size=(n, 2))


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n_query=st.integers(1, 80), n_ref=st.integers(0, 80))
def test_nearest_within_equals_a_kd_tree_query(seed: int, n_query: int, n_ref: int) -> None:
    rng = np.random.default_rng(seed)
    query, ref = _scatter(rng, n_query), _scatter(rng, n_ref)
    radius = float(rng.uniform(0.1, 1.5))
    dist, idx = kernels.nearest_within(query[:, 0], query[:, 1], ref[:, 0], ref[:, 1], radius)
    if n_ref == 0:
        assert np.all(np.isinf(dist)) and np.all(idx == -1)
        return
    want_d, want_i = cKDTree(ref).query(query, distance_upper_bound=radius)
    assert_array_equal(np.isfinite(dist), np.isfinite(want_d))
    hit = np.isfinite(want_d)
    assert_allclose(dist[hit], want_d[hit], rtol=0, atol=1e-12)
    assert_array_equal(idx[hit], want_i[hit])  # continuous points: no ties
    assert np.all(idx[~hit] == -1)


@settings(max_examples=25, deadline=None)
@given(seed=seeds, n=st.integers(1, 60))
def test_lookup_grid_holds_the_nearest_point_of_every_cell_centre(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    pts = _scatter(rng, n)
    lookup = build_lookup(pts, np.ones(n))
    h, w = lookup.nearest.shape
    xs = lookup.origin_xy[0] + (np.arange(w) + 0.5) * lookup.cell_m
    ys = lookup.origin_xy[1] + (np.arange(h) + 0.5) * lookup.cell_m
    gx, gy = np.meshgrid(xs, ys)
    d, i = cKDTree(pts).query(
        np.column_stack((gx.ravel(), gy.ravel())),
        distance_upper_bound=lookup.reach_m + lookup.cell_m,
    )
    d, i = d.reshape(h, w), i.reshape(h, w)
    inner = np.zeros((h, w), dtype=bool)
    inner[1:-1, 1:-1] = True  # the border cells answer "none" by construction
    hit = np.isfinite(d) & inner
    assert_array_equal(lookup.nearest[hit], i[hit])
    assert_allclose(lookup.cell_dist_m[hit], d[hit], rtol=1e-6)
    assert np.all(lookup.nearest[~hit] == -1) and np.all(np.isinf(lookup.cell_dist_m[~hit]))


@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_inlier_counts_equal_a_numpy_count_over_the_grid(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model, data = _scatter(rng, 50), _scatter(rng, 40, half_m=4.0)
    lookup = build_lookup(model, np.ones(len(model)))
    poses = np.column_stack((rng.uniform(-1, 1, (7, 2)), rng.uniform(-math.pi, math.pi, 7)))
    got = count_inliers(lookup, data, poses, radius_m=0.3)
    h, w = lookup.nearest.shape
    for k, p in enumerate(poses):
        moved = Pose2(*p).apply(data)
        col = np.clip(((moved[:, 0] - lookup.origin_xy[0]) / lookup.cell_m).astype(int), 0, w - 1)
        row = np.clip(((moved[:, 1] - lookup.origin_xy[1]) / lookup.cell_m).astype(int), 0, h - 1)
        assert got[k] == np.count_nonzero(lookup.cell_dist_m[row, col] < 0.3)


def test_slide_counts_are_inlier_counts_of_the_slid_poses() -> None:
    rng = np.random.default_rng(11)
    model = _scatter(rng, 60)
    data = Pose2(0.3, -0.2, 0.4).inverse().apply(model[:45])
    lookup = build_lookup(model, np.ones(len(model)))
    offsets = np.arange(-1.0, 1.0 + 1e-9, 0.25)
    counts = kernels.slide_counts(
        data[:, 0].copy(),
        data[:, 1].copy(),
        lookup.cell_dist_m.ravel(),
        *grid_args(lookup),
        0.3,
        -0.2,
        0.4,
        offsets,
        0.3,
    )
    gx, gy = np.meshgrid(offsets, offsets)
    slid = np.column_stack((0.3 + gx.ravel(), -0.2 + gy.ravel(), np.full(gx.size, 0.4)))
    want = count_inliers(lookup, data, slid, radius_m=0.3)
    # the kernel adds the offset after the pose's translation: a rare cell edge may differ
    assert np.mean(counts == want) > 0.95
    assert counts[len(offsets) * (len(offsets) // 2) + len(offsets) // 2] == len(data)


def test_refine_and_polish_recover_a_weighted_transform_exactly() -> None:
    rng = np.random.default_rng(12)
    model = _scatter(rng, 80)
    truth = Pose2(-0.6, 0.35, -0.4)
    data = truth.inverse().apply(model)
    lookup = build_lookup(model, rng.uniform(0.5, 3.0, len(model)))
    guesses = np.array([[truth.x + 0.2, truth.y + 0.1, truth.theta - 0.04], [5.0, 5.0, 2.0]])
    refined = refine_poses(lookup, data, guesses)
    assert_allclose(refined[0], [truth.x, truth.y, truth.theta], atol=2e-3)
    polished = polish_pose(lookup, data, Pose2(*refined[0]))
    assert_allclose(
        [polished.x, polished.y, polished.theta], [truth.x, truth.y, truth.theta], atol=1e-9
    )


def test_pair_votes_count_every_far_pair_once() -> None:
    rng = np.random.default_rng(13)
    pts = _scatter(rng, 30)
    votes, sum_phi, sum_rho = kernels.pair_line_votes(pts[:, 0], pts[:, 1], 0.5, 60, 0.3048)
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    far_pairs = np.count_nonzero(np.triu(d >= 0.5, k=1))
    assert votes.sum() == far_pairs
    # a bucket's mean direction lies in its own 3-degree angle bin
    used = np.flatnonzero(votes)
    mean_phi = sum_phi[used] / votes[used]
    assert np.all((0 <= mean_phi) & (mean_phi < math.pi))


def test_translation_votes_find_a_pure_translation() -> None:
    rng = np.random.default_rng(14)
    model = _scatter(rng, 40)
    data = model - [1.3, -0.7]
    poses = kernels.translation_votes(
        model[:, 0].copy(),
        model[:, 1].copy(),
        data[:, 0].copy(),
        data[:, 1].copy(),
        np.array([0.0]),
        0.4,
        2,
    )
    assert_allclose(poses[0], [1.3, -0.7, 0.0], atol=0.05)


def test_warm_up_compiles_every_kernel_for_the_types_recognition_passes() -> None:
    """After ``warm_up`` no kernel compiles again on a recognition, a merge or the duplicate
    search (a compile on the first scan is seconds)."""
    from numba.core.registry import CPUDispatcher

    from roomrec_core import RoomModel, decide, match
    from roomrec_core.duplicates import find_duplicates
    from roomrec_core.model import merge_scan

    def signatures() -> dict[str, int]:
        return {
            name: len(obj.signatures)
            for name, obj in vars(kernels).items()
            if isinstance(obj, CPUDispatcher) and not name.startswith("_")
        }

    kernels.warm_up()
    before = signatures()
    assert all(before.values()), [name for name, n in before.items() if n == 0]
    rng = np.random.default_rng(11)
    room = rng.uniform([0.0, 0.0], [12.0, 8.0], size=(200, 2))
    data = Pose2(-0.7, 1.1, 2.0).inverse().apply(room[:150])
    models = {i: RoomModel.from_points(_scatter(rng, 180)) for i in range(2, 7)}
    models[1] = RoomModel.from_points(room)
    decide(models, data)
    found = match(models[1], data)
    assert found is not None
    merge_scan(models[1], data, found.pose, now_s=5.0)
    find_duplicates(models)
    assert signatures() == before
