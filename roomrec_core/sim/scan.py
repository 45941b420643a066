"""Simulated 360-degree scans: what a stereo robot sees of a ``SimRoom`` from a pose.

The robot turns in place taking a stereo pair every 20 degrees (55-degree field of
view, as in the memo), so each vertical edge is seen in two or three views, each view
giving its own noisy 3-D segment. What is simulated:

- range limit, occlusion by walls (an L-shaped room hides part of itself) and by
  furniture (the part of an edge below an object's top, in perspective);
- the camera's vertical field of view (a near edge shows only its middle part);
- stereo noise growing with the square of range, a little bearing and tilt noise,
  broken segments;
- errors of omission (blind spots: an edge missed in every view) and of commission
  (hallucinated vertical segments), moved furniture;
- distractor segments the memo's filter must drop: short, slanted, floor, ceiling.

``scan_segments`` returns the raw 3-D segments; ``scan`` filters and projects them
with the memo's filter, giving groundplane points in the scan frame.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from roomrec_core.features import SegmentFilter, project_segments
from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.sim.rooms import Obstacle, SimRoom, VerticalFeature, contains, feature_array

DEFAULT_FILTER = SegmentFilter()
VIEW_STEP_RAD = math.radians(20.0)
VIEW_FOV_RAD = math.radians(55.0)


def visible_spans(
    room: SimRoom,
    robot_xy: FloatArray,
    *,
    max_range_m: float = 8.0,
    camera_height_m: float = 1.2,
    vertical_fov_rad: float = math.radians(45.0),
) -> FloatArray:
    """The visible height range of every feature from ``robot_xy`` (room frame).

    Returns
    -------
    ndarray, shape (N, 2)
        ``z_low, z_high`` in metres for each of ``room.features``; ``z_high <= z_low``
        where the feature cannot be seen (out of range, behind a wall, hidden by
        furniture, or outside the cameras' vertical field of view).
    """
    f = feature_array(room)
    r = np.asarray(robot_xy, dtype=np.float64).reshape(2)
    if len(f) == 0:
        return np.empty((0, 2))
    d = f[:, :2] - r
    dist = np.linalg.norm(d, axis=1)
    half = math.tan(vertical_fov_rad / 2.0)
    lo = np.maximum(f[:, 2], camera_height_m - half * dist)
    hi = np.minimum(f[:, 3], camera_height_m + half * dist)
    hi = np.where(dist <= max_range_m, hi, -np.inf)

    # Walls hide everything behind them.
    walls = np.asarray(room.walls_xy, dtype=np.float64)
    t = _ray_hits(r, f[:, :2], walls, np.roll(walls, -1, axis=0))
    hi = np.where(np.any(np.isfinite(t), axis=1), -np.inf, hi)

    # Furniture hides, in perspective, the part of an edge below its top.
    for obstacle in room.obstacles:
        fp = obstacle.footprint_xy
        t = _ray_hits(r, f[:, :2], fp, np.roll(fp, -1, axis=0))
        t_first = np.min(t, axis=1)
        hit = np.isfinite(t_first)
        h = obstacle.height_m
        with np.errstate(divide="ignore", invalid="ignore"):
            z_hide = np.where(hit, camera_height_m + (h - camera_height_m) / t_first, -np.inf)
        lo = np.maximum(lo, z_hide)
    return np.column_stack([lo, hi])


def _ray_hits(
    origin: FloatArray, targets: FloatArray, a: FloatArray, b: FloatArray, *, end_m: float = 0.03
) -> FloatArray:
    """Ray parameters t (N, K) in (0, 1) where origin->target crosses edge a->b, else inf.

    Crossings within ``end_m`` of the target do not count (the target's own wall).
    """
    d = targets - origin  # (N, 2)
    e = b - a  # (K, 2)
    ao = a[None, :, :] - origin[None, None, :]  # (1, K, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[..., 0] * e[None, :, 1] - ao[..., 1] * e[None, :, 0]) / denom
        u = (ao[..., 0] * d[:, None, 1] - ao[..., 1] * d[:, None, 0]) / denom
    length = np.linalg.norm(d, axis=1)[:, None]
    t_end = 1.0 - end_m / np.maximum(length, 1e-9)
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (t < t_end) & (u >= -1e-9) & (u <= 1.0 + 1e-9)
    out: FloatArray = np.where(ok, t, np.inf)
    return out


def move_objects(room: SimRoom, rng: np.random.Generator, n_objects: int) -> SimRoom:
    """The room after ``n_objects`` random pieces of furniture were moved (0.5 to 1.5 m).

    A piece is only moved where it stays inside the walls; the rest stay put.
    """
    if n_objects <= 0 or not room.obstacles:
        return room
    walls = np.asarray(room.walls_xy, dtype=np.float64)
    picks = rng.choice(len(room.obstacles), size=min(n_objects, len(room.obstacles)), replace=False)
    obstacles = list(room.obstacles)
    feats = list(room.features)
    for i in picks:
        ob = obstacles[int(i)]
        centre = ob.footprint_xy.mean(axis=0)
        for _ in range(30):
            step = rng.uniform(0.5, 1.5)
            heading = rng.uniform(-math.pi, math.pi)
            turn = float(rng.normal(0.0, 0.5))
            motion = Pose2(
                centre[0] + step * math.cos(heading), centre[1] + step * math.sin(heading), turn
            ) @ Pose2(-centre[0], -centre[1], 0.0)
            moved = motion.apply(ob.footprint_xy)
            if np.all(contains(walls, moved)):
                break
        else:
            continue
        obstacles[int(i)] = Obstacle(moved, ob.height_m, ob.group)
        for j, feat in enumerate(feats):
            if feat.group == ob.group:
                x, y = motion.apply([[feat.x_m, feat.y_m]])[0]
                feats[j] = replace(feat, x_m=float(x), y_m=float(y))
    return SimRoom(room.walls_xy, room.height_m, tuple(feats), room.name, tuple(obstacles))


def remove_objects(room: SimRoom, groups: set[int]) -> SimRoom:
    """The room without the movable objects (features and obstacles) of ``groups``."""
    feats = tuple(f for f in room.features if f.group not in groups)
    obstacles = tuple(o for o in room.obstacles if o.group not in groups)
    return SimRoom(room.walls_xy, room.height_m, feats, room.name, obstacles)


def add_features(room: SimRoom, features: tuple[VerticalFeature, ...]) -> SimRoom:
    """The room with extra features (something new appeared, like the memo's wire)."""
    return SimRoom(
        room.walls_xy, room.height_m, room.features + features, room.name, room.obstacles
    )


def scan_segments(
    room: SimRoom,
    robot_pose: Pose2,
    rng: np.random.Generator,
    *,
    max_range_m: float = 8.0,
    range_noise_m: float = 0.004,
    range_noise_base_m: float = 0.0,
    bearing_noise_rad: float = 0.002,
    tilt_noise_m: float = 0.01,
    blind_spot_prob: float = 0.1,
    hallucinations: float = 2.0,
    moved_objects: int = 0,
    break_prob: float = 0.2,
    distractors: int = 20,
    camera_height_m: float = 1.2,
    vertical_fov_rad: float = math.radians(45.0),
) -> FloatArray:
    """The 3-D line segments of one 360-degree stereo scan.

    Parameters
    ----------
    room : SimRoom
        The room, in its own frame.
    robot_pose : Pose2
        ``room_from_scan``: where the robot stands and which way view 0 faces.
    rng : numpy.random.Generator
        The only source of randomness.
    max_range_m : float
        Edges farther than this are not seen.
    range_noise_m, range_noise_base_m : float
        Range error's standard deviation: ``range_noise_base_m + range_noise_m * max(r, 1)^2``.
    bearing_noise_rad, tilt_noise_m : float
        Bearing error of a segment, and horizontal wobble of its top end.
    blind_spot_prob : float
        Chance that a visible edge is missed in every view (errors of omission).
    hallucinations : float
        Mean number of spurious long vertical segments (errors of commission).
    moved_objects : int
        Pieces of furniture moved before this scan (see ``move_objects``).
    break_prob : float
        Chance that a segment is broken in two (the pieces may then be too short).
    distractors : int
        Short, slanted, floor and ceiling segments the memo's filter must drop.
    camera_height_m, vertical_fov_rad : float
        The cameras' height and vertical field of view.

    Returns
    -------
    ndarray, shape (N, 6)
        ``x1, y1, z1, x2, y2, z2`` in the scan frame, metres, in random order.
    """
    noise = (range_noise_m, range_noise_base_m, bearing_noise_rad, tilt_noise_m)
    _check_scan_options(blind_spot_prob, max_range_m, min(noise[:2]), hallucinations)
    room = move_objects(room, rng, moved_objects)
    sight = (max_range_m, camera_height_m, vertical_fov_rad, blind_spot_prob)
    segs = _seen_segments(room, robot_pose, rng, sight, noise)
    segs += _spurious_segments(rng, hallucinations, distractors, room.height_m, max_range_m)
    out = _break(np.vstack(segs), rng, break_prob)
    return out[rng.permutation(len(out))]


def _check_scan_options(
    blind_spot_prob: float, max_range_m: float, range_noise_m: float, hallucinations: float
) -> None:
    """Raise ``ValueError`` for options :func:`scan_segments` cannot simulate."""
    if not 0.0 <= blind_spot_prob <= 1.0:
        raise ValueError(f"blind_spot_prob must be in [0, 1], got {blind_spot_prob}")
    if max_range_m <= 0 or range_noise_m < 0 or hallucinations < 0:
        raise ValueError("max_range_m must be positive, range_noise_m and hallucinations >= 0")


def _seen_segments(
    room: SimRoom,
    robot_pose: Pose2,
    rng: np.random.Generator,
    sight: tuple[float, float, float, float],
    noise: tuple[float, float, float, float],
) -> list[FloatArray]:
    """The segments of the room's edges that the scan sees (none or one array).

    Parameters
    ----------
    room : SimRoom
        The room (furniture already moved).
    robot_pose : Pose2
        ``room_from_scan``.
    rng : numpy.random.Generator
        Blind spots first, then the noise of :func:`_edge_segments`.
    sight : tuple of float
        ``max_range_m, camera_height_m, vertical_fov_rad, blind_spot_prob``.
    noise : tuple of float
        ``range_noise_m, range_noise_base_m, bearing_noise_rad, tilt_noise_m``.

    Returns
    -------
    list of ndarray
        One (N, 6) array of scan-frame segments, or nothing when no edge is seen.
    """
    max_range_m, camera_height_m, vertical_fov_rad, blind_spot_prob = sight
    robot_xy = np.array([robot_pose.x, robot_pose.y])
    scan_from_room = robot_pose.inverse()
    f = feature_array(room)
    spans = visible_spans(
        room,
        robot_xy,
        max_range_m=max_range_m,
        camera_height_m=camera_height_m,
        vertical_fov_rad=vertical_fov_rad,
    )
    seen = (spans[:, 1] > spans[:, 0]) & (rng.random(len(f)) >= blind_spot_prob)
    if not np.any(seen):
        return []
    # Each seen edge, once per view that has it in its field of view.
    xy_scan = scan_from_room.apply(f[seen, :2])
    return [_edge_segments(xy_scan, spans[seen], rng, *noise)]


def _spurious_segments(
    rng: np.random.Generator,
    hallucinations: float,
    distractors: int,
    height_m: float,
    max_range_m: float,
) -> list[FloatArray]:
    """Hallucinated long vertical segments (if any), then the distractors, in that order."""
    segs: list[FloatArray] = []
    k = int(rng.poisson(hallucinations))
    if k:
        segs.append(_hallucinations(rng, k, max_range_m))
    segs.append(_distractors(rng, distractors, height_m, max_range_m))
    return segs


def _edge_segments(
    xy_scan: FloatArray,
    spans: FloatArray,
    rng: np.random.Generator,
    range_noise_m: float,
    range_noise_base_m: float,
    bearing_noise_rad: float,
    tilt_noise_m: float,
) -> FloatArray:
    """Noisy segments of the seen edges, one per view that has the edge in its field of view.

    Parameters
    ----------
    xy_scan : ndarray, shape (N, 2)
        The seen edges' floor points in the scan frame.
    spans : ndarray, shape (N, 2)
        Their visible bottom and top heights.
    rng : numpy.random.Generator
        Range, bearing, tilt and height noise, drawn in that order.
    range_noise_m, range_noise_base_m, bearing_noise_rad, tilt_noise_m : float
        As in :func:`scan_segments`.

    Returns
    -------
    ndarray, shape (M, 6)
        ``x1, y1, z1, x2, y2, z2`` in the scan frame, ``M >= N``.
    """
    rng_m = np.linalg.norm(xy_scan, axis=1)
    bearing = np.arctan2(xy_scan[:, 1], xy_scan[:, 0])
    headings = np.arange(0.0, 2 * math.pi - 1e-9, VIEW_STEP_RAD)
    offsets = (bearing[:, None] - headings[None, :] + math.pi) % (2 * math.pi) - math.pi
    n_views = np.maximum(np.sum(np.abs(offsets) < VIEW_FOV_RAD / 2, axis=1), 1)
    which = np.repeat(np.arange(len(xy_scan)), n_views)
    r = rng_m[which]
    sigma_m = range_noise_base_m + range_noise_m * np.maximum(r, 1.0) ** 2
    r_noisy = r + rng.normal(0.0, 1.0, len(r)) * sigma_m
    b = bearing[which] + rng.normal(0.0, bearing_noise_rad, len(r))
    base = np.column_stack([r_noisy * np.cos(b), r_noisy * np.sin(b)])
    top = base + rng.normal(0.0, tilt_noise_m, base.shape)
    z = spans[which] + rng.normal(0.0, 0.02, (len(r), 2))
    return np.column_stack([base, z[:, 0], top, z[:, 1]])


def _hallucinations(rng: np.random.Generator, k: int, max_range_m: float) -> FloatArray:
    """``k`` spurious long vertical segments (N, 6) in the scan frame, where there is nothing."""
    r = rng.uniform(1.0, max_range_m * 0.8, k)
    b = rng.uniform(-math.pi, math.pi, k)
    z0 = rng.uniform(0.2, 1.0, k)
    xy = np.column_stack([r * np.cos(b), r * np.sin(b)])
    return np.column_stack(
        [xy, z0, xy + rng.normal(0, 0.01, (k, 2)), z0 + rng.uniform(0.7, 1.5, k)]
    )


def _distractors(
    rng: np.random.Generator, n: int, height_m: float, max_range_m: float
) -> FloatArray:
    """Segments the memo's filter drops: short, slanted, on the floor, on the ceiling."""
    if n <= 0:
        return np.empty((0, 6))
    kind = rng.integers(0, 4, n)
    r = rng.uniform(0.8, max_range_m * 0.7, n)
    b = rng.uniform(-math.pi, math.pi, n)
    p = np.column_stack([r * np.cos(b), r * np.sin(b)])
    z0 = rng.uniform(0.1, 1.5, n)
    out = np.empty((n, 6))
    # Short vertical (chair legs, outlets, book spines): under 0.6 m.
    dz = rng.uniform(0.1, 0.55, n)
    out[:] = np.column_stack([p, z0, p, z0 + dz])
    # Slanted: long but more than 20 degrees from vertical.
    tilt = rng.uniform(math.radians(20), math.radians(80), n)
    length = rng.uniform(0.8, 2.0, n)
    heading = rng.uniform(-math.pi, math.pi, n)
    dxy = np.column_stack([np.cos(heading), np.sin(heading)]) * (length * np.sin(tilt))[:, None]
    slanted = np.column_stack([p, z0, p + dxy, z0 + length * np.cos(tilt)])
    # Floor and ceiling lines (tile seams, light fittings).
    flat = np.column_stack([p, np.zeros(n), p + dxy, np.zeros(n)])
    floor = flat + np.array([0, 0, 0.01, 0, 0, 0.02])
    ceiling = flat + np.array([0, 0, height_m - 0.01, 0, 0, height_m - 0.02])
    out = np.where((kind == 1)[:, None], slanted, out)
    out = np.where((kind == 2)[:, None], floor, out)
    out = np.where((kind == 3)[:, None], ceiling, out)
    return out


def _break(segs: FloatArray, rng: np.random.Generator, prob: float) -> FloatArray:
    """Break a share ``prob`` of the segments in two at a random point, with a small gap."""
    if prob <= 0 or len(segs) == 0:
        return segs
    hit = rng.random(len(segs)) < prob
    a, b = segs[hit, :3], segs[hit, 3:]
    s = rng.uniform(0.25, 0.75, (int(hit.sum()), 1))
    gap = 0.03
    first = np.hstack([a, a + (b - a) * np.maximum(s - gap, 0.0)])
    second = np.hstack([a + (b - a) * np.minimum(s + gap, 1.0), b])
    return np.vstack([segs[~hit], first, second])


def scan(
    room: SimRoom,
    robot_pose: Pose2,
    rng: np.random.Generator,
    *,
    max_range_m: float = 8.0,
    range_noise_m: float = 0.004,
    range_noise_base_m: float = 0.0,
    bearing_noise_rad: float = 0.002,
    blind_spot_prob: float = 0.1,
    hallucinations: float = 2.0,
    moved_objects: int = 0,
    limits: SegmentFilter = DEFAULT_FILTER,
) -> FloatArray:
    """Groundplane feature points (N, 2) of one 360-degree scan, in the scan frame.

    The segments of ``scan_segments`` (same options) through the memo's filter
    ``limits``, projected to the floor. ``robot_pose`` is ``room_from_scan``.
    """
    segs = scan_segments(
        room,
        robot_pose,
        rng,
        max_range_m=max_range_m,
        range_noise_m=range_noise_m,
        range_noise_base_m=range_noise_base_m,
        bearing_noise_rad=bearing_noise_rad,
        blind_spot_prob=blind_spot_prob,
        hallucinations=hallucinations,
        moved_objects=moved_objects,
    )
    return project_segments(segs, limits)
