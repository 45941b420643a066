"""Weighted least squares and the memo's fit quality, with known answers."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from roomrec_core import Pose2
from roomrec_core.fit import (
    DerivedCache,
    build_lookup,
    count_inliers,
    fit_quality,
    refine_poses,
)
from roomrec_core.model import RoomModel


def _scatter(rng: np.random.Generator, n: int = 60) -> np.ndarray:
    return rng.uniform(-5.0, 5.0, size=(n, 2))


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


def test_derived_cache_holds_at_most_its_byte_budget_and_shares_equal_models() -> None:
    rng = np.random.default_rng(7)
    models = [RoomModel.from_points(_scatter(rng, 40)) for _ in range(30)]
    built: list[int] = []

    def build(m: RoomModel) -> object:
        built.append(id(m))
        return build_lookup(m.points_xy, m.weights)

    one = DerivedCache[object](max_bytes=2**40).get(models[0], build)
    size = sum(a.nbytes for a in vars(one).values() if isinstance(a, np.ndarray))
    cache = DerivedCache[object](max_bytes=5 * size + 5 * 256)
    for m in models:  # every model alive, but only about five structures kept
        cache.get(m, build)
    assert cache.nbytes <= 5 * size + 5 * 256
    assert cache.nbytes >= 4 * size
    n_built = len(built)
    again = RoomModel.from_points(models[-1].points_xy)  # an equal model read afresh
    assert cache.get(again, build) is cache.get(models[-1], build)
    assert len(built) == n_built  # the recent one was not built again
    cache.get(models[0], build)  # the oldest was dropped: built again
    assert len(built) == n_built + 1
