"""Weighted least squares and the memo's fit quality, with known answers."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from roomrec_core import Pose2
from roomrec_core.fit import (
    build_lookup,
    count_inliers,
    fit_quality,
    nearest_batch,
    refine_poses,
    weighted_procrustes,
)


def _scatter(rng: np.random.Generator, n: int = 60) -> np.ndarray:
    return rng.uniform(-5.0, 5.0, size=(n, 2))


def test_weighted_procrustes_recovers_a_known_rigid_transform() -> None:
    rng = np.random.default_rng(3)
    src = _scatter(rng)
    truth = Pose2(1.5, -0.7, 0.9)
    dst = truth.apply(src)
    got = weighted_procrustes(src[None], dst[None], rng.uniform(0.5, 2.0, (1, len(src))))[0]
    assert_allclose(got, [truth.x, truth.y, truth.theta], atol=1e-12)


def test_weighted_procrustes_ignores_pairs_with_zero_weight() -> None:
    rng = np.random.default_rng(4)
    src = _scatter(rng)
    truth = Pose2(-0.3, 2.0, -2.5)
    dst = truth.apply(src)
    dst[:10] += 3.0  # outliers...
    w = np.ones((1, len(src)))
    w[0, :10] = 0.0  # ...with no weight
    got = weighted_procrustes(src[None], dst[None], w)[0]
    assert_allclose(got, [truth.x, truth.y, truth.theta], atol=1e-12)


def test_lookup_finds_the_exact_nearest_point_near_the_model() -> None:
    rng = np.random.default_rng(5)
    pts = _scatter(rng, 40)
    lookup = build_lookup(pts, np.ones(len(pts)))
    query = pts + rng.normal(0.0, 0.02, pts.shape)
    idx, dist = nearest_batch(lookup, query[None])
    assert_allclose(idx[0], np.arange(len(pts)))
    assert_allclose(dist[0], np.hypot(*(query - pts).T), atol=1e-12)
    far_idx, far_dist = nearest_batch(lookup, np.array([[[100.0, 100.0]]]))
    assert far_idx[0, 0] == -1 and math.isinf(far_dist[0, 0])


def test_refine_converges_from_a_nearby_guess() -> None:
    rng = np.random.default_rng(6)
    model = _scatter(rng, 80)
    truth = Pose2(0.4, -0.2, 0.15)
    data = truth.inverse().apply(model)
    lookup = build_lookup(model, np.ones(len(model)))
    guess = np.array([[truth.x + 0.15, truth.y - 0.1, truth.theta + 0.03]])
    got = refine_poses(lookup, data, guess)[0]
    assert_allclose(got, [truth.x, truth.y, truth.theta], atol=1e-3)
    assert count_inliers(lookup, data, got[None], radius_m=0.1)[0] == len(data)


def test_fit_quality_reports_the_memo_variance_of_a_known_offset() -> None:
    model = np.array([[x, y] for x in range(6) for y in range(5)], dtype=float)
    lookup = build_lookup(model, np.ones(len(model)))
    data = model[:20] + [0.1, 0.0]  # 20 data points, each 0.1 m from its model point
    q = fit_quality(lookup, data, Pose2(), radius_m=0.3)
    assert q.matched_model_points == 20
    assert q.matched_data_points == 20
    assert q.data_points == 20
    assert_allclose(q.variance_m2, 20 * 0.01 / 19)
    assert q.matched_fraction == 1.0
