"""Hough line groups and the initial alignments, with known answers."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from roomrec_core import Pose2
from roomrec_core.align import (
    hough_lines,
    line_pair_guesses,
    rotation_candidates,
    translation_vote_guesses,
)


def _l_shaped_room() -> np.ndarray:
    """Two long walls meeting at a corner (y = 0 and x = 0) and a few scattered points."""
    xs = np.arange(0.0, 6.01, 0.4)
    ys = np.arange(0.4, 4.01, 0.4)
    clutter = np.array([[2.1, 1.7], [3.3, 2.9], [1.2, 3.1], [4.4, 1.1]])
    return np.concatenate(
        (
            np.column_stack((xs, np.zeros_like(xs))),
            np.column_stack((np.zeros_like(ys), ys)),
            clutter,
        )
    )


def _close(poses: np.ndarray, truth: Pose2, *, tol_m: float, tol_rad: float) -> np.ndarray:
    dt = np.hypot(poses[:, 0] - truth.x, poses[:, 1] - truth.y)
    dr = np.abs(np.angle(np.exp(1j * (poses[:, 2] - truth.theta))))
    return (dt < tol_m) & (dr < tol_rad)


def test_hough_finds_the_two_walls_first() -> None:
    lines = hough_lines(_l_shaped_room(), n_lines=4)
    assert len(lines) >= 2
    first_two = sorted(lines.angle_rad[:2] % math.pi)
    assert_allclose(first_two, [0.0, math.pi / 2], atol=math.radians(1.0))


def test_hough_lines_do_not_depend_on_point_order() -> None:
    pts = _l_shaped_room()
    perm = np.random.default_rng(1).permutation(len(pts))
    a, b = hough_lines(pts), hough_lines(pts[perm])
    assert_allclose(a.angle_rad, b.angle_rad, atol=1e-9)
    assert_allclose(a.anchor_xy, b.anchor_xy, atol=1e-9)


def test_line_pair_alignments_contain_the_true_transform() -> None:
    model = _l_shaped_room()
    truth = Pose2(0.8, -1.1, 2.5)  # data frame in the model frame
    data = truth.inverse().apply(model)
    poses, right_angle_err = line_pair_guesses(hough_lines(model), hough_lines(data))
    assert len(poses) == len(right_angle_err) > 0
    assert _close(poses, truth, tol_m=0.05, tol_rad=math.radians(0.5)).any()
    # both 180-degree choices of each line direction are proposed
    turned = np.mod(poses[:, 2] - truth.theta, 2 * math.pi)
    assert (np.abs(turned - math.pi) < 0.01).any()


def test_votes_recover_the_translation_of_a_known_rotation() -> None:
    model = _l_shaped_room()
    truth = Pose2(-0.6, 1.9, -0.4)
    data = truth.inverse().apply(model)
    rot = rotation_candidates(hough_lines(model), hough_lines(data))
    assert (np.abs(np.angle(np.exp(2j * (rot - truth.theta)))) < math.radians(2.0)).any()
    guesses = translation_vote_guesses(model, data, np.array([truth.theta]))
    assert _close(guesses, truth, tol_m=0.2, tol_rad=1e-9).any()
