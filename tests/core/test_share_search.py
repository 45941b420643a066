"""The share search of ``match``: the matched share it reports against a brute-force optimum.

Sparse, noisy views as in the memo's Room 914: rooms of 20-40 vertical features, stereo-like
depth error growing with the square of range (0.1 m near, 0.5 m at 6 m), blind spots and a
few hallucinations. The reference is a brute-force search of the poses within 0.6 m / 6 deg
of the true one on a 0.02 m / 0.2 deg lattice, counting what ``match`` counts (data cells
with a model point closer than the match radius), computed here with numpy alone.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from roomrec_core import Pose2, RoomModel, match
from roomrec_core.fit import build_lookup, fit_quality, maximize_share, model_lookup, share_optimum
from roomrec_core.geometry import wrap_angle
from roomrec_core.grid import occupied_cells
from roomrec_core.sim import make_room, random_pose_in, scan

STEREO_NOISE = {"range_noise_m": 0.4 / 36.0, "range_noise_base_m": 0.1}
RADIUS_M = 0.3


def _sparse_pairs(seed: int, n: int) -> list[tuple[RoomModel, np.ndarray, Pose2]]:
    """``n`` (model, data cells, true model_from_data) pairs of sparse rooms (20-40
    features), both views with stereo noise, blind spots (10 %) and hallucinations."""
    rng = np.random.default_rng(seed)
    out: list[tuple[RoomModel, np.ndarray, Pose2]] = []
    while len(out) < n:
        room = make_room(
            rng,
            width_m=float(rng.uniform(6.0, 8.0)),
            depth_m=float(rng.uniform(5.0, 7.0)),
            n_doors=1,
            n_windows=1,
            n_shelves=1,
            n_furniture=1,
            wall_clusters_per_m=0.12,
            wall_edges_per_m=0.2,
        )
        if not 20 <= len(room.features) <= 40:
            continue
        a, b = random_pose_in(room, rng), random_pose_in(room, rng)
        model = RoomModel.from_points(scan(room, a, rng, **STEREO_NOISE))
        data = occupied_cells(scan(room, b, rng, **STEREO_NOISE), cell_size_m=model.cell_size_m)
        out.append((model, data, a.inverse() @ b))
    return out


def _brute_force_share(
    model_xy: np.ndarray,
    data_xy: np.ndarray,
    truth: Pose2,
    *,
    half_m: float = 0.6,
    half_rad: float = math.radians(6.0),
    step_m: float = 0.02,
    step_rad: float = math.radians(0.2),
) -> float:
    """The largest share of data points within ``RADIUS_M`` of a model point over the
    lattice of poses around ``truth``."""
    offsets = np.arange(-half_m, half_m + 1e-9, step_m)
    lx, ly = (g.ravel() for g in np.meshgrid(offsets, offsets, indexing="ij"))
    best = 0
    for theta in truth.theta + np.arange(-half_rad, half_rad + 1e-12, step_rad):
        c, s = math.cos(theta), math.sin(theta)
        moved = data_xy @ np.array([[c, s], [-s, c]]) + [truth.x, truth.y]
        # a data point i matches model point j at translation t when |t - (p_j - q_i)| < r
        need = model_xy[None, :, :] - moved[:, None, :]
        ii, jj = np.nonzero(np.all(np.abs(need) < half_m + RADIUS_M, axis=2))
        if len(ii) == 0:
            continue
        cx, cy = need[ii, jj, 0], need[ii, jj, 1]
        hit = (lx[:, None] - cx) ** 2 + (ly[:, None] - cy) ** 2 < RADIUS_M**2
        firsts = np.flatnonzero(np.r_[True, ii[1:] != ii[:-1]])
        best = max(best, int(np.logical_or.reduceat(hit, firsts, axis=1).sum(axis=1).max()))
    return best / len(data_xy)


def _exact_share(model_xy: np.ndarray, data_xy: np.ndarray, pose: Pose2) -> float:
    """The share of data points within ``RADIUS_M`` of a model point at ``pose``, all pairs."""
    d2 = ((pose.apply(data_xy)[:, None, :] - model_xy[None, :, :]) ** 2).sum(axis=2)
    return float(np.mean(d2.min(axis=1) < RADIUS_M**2))


def _in_reference_box(pose: Pose2, truth: Pose2) -> bool:
    return (
        abs(pose.x - truth.x) <= 0.6
        and abs(pose.y - truth.y) <= 0.6
        and abs(wrap_angle(pose.theta - truth.theta)) <= math.radians(6.0)
    )


def test_match_reaches_the_brute_force_share_on_sparse_noisy_pairs() -> None:
    """Within 0.02 of the reference optimum in at least 95 % of 60 pairs (measured: 57, the
    bar; 58 of 60 pairs of seed 1; the least-squares fit alone: 1), never above it.

    The share ``match`` reports is an exact count at ``share_pose`` (checked here with all
    pairs). The lattice misses optima narrower than its step: where ``share_pose`` lies in
    the reference's box and matches more than the lattice's best (9 of the 60), that pose
    is the box's optimum as far as anyone knows and the reference is its share. Elsewhere
    (3 of the 60) the reference is the lattice's: a share found outside the box may not
    exceed what the true pose's neighbourhood offers.
    """
    gaps = []
    for model, data, truth in _sparse_pairs(seed=0, n=60):
        m = match(model, data)
        assert m is not None
        at = m.share_pose or m.pose
        assert m.matched_fraction == _exact_share(model.points_xy, data, at)
        reference = _brute_force_share(model.points_xy, data, truth)
        if _in_reference_box(at, truth):
            reference = max(reference, m.matched_fraction)
        gaps.append(reference - m.matched_fraction)
    gap = np.asarray(gaps)
    assert np.all(gap >= -1e-9), gap  # never above the optimum of the true neighbourhood
    assert np.mean(gap <= 0.02) >= 0.95, np.sort(gap)


def test_the_share_is_counted_at_share_pose_and_the_pose_keeps_its_own_quality() -> None:
    """The search reports the neighbourhood's share at ``share_pose``, not at the pose (the
    pose of the most matched data is a worse estimate of the pose: the count is flat and
    noisy); the matched model points and variance are the pose's."""
    for model, data, _ in _sparse_pairs(seed=0, n=10):
        m = match(model, data)
        assert m is not None
        q = fit_quality(model_lookup(model), data, m.pose, radius_m=RADIUS_M)
        assert (m.matched_points, m.variance) == (q.matched_model_points, q.variance_m2)
        if m.share_pose is None:
            assert m.matched_fraction == q.matched_fraction
        else:
            assert m.matched_fraction > q.matched_fraction
        # what a merge at the pose is gated on: the share there
        at = m.at_pose()
        assert at.share_pose is None and at.matched_fraction == q.matched_fraction


def test_the_share_search_raises_the_share_of_sparse_noisy_pairs() -> None:
    """The same pairs: ``match`` with the search matches more data than without it, never
    less, at least one data point more in most pairs."""
    gains = []
    for model, data, _ in _sparse_pairs(seed=0, n=30):
        with_search = match(model, data)
        without = match(model, data, maximize_share=False)
        assert with_search is not None and without is not None
        gains.append((with_search.matched_fraction - without.matched_fraction) * len(data))
    assert min(gains) >= 0
    assert np.mean(np.asarray(gains) >= 1) >= 0.5, gains


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    offset=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.05, 0.05)),
)
def test_share_optimum_beats_every_pose_of_its_box_and_reports_an_exact_count(
    seed: int, offset: tuple[float, float, float]
) -> None:
    """No pose of a lattice over the box matches more than the branch and bound's answer
    (its bounds are bounds), which is an exact count, never below the start's."""
    rng = np.random.default_rng(seed)
    model_xy = rng.uniform(0.0, 8.0, size=(40, 2))
    truth = Pose2(1.0, -0.5, 0.3)
    data = truth.inverse().apply(model_xy[:30]) + rng.normal(0.0, 0.15, (30, 2))
    lookup = build_lookup(model_xy, np.ones(len(model_xy)))
    start = truth @ Pose2(*offset)
    half_m, reach_m = 0.6, 6.0
    got, n = share_optimum(
        lookup, data, start, radius_m=RADIUS_M, half_radii=half_m / RADIUS_M, max_boxes=10**6
    )
    assert n >= fit_quality(lookup, data, start, radius_m=RADIUS_M).matched_data_points
    assert n == round(_exact_share(model_xy, data, got) * len(data))
    # the box: the data centroid moved by up to half_m in x and y, turned about it by up to
    # half_m / reach_m
    g = data.mean(axis=0)
    centre = start.apply(g[None, :])[0]
    steps = np.linspace(-1.0, 1.0, 9)
    for dt in steps * half_m / reach_m:
        theta = start.theta + dt
        rot = Pose2(0.0, 0.0, theta).apply(g[None, :])[0]
        for du in steps * half_m:
            for dv in steps * half_m:
                pose = Pose2(centre[0] + du - rot[0], centre[1] + dv - rot[1], theta)
                assert round(_exact_share(model_xy, data, pose) * len(data)) <= n


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    offset=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.05, 0.05)),
)
def test_maximize_share_never_lowers_the_share_and_reports_an_exact_count(
    seed: int, offset: tuple[float, float, float]
) -> None:
    rng = np.random.default_rng(seed)
    model_xy = rng.uniform(0.0, 8.0, size=(40, 2))
    truth = Pose2(1.0, -0.5, 0.3)
    data = truth.inverse().apply(model_xy[:30]) + rng.normal(0.0, 0.15, (30, 2))
    lookup = build_lookup(model_xy, np.ones(len(model_xy)))
    start = truth @ Pose2(*offset)
    before = fit_quality(lookup, data, start, radius_m=RADIUS_M).matched_data_points
    got = maximize_share(lookup, data, start, radius_m=RADIUS_M)
    after = fit_quality(lookup, data, got, radius_m=RADIUS_M).matched_data_points
    assert after >= before
    # the kernel's count is the exact one: brute force over all pairs at the returned pose
    moved = got.apply(data)
    d2 = ((moved[:, None, :] - model_xy[None, :, :]) ** 2).sum(axis=2)
    assert after == int(np.sum(d2.min(axis=1) < RADIUS_M**2))
