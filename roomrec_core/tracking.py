"""Tracking a robot through the map: hypotheses carried from scan to scan (memo, Section 5).

One view decided alone cannot tell apart places that look alike (a corridor 27 m further
on, a building that looks the same turned 180 degrees). A robot that moves continuously can:
where it is now follows from where it was and how it moved. This module keeps, per robot,
a small set of hypotheses ``(room, pose, evidence)`` and updates them with each scan:

1. **Motion.** The scan's own odometry when the robot sends it, else the scan matched
   against the robot's previous scan (:func:`scan_motion`, "the scans' own overlap"),
   gated by a motion bound. No motion (a kidnap, a failed match): the robot is lost.
2. **Predict.** Every hypothesis moves by the motion; its room's neighbours get it too,
   through the map's edge transforms.
3. **Local fits.** Each predicted pose is refined against its room's model; a fit counts
   when it stays within the motion's uncertainty of the prediction (a jump no motion
   explains is not a recognition).
4. **Global search**, when no local fit reaches the threshold: a hit in a room the map
   links to the robot's (by a path of edge transforms) must agree with that path's
   transform within its drift; a pinned hit in an unlinked room is a loop-closure candidate,
   confirmed when the next search pins it again where the measured motion puts it; any hit
   of a lost robot is a new hypothesis that the next scans must confirm (while none is left
   alone, the search goes on and the places it finds join them).
5. **Outcome.** ``recognized`` only for a confirmed hypothesis (tracked, or confirmed by
   a following scan along the motion); a confirmed robot whose scan no room explains founds
   a room linked to its own by the measured transform; an unconfirmed robot is answered
   ``ambiguous`` with its hypotheses, and its scan waits as *pending* until confirmed.

Everything here is pure: the caller (the daemon, or an evaluation) keeps the state.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from roomrec_core import align, fit, kernels
from roomrec_core.geometry import FloatArray, Pose2, as_points
from roomrec_core.grid import occupied_cells
from roomrec_core.model import RoomModel
from roomrec_core.recognize import Candidate, Decision, Match, decide, match_hypotheses

Source = Literal["odometry", "scan", "slide", "bound"]


@dataclass(frozen=True)
class TrackingConfig:
    """Parameters of the tracker (chosen on the four Carmen logs; see the README).

    Attributes
    ----------
    threshold : float
        Matched share for a recognition (the memo's 0.70).
    radius_m : float
        Match radius.
    gate_m, gate_rad : float
        A local fit may move this far from its prediction, beyond the motion's uncertainty.
    odometry_drift, odometry_drift_rad_per_m : float
        Uncertainty of sent odometry per metre travelled.
    scan_motion_sigma_m, scan_motion_sigma_rad : float
        Uncertainty of a motion measured from two scans' overlap.
    scan_motion_min_share : float
        Least share of one scan matched by the other for a scan-to-scan match to be
        trusted as motion.
    max_speed_m_s : float
        Top speed of a robot: bounds the scan-to-scan match (times the time between scans).
    max_scan_motion_m : float
        Bound of the scan-to-scan match when the time between scans is unknown.
    path_base_m, path_drift, path_drift_rad_per_m : float
        A global hit in a linked room may differ from the map path's transform by
        ``path_base_m + path_drift * length`` (and ``gate_rad + path_drift_rad_per_m *
        length`` in heading), ``length`` the path's length in metres.
    confirm_margin, confirm_scans : float, int
        A lost robot's hypothesis is confirmed when it is the only one left that the motion
        explains, or when after ``confirm_scans`` scans its evidence (the sum of its
        matched shares) leads every rival's by ``confirm_margin`` over the scans both were
        followed.
    drop_below : float
        A hypothesis whose best local share falls below this is dropped.
    max_hypotheses : int
        Most hypotheses kept per robot.
    max_room_extent_m : float
        A tracked recognition farther than this from its room's origin founds a new room
        (linked by the fit) for the robot to go on in: a model grows by merges placed by the
        fits before, and their errors add up with the distance.
    start_below, keep_ratio : float
        A lost robot's hypotheses are every fit of at least ``start_below`` share and of
        ``keep_ratio`` of the best fit's share.
    lost_z : float
        A lost robot's first view, the only place that fits, is answered ``recognized``
        (pending) only when its share is above the threshold by ``lost_z`` standard errors
        (``sqrt(p (1 - p) / N)`` of its ``N`` data cells); nearer, ``ambiguous`` until the
        next scan confirms it: one view a little above the threshold does not tell the place
        from one the map does not hold yet (issue 9: 0.72 of 160 cells, 21 m off). 2, the
        rival rule's z (:func:`_rival_margin`), not a value fitted to that case: any z from
        0.54 to 1.78 separated the one wrong first view from the right ones of the four logs'
        kidnap sweeps; 2 also makes two right first views wait for their next scan.
    """

    threshold: float = 0.7
    radius_m: float = 0.3
    gate_m: float = 0.5
    gate_rad: float = math.radians(5.0)
    odometry_drift: float = 0.1
    odometry_drift_rad_per_m: float = math.radians(2.0)
    scan_motion_sigma_m: float = 0.3
    scan_motion_sigma_rad: float = math.radians(3.0)
    scan_motion_min_share: float = 0.6
    max_speed_m_s: float = 1.5
    max_scan_motion_m: float = 4.0
    path_base_m: float = 1.0
    path_drift: float = 0.05
    path_drift_rad_per_m: float = math.radians(0.5)
    confirm_margin: float = 1.0
    confirm_scans: int = 4
    drop_below: float = 0.45
    max_hypotheses: int = 6
    max_room_extent_m: float = 10.0
    start_below: float = 0.56
    keep_ratio: float = 0.8
    lost_z: float = 2.0


DEFAULT_TRACKING = TrackingConfig()


@dataclass(frozen=True)
class Motion:
    """This scan's frame in the previous scan's frame, with its uncertainty.

    A ``"slide"`` (the scans slide along a corridor, and their residual does not pin where)
    knows the heading (within ``sigma_rad``) and the offset across ``axis``, a unit vector of
    the previous scan's frame; along it, only the bound (``sigma_m``).
    """

    delta: Pose2
    sigma_m: float
    sigma_rad: float
    source: Source
    axis: tuple[float, float] | None = None

    @property
    def measured(self) -> bool:
        """Whether the motion is known within its sigmas (odometry, or the scans' overlap):
        not a bound, nor a slide."""
        return self.source in ("odometry", "scan")


@dataclass(frozen=True)
class Hypothesis:
    """The robot may be in ``room_id`` at ``pose`` (its latest scan in the room frame).

    ``evidence`` sums the matched shares of the scans that agreed with it; ``confirmed``
    once it is the robot's tracked place.
    """

    room_id: int
    pose: Pose2
    evidence: float
    confirmed: bool
    share: float = 0.0
    scans: int = 1
    lineage: int = 0


@dataclass(frozen=True)
class EdgeTransform:
    """A map edge with the transform between its rooms' frames: ``a_from_b`` maps points of
    room ``b``'s frame into room ``a``'s."""

    a: int
    b: int
    a_from_b: Pose2
    sigma_m: float = 0.1
    sigma_rad: float = math.radians(1.0)

    def from_to(self, src: int) -> tuple[int, Pose2]:
        """``(other room, other_from_src)`` seen from room ``src``."""
        if src == self.a:
            return self.b, self.a_from_b.inverse()
        return self.a, self.a_from_b


@dataclass(frozen=True)
class LocalFit:
    room_id: int
    pose: Pose2
    share: float
    prior: Pose2
    parent: int  # index of the hypothesis it came from


Outcome = Literal["recognized", "new_room", "ambiguous", "unrecognized"]


@dataclass(frozen=True, eq=False)
class TrackResult:
    """What one scan does.

    Attributes
    ----------
    outcome : {"recognized", "new_room", "ambiguous", "unrecognized"}
    room_id, pose : int or None, Pose2 or None
        The recognized room and the scan's pose there (``new_room``: ``room_id`` None, the
        caller creates it with the scan's frame as the room frame).
    share : float
        Matched share of the recognition.
    hypotheses : tuple of Hypothesis
        The robot's hypotheses after this scan (``new_room``: room id -1 stands for the
        room the caller creates).
    merge_now : bool
        Merge the scan into ``room_id`` at ``pose`` now (a confirmed recognition).
    pending : tuple of (int, Pose2)
        Where the scan would go if its hypothesis is confirmed later: store it as pending.
    confirm : Hypothesis or None
        A hypothesis confirmed by this scan: apply the robot's pending scans that agree.
    new_edge : EdgeTransform or None
        An edge (a = the robot's room, b = -1 for the new room, or a known room) learned.
    found : bool
        With ``recognized``: also found a new room from the scan (the robot goes on there;
        ``new_edge`` links it to ``room_id``).
    lost : bool
        The robot had no motion or no hypothesis: the global search started afresh.
    candidates : tuple of Hypothesis
        The hypotheses to report (best first).
    """

    outcome: Outcome
    room_id: int | None
    pose: Pose2 | None
    share: float
    hypotheses: tuple[Hypothesis, ...]
    merge_now: bool = False
    pending: tuple[tuple[int, int, Pose2], ...] = ()
    confirm: Hypothesis | None = None
    new_edge: EdgeTransform | None = None
    lost: bool = False
    candidates: tuple[Hypothesis, ...] = ()
    discriminating: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    reason: str = ""
    found: bool = False
    dead_reckoned: tuple[int, Pose2] | None = None


# ---- 1. motion ------------------------------------------------------------------------


def odometry_motion(delta: Pose2, config: TrackingConfig = DEFAULT_TRACKING) -> Motion:
    """Sent odometry as a motion with its uncertainty (grows with the distance)."""
    dist = math.hypot(delta.x, delta.y)
    return Motion(
        delta,
        config.odometry_drift * dist,
        config.odometry_drift_rad_per_m * dist,
        "odometry",
    )


def scan_model(points_xy: ArrayLike) -> RoomModel:
    """A scan as :func:`scan_motion` matches it: its occupied cells as a one-view model.

    Build it once per scan and keep it for the next scan's motion (its lookup and lines are
    then built once too).
    """
    return RoomModel.from_points(as_points(points_xy))


def scan_motion(
    previous: RoomModel,
    here: RoomModel,
    *,
    dt_s: float | None,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> Motion | None:
    """The motion between two scans (:func:`scan_model` of each) from their overlap;
    ``None`` when it cannot be trusted.

    Each scan is matched against the other (one direction alone can miss the true fit); every
    fit within the motion bound (top speed times ``dt_s``, or ``max_scan_motion_m``) is
    refined and scored both ways (the shares of each scan matched by the other). The best
    counts if one scan matches the other at ``scan_motion_min_share`` or more (the robot
    turning into a new place sees little of the last one, which still sees this scan's
    start) and no other distinct fit scores nearly as well; rivals along one line (a
    corridor that slides) leave the motion to the residual (:func:`pin_slide`), else a
    ``"slide"``.
    """
    if len(previous) < 3 or len(here) < 3:
        return None
    bound = config.max_scan_motion_m
    if dt_s is not None and dt_s > 0:
        bound = min(bound, config.max_speed_m_s * dt_s + config.gate_m)
    scored = _scored_motions(previous, here, bound, config.radius_m)
    if not scored:
        return None
    total, share, best = scored[0]
    if max(share, total - share) < config.scan_motion_min_share:
        return None  # neither scan sees enough of the other's place
    rivals = [
        other
        for other_total, _, other in scored[1:]
        if other_total >= 0.9 * total and not other.within(best, config.gate_m, config.gate_rad)
    ]
    if rivals:  # two motions explain the overlap about as well
        axis = slide_axis(best, rivals, config)
        if axis is None:
            return None
        pinned = pin_slide(previous, here, best, axis, bound_m=bound, config=config)
        if pinned is None:  # known in heading and across the corridor only
            return Motion(best, bound, config.scan_motion_sigma_rad, "slide", axis)
        best = pinned
    return Motion(best, config.scan_motion_sigma_m, config.scan_motion_sigma_rad, "scan")


def _scored_motions(
    previous: RoomModel, here: RoomModel, bound_m: float, r: float
) -> list[tuple[float, float, Pose2]]:
    """Every fit of one scan to the other within ``bound_m``, refined: ``(both shares'
    sum, the new scan's share, motion)``, best first."""
    prev_cells, cells = previous.points_xy, here.points_xy
    # a scan model's points are its cells: its cached lines are the data's lines
    forward = match_hypotheses(
        previous, cells, radius_m=r, data_lines=align.model_lines(here), data_are_cells=True
    )
    backward = match_hypotheses(
        here, prev_cells, radius_m=r, data_lines=align.model_lines(previous), data_are_cells=True
    )
    guesses = [m.pose for m in forward] + [m.pose.inverse() for m in backward]
    back = fit.model_lookup(here)
    scored: list[tuple[float, float, Pose2]] = []
    for guess in guesses:
        if math.hypot(guess.x, guess.y) > bound_m:
            continue
        pose, share = local_fit(previous, cells, guess, radius_m=r)
        if math.hypot(pose.x, pose.y) > bound_m:
            continue
        back_share = fit.fit_quality(back, prev_cells, pose.inverse(), radius_m=r).matched_fraction
        scored.append((share + back_share, share, pose))
    scored.sort(key=lambda t: -t[0])
    return scored


SLIDE_STEP_M = 0.05  # a sixth of the match radius: the residual's minimum is about one wide
SLIDE_Z = 2.0  # standard errors: decide's rival rule


def slide_axis(
    best: Pose2, rivals: Sequence[Pose2], config: TrackingConfig = DEFAULT_TRACKING
) -> tuple[float, float] | None:
    """The unit vector along which ``best`` and its rival motions slide, when they all lie
    on one line at one heading (within one fit's accuracy); ``None`` otherwise."""
    if not all(p.within(best, math.inf, config.gate_rad) for p in rivals):
        return None  # a rival at another heading: not a slide
    far = max(rivals, key=lambda p: math.hypot(p.x - best.x, p.y - best.y))
    length = math.hypot(far.x - best.x, far.y - best.y)
    ux, uy = (far.x - best.x) / length, (far.y - best.y) / length
    if any(abs(ux * (p.y - best.y) - uy * (p.x - best.x)) > config.gate_m for p in rivals):
        return None  # not on one line
    return ux, uy


def pin_slide(
    previous: RoomModel,
    here: RoomModel,
    best: Pose2,
    axis: tuple[float, float],
    *,
    bound_m: float,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> Pose2 | None:
    """The motion along a corridor that slides (``best`` moved along ``axis``), when the
    residual pins it; else ``None``.

    The matched share, flat along the corridor, cannot tell where on the line the scan is;
    the residual can. Every pose of the line within ``bound_m`` of the previous scan
    (``SLIDE_STEP_M`` apart) is scored by each cell's squared distance to its nearest cell
    of the other scan, capped at the match radius, both ways, where the other scan could
    have seen it (a scan slid back onto the last one overlaps it more, and would win on the
    cells seen by one scan only). The least costly pose is the motion when every pose of
    the line farther than ``gate_m`` from it costs more by ``SLIDE_Z`` standard errors of
    the paired per-cell differences on the cells both poses let the other scan see (the
    rival rule of ``decide``, on the residual instead of the share).
    """
    along = np.arange(-2.0 * bound_m, 2.0 * bound_m + 1e-9, SLIDE_STEP_M)
    poses = [Pose2(best.x + o * axis[0], best.y + o * axis[1], best.theta) for o in along]
    inside = [k for k, p in enumerate(poses) if math.hypot(p.x, p.y) <= bound_m]
    along, poses = along[inside], [poses[k] for k in inside]
    if len(poses) < 2 or len(previous) < 3 or len(here) < 3:
        return None
    r = config.radius_m
    cost_a, seen_a = _capped_residuals(previous.points_xy, here.points_xy, poses, r)
    back = [p.inverse() for p in poses]
    cost_b, seen_b = _capped_residuals(here.points_xy, previous.points_xy, back, r)
    cost, seen = np.hstack([cost_a, cost_b]), np.hstack([seen_a, seen_b])
    mean = np.where(seen, cost, 0.0).sum(axis=1) / np.maximum(seen.sum(axis=1), 1)
    k = int(np.argmin(mean))
    for j in np.flatnonzero(np.abs(along - along[k]) > config.gate_m):
        both = seen[k] & seen[j]
        diff = cost[j, both] - cost[k, both]
        if len(diff) < 2:
            return None
        se = float(diff.std(ddof=1)) / math.sqrt(len(diff))
        if float(diff.mean()) < SLIDE_Z * max(se, 1e-12):
            return None
    return poses[k] if np.any(np.abs(along - along[k]) > config.gate_m) else None


def _capped_residuals(
    model_xy: FloatArray, cells: FloatArray, poses: Sequence[Pose2], radius_m: float
) -> tuple[FloatArray, np.ndarray]:
    """``(len(poses), len(cells))`` each: each cell's squared distance at each pose to its
    nearest model point, capped at ``radius_m``; and whether the cell lies where the model
    (one scan, at its origin) could have seen it: within its range and outside the widest
    gap of its bearings (a laser's blind side). Elsewhere a cell unmatched says nothing."""
    moved = np.concatenate([p.apply(cells) for p in poses])
    dist, _ = kernels.nearest_within(
        np.ascontiguousarray(moved[:, 0]),
        np.ascontiguousarray(moved[:, 1]),
        np.ascontiguousarray(model_xy[:, 0]),
        np.ascontiguousarray(model_xy[:, 1]),
        radius_m,
    )
    capped: FloatArray = np.minimum(dist, radius_m) ** 2
    reach = float(np.max(np.hypot(model_xy[:, 0], model_xy[:, 1]))) + radius_m
    bearings = np.sort(np.arctan2(model_xy[:, 1], model_xy[:, 0]))
    gaps = np.diff(np.append(bearings, bearings[0] + 2.0 * math.pi))
    g = int(np.argmax(gaps))  # the blind side: from bearings[g] on, gaps[g] wide
    turn = np.mod(np.arctan2(moved[:, 1], moved[:, 0]) - bearings[g], 2.0 * math.pi)
    seen = (np.hypot(moved[:, 0], moved[:, 1]) <= reach) & ~((turn > 0.0) & (turn < gaps[g]))
    shape = (len(poses), len(cells))
    return capped.reshape(shape), seen.reshape(shape)


ArrayLike = FloatArray | Sequence[Sequence[float]]


def bounded_motion(dt_s: float | None, config: TrackingConfig = DEFAULT_TRACKING) -> Motion:
    """No measured motion, only its bound: the robot is within top speed times ``dt_s`` (or
    ``max_scan_motion_m``) of where it was, heading unknown."""
    bound = config.max_scan_motion_m
    if dt_s is not None and dt_s > 0:
        bound = min(bound, config.max_speed_m_s * dt_s + config.gate_m)
    return Motion(Pose2.identity(), bound, math.pi, "bound")


# ---- 2-3. predict and fit locally -------------------------------------------------------


def neighbours(edges: Sequence[EdgeTransform], room_id: int) -> list[tuple[int, Pose2]]:
    """``(room, room_from_this)`` for every edge transform touching ``room_id``."""
    return [e.from_to(room_id) for e in edges if room_id in (e.a, e.b)]


def local_fit(
    model: RoomModel, cells: FloatArray, prior: Pose2, *, radius_m: float
) -> tuple[Pose2, float]:
    """The fit reached from ``prior`` by least squares, and its matched share."""
    if len(model) < 3 or len(cells) < 3:
        return prior, 0.0
    lookup = fit.model_lookup(model)
    start = np.array([[prior.x, prior.y, prior.theta]])
    p = fit.refine_poses(lookup, cells, start, final_radius_m=radius_m)[0]
    pose = fit.polish_pose(lookup, cells, Pose2(*map(float, p)), radius_m=radius_m)
    return pose, fit.fit_quality(lookup, cells, pose, radius_m=radius_m).matched_fraction


def _gate(motion: Motion, config: TrackingConfig) -> tuple[float, float]:
    if motion.source == "bound":
        return motion.sigma_m + config.gate_m, math.pi
    if motion.source == "slide":  # the bound along the corridor, the heading measured
        return motion.sigma_m + config.gate_m, config.gate_rad + 2.0 * motion.sigma_rad
    return config.gate_m + 2.0 * motion.sigma_m, config.gate_rad + 2.0 * motion.sigma_rad


def _bounded_fit(
    tried: Sequence[tuple[int, Pose2]],
    models: Mapping[int, RoomModel],
    cells: FloatArray,
    motion: Motion,
    config: TrackingConfig,
) -> tuple[int, Pose2, Pose2, float] | None:
    """Only a motion bound: ``decide`` among the rooms tried (its rival and corridor-slide
    checks apply), and its recognition counts if it lies within the bound of the room's
    prediction: ``(room, pose, prior, share)``."""
    priors = {rid: prior for rid, prior in tried if rid in models}
    if not priors:
        return None
    d = decide(
        {rid: models[rid] for rid in priors}, cells, config.threshold, radius_m=config.radius_m
    )
    if d.outcome != "recognized" or d.room_id is None or d.match is None:
        return None
    gate_m, gate_rad = _gate(motion, config)
    prior = priors[d.room_id]
    if not d.match.pose.within(prior, gate_m, gate_rad):
        return None
    return d.room_id, d.match.pose, prior, d.match.matched_fraction


def local_fits(
    hypotheses: Sequence[Hypothesis],
    motion: Motion,
    cells: FloatArray,
    models: Mapping[int, RoomModel],
    edges: Sequence[EdgeTransform],
    config: TrackingConfig = DEFAULT_TRACKING,
    *,
    with_neighbours: bool = True,
) -> list[LocalFit]:
    """Every hypothesis moved by ``motion``, fitted in its room and (``with_neighbours``) its
    linked neighbours: the fits that stay within the motion's gate of their prediction, best
    share first."""
    out: list[LocalFit] = []
    gate_m, gate_rad = _gate(motion, config)
    for k, h in enumerate(hypotheses):
        predicted = h.pose @ motion.delta
        tried = [(h.room_id, predicted)]
        if with_neighbours:
            tried += [(nb, nb_from @ predicted) for nb, nb_from in neighbours(edges, h.room_id)]
        if not motion.measured:
            found = _bounded_fit(tried, models, cells, motion, config)
            if found is not None:
                out.append(LocalFit(found[0], found[1], found[3], found[2], k))
            continue
        for rid, prior in tried:
            model = models.get(rid)
            if model is None:
                continue
            pose, share = local_fit(model, cells, prior, radius_m=config.radius_m)
            if pose.within(prior, gate_m, gate_rad):
                out.append(LocalFit(rid, pose, share, prior, k))
    out.sort(key=lambda f: -f.share)
    return out


def _rival_margin(share: float, n_cells: int, z: float = 2.0) -> float:
    """Shares within this of ``share`` are statistically as good (``decide``'s rule)."""
    return z * math.sqrt(max(share * (1.0 - share), 0.01) / max(n_cells, 1))


# ---- 4. the map's paths -------------------------------------------------------------------


def path_transform(
    edges: Sequence[EdgeTransform], src: int, dst: int
) -> tuple[Pose2, float] | None:
    """``(dst_from_src, path length in metres)`` along the shortest path of edge transforms
    from room ``src`` to ``dst``; ``None`` when the map does not link them."""
    if src == dst:
        return Pose2.identity(), 0.0
    best: dict[int, float] = {src: 0.0}
    via: dict[int, tuple[int, Pose2]] = {}
    heap: list[tuple[float, int]] = [(0.0, src)]
    while heap:
        d, r = heapq.heappop(heap)
        if r == dst:
            break
        if d > best.get(r, math.inf):
            continue
        for nb, nb_from_r in neighbours(edges, r):
            nd = d + math.hypot(nb_from_r.x, nb_from_r.y)
            if nd < best.get(nb, math.inf):
                best[nb] = nd
                via[nb] = (r, nb_from_r)
                heapq.heappush(heap, (nd, nb))
    if dst not in best:
        return None
    tf = Pose2.identity()
    r = dst
    while r != src:  # dst_from_src = dst_from_p1 @ p1_from_p2 @ ... @ pk_from_src
        prev, r_from_prev = via[r]
        tf = tf @ r_from_prev
        r = prev
    return tf, best[dst]


def _path_tolerance(length_m: float, config: TrackingConfig) -> tuple[float, float]:
    return (
        config.path_base_m + config.path_drift * length_m,
        config.gate_rad + config.path_drift_rad_per_m * length_m,
    )


def agrees_with_map(
    edges: Sequence[EdgeTransform],
    tracked: Hypothesis,
    room_id: int,
    pose: Pose2,
    motion: Motion,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> bool | None:
    """Whether a hit ``(room_id, pose)`` agrees with the tracked hypothesis through the map;
    ``None`` when the map does not link the two rooms."""
    found = path_transform(edges, tracked.room_id, room_id)
    if found is None:
        return None
    dst_from_src, length = found
    predicted = dst_from_src @ (tracked.pose @ motion.delta)
    tol_m, tol_rad = _path_tolerance(length, config)
    gate_m, gate_rad = _gate(motion, config)
    return pose.within(predicted, tol_m + gate_m, min(math.pi, tol_rad + gate_rad))


def same_place(
    edges: Sequence[EdgeTransform],
    a: Hypothesis,
    b: Hypothesis,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> bool:
    """Whether two hypotheses are one place under the map's transforms."""
    found = path_transform(edges, a.room_id, b.room_id)
    if found is None:
        return False
    b_from_a, length = found
    tol_m, tol_rad = _path_tolerance(length, config)
    return b.pose.within(b_from_a @ a.pose, tol_m, tol_rad)


# ---- 5. the step ----------------------------------------------------------------------------


def _dedupe(
    hyps: Sequence[Hypothesis], edges: Sequence[EdgeTransform], config: TrackingConfig
) -> list[Hypothesis]:
    """Hypotheses best first, one per place (the map's transforms say which are one)."""
    kept: list[Hypothesis] = []
    for h in sorted(hyps, key=lambda h: (-h.evidence, -h.share)):
        if not any(same_place(edges, k, h, config) for k in kept):
            kept.append(h)
    return kept[: config.max_hypotheses]


def step(
    hypotheses: Sequence[Hypothesis],
    motion: Motion | None,
    points_xy: ArrayLike,
    models: Mapping[int, RoomModel],
    edges: Sequence[EdgeTransform],
    *,
    global_decision: Decision | None = None,
    serial: int = 0,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> TrackResult | None:
    """Update a robot's hypotheses with one scan (the steps in the module docstring).

    ``models`` must hold the rooms of the hypotheses and their linked neighbours. Returns
    ``None`` when a search of every room is needed first: call again with
    ``global_decision`` (``decide`` over every room).
    """
    cells = occupied_cells(as_points(points_xy))
    if motion is None or not hypotheses:
        return None if global_decision is None else _lost(global_decision, edges, config, serial)
    tracked = next((h for h in hypotheses if h.confirmed), None)
    if tracked is not None:
        own = local_fits([tracked], motion, cells, models, edges, config)
        others = [h for h in hypotheses if h is not tracked]
        carried = _carried(others, motion, cells, models, config)
        scan = _TrackedScan(tracked, motion, len(cells), own, carried, serial)
        return _tracked(scan, edges, global_decision, config)
    fits = local_fits(hypotheses, motion, cells, models, edges, config)
    looked = (cells, models)
    return _confirming(hypotheses, fits, looked, edges, global_decision, config, serial)


def _moved(parent: Hypothesis, f: LocalFit, *, confirmed: bool) -> Hypothesis:
    return Hypothesis(
        f.room_id,
        f.pose,
        parent.evidence + f.share,
        confirmed,
        f.share,
        parent.scans + 1,
        parent.lineage,
    )


@dataclass(frozen=True)
class _TrackedScan:
    """A scan of a tracked robot: its hypothesis, the motion, the fits the motion allows in
    its room and neighbours (``own``), and the loop-closure candidates carried along."""

    tracked: Hypothesis
    motion: Motion
    n_cells: int
    own: list[LocalFit]
    carried: list[Hypothesis]
    serial: int

    @property
    def own_share(self) -> float:
        return self.own[0].share if self.own else 0.0


def _carried(
    candidates: Sequence[Hypothesis],
    motion: Motion,
    cells: FloatArray,
    models: Mapping[int, RoomModel],
    config: TrackingConfig,
) -> list[Hypothesis]:
    """A tracked robot's loop-closure candidates (its unconfirmed hypotheses) moved by a
    measured motion to where they still fit in their room; a bound cannot follow them: they
    are dropped."""
    if not motion.measured or not candidates:
        return []
    fits = local_fits(candidates, motion, cells, models, (), config, with_neighbours=False)
    out = []
    for j, h in enumerate(candidates):
        mine = [f for f in fits if f.parent == j]
        if mine and mine[0].share >= config.drop_below:
            out.append(_moved(h, mine[0], confirmed=False))
    return out


def _crossing(
    tracked: Hypothesis, motion: Motion, room_id: int, pose: Pose2
) -> EdgeTransform | None:
    """The edge a tracked robot's move into another room measures (``None``: same room, or
    a motion not measured, which does not tell where the scan is in the robot's room)."""
    if room_id == tracked.room_id or not motion.measured:
        return None
    return EdgeTransform(tracked.room_id, room_id, (tracked.pose @ motion.delta) @ pose.inverse())


def _tracked(
    scan: _TrackedScan,
    edges: Sequence[EdgeTransform],
    global_decision: Decision | None,
    config: TrackingConfig,
) -> TrackResult | None:
    """A tracked robot: its own room or a neighbour where the motion puts it; a loop closure
    the map agrees with, or one that two consecutive scans agree on; a stale fix; else a new
    room linked by the motion."""
    tracked, motion, own = scan.tracked, scan.motion, scan.own
    if own and own[0].share >= config.threshold:
        res = _recognized_nearby(tracked, motion, scan.n_cells, own, edges, config)
        return _with_candidates(res, scan.carried, config)
    if global_decision is None:
        return None
    if motion.source != "bound":  # a bound checks no jump; a slide checks the heading
        closed = _loop_closure(tracked, motion, global_decision, edges, config)
        if closed is None and motion.measured:
            closed = _confirmed_closure(scan, global_decision, config)
        if closed is not None:
            return closed
    hits = [c for c in global_decision.fits if c.match.matched_fraction >= config.threshold]
    if hits and scan.own_share < config.drop_below and motion.measured:
        return _stale(tracked, motion, scan.own_share, hits, edges, config, scan.serial)
    # nothing explains the scan where the robot is: a new room, linked by the motion
    h = Hypothesis(-1, Pose2.identity(), tracked.evidence, True, 1.0, tracked.scans + 1)
    edge = None
    if motion.measured:
        room_from_scan = own[0].pose if own and own[0].share > 0 else tracked.pose @ motion.delta
        edge = EdgeTransform(tracked.room_id, -1, room_from_scan)
    res = TrackResult("new_room", None, None, 0.0, (h,), new_edge=edge, reason="extend")
    candidate = _closure_candidate(scan, global_decision, edges)
    return _with_candidates(res, [] if candidate is None else [candidate], config)


def _with_candidates(
    res: TrackResult, candidates: Sequence[Hypothesis], config: TrackingConfig
) -> TrackResult:
    """A tracked robot's result that goes on carrying loop-closure candidates."""
    if res.outcome not in ("recognized", "new_room") or not candidates:
        return res
    keep = config.max_hypotheses - len(res.hypotheses)
    return replace(res, hypotheses=(*res.hypotheses, *candidates[: max(keep, 0)]))


def _closure_candidate(
    scan: _TrackedScan, decision: Decision, edges: Sequence[EdgeTransform]
) -> Hypothesis | None:
    """The search of every room pinned a place in a room the map does not link to the
    robot's: a loop-closure candidate, for the next scan to confirm along the motion."""
    if decision.outcome != "recognized" or decision.room_id is None or decision.match is None:
        return None
    m = decision.match
    if path_transform(edges, scan.tracked.room_id, decision.room_id) is not None:
        return None  # the map relates the two rooms: _loop_closure judged it
    return _unconfirmed([Candidate(decision.room_id, m)], scan.serial)[0]


def _confirmed_closure(
    scan: _TrackedScan, decision: Decision, config: TrackingConfig
) -> TrackResult | None:
    """A loop closure two consecutive scans agree on: the search of every room pins the
    place that a candidate from the previous scans, moved by the measured motion, fits
    (the same room, within one fit's accuracy). Recognized there, and the edge from the
    robot's room measured."""
    if decision.outcome != "recognized" or decision.room_id is None or decision.match is None:
        return None
    m = decision.match
    for c in scan.carried:
        if c.room_id != decision.room_id:
            continue
        if m.pose.within(c.pose, config.gate_m, config.gate_rad):
            share = m.matched_fraction
            h = Hypothesis(c.room_id, m.pose, c.evidence + share, True, share, c.scans, c.lineage)
            return _confirmed_here(scan.tracked, scan.motion, h, "closure")
    return None


def _recognized_nearby(
    tracked: Hypothesis,
    motion: Motion,
    n_cells: int,
    own: list[LocalFit],
    edges: Sequence[EdgeTransform],
    config: TrackingConfig,
) -> TrackResult:
    """The motion's fit reaches the threshold: recognized, unless another pose of the room
    fits as well (then ambiguous); far out in its room, the robot goes on in a new room."""
    best = own[0]
    rivals = [
        f
        for f in own[1:]
        if f.share >= best.share - _rival_margin(best.share, n_cells)
        and not f.pose.within(best.pose, config.gate_m, config.gate_rad)
        and f.room_id == best.room_id
    ]
    if rivals:
        alive = [_moved(tracked, f, confirmed=False) for f in [best, *rivals]]
        return _ambiguous(alive, edges, config, reason="tracked-rivals")
    if math.hypot(best.pose.x, best.pose.y) > config.max_room_extent_m:
        # a room's model is only as exact as the chain of scans merged into it, so the
        # robot goes on in a new room linked here
        evidence = tracked.evidence + best.share
        h = Hypothesis(
            -1, Pose2.identity(), evidence, True, 1.0, tracked.scans + 1, tracked.lineage
        )
        return TrackResult(
            "recognized",
            best.room_id,
            best.pose,
            best.share,
            (h,),
            found=True,
            new_edge=EdgeTransform(best.room_id, -1, best.pose),
            candidates=(h,),
            reason="tracked-far",
        )
    return _confirmed_here(tracked, motion, _moved(tracked, best, confirmed=True), "tracked")


def _confirmed_here(tracked: Hypothesis, motion: Motion, h: Hypothesis, reason: str) -> TrackResult:
    """A recognition of the tracked robot at ``h``, merged at once (and the edge its move
    into another room measured)."""
    return TrackResult(
        "recognized",
        h.room_id,
        h.pose,
        h.share,
        (h,),
        merge_now=True,
        new_edge=_crossing(tracked, motion, h.room_id, h.pose),
        candidates=(h,),
        reason=reason,
    )


def _loop_closure(
    tracked: Hypothesis,
    motion: Motion,
    decision: Decision,
    edges: Sequence[EdgeTransform],
    config: TrackingConfig,
) -> TrackResult | None:
    """The search of every room recognized a place (pinned: no rival, no corridor slide) that
    the map's path from the robot's room agrees with: recognized there (and the edge
    measured)."""
    if decision.outcome != "recognized" or decision.room_id is None or decision.match is None:
        return None
    m = decision.match
    if not agrees_with_map(edges, tracked, decision.room_id, m.pose, motion, config):
        return None
    share = m.matched_fraction
    h = Hypothesis(
        decision.room_id, m.pose, tracked.evidence + share, True, share, tracked.scans + 1
    )
    return _confirmed_here(tracked, motion, h, "loop")


def _stale(
    tracked: Hypothesis,
    motion: Motion,
    own_share: float,
    hits: Sequence[Candidate],
    edges: Sequence[EdgeTransform],
    config: TrackingConfig,
    serial: int,
) -> TrackResult:
    """The track explains nothing here but other places do: a stale or false fix. The next
    scans tell which; the robot dead-reckons meanwhile."""
    predicted = tracked.pose @ motion.delta
    dead = Hypothesis(tracked.room_id, predicted, own_share, False, own_share, 1, tracked.lineage)
    others = _unconfirmed(hits[: config.max_hypotheses], serial)
    res = _ambiguous([*others, dead], edges, config, reason="stale")
    return replace(res, dead_reckoned=(tracked.room_id, predicted))


LINEAGES_PER_SCAN = 64  # a scan starts at most this many lines of hypotheses


def _unconfirmed(hits: Sequence[Candidate], serial: int) -> list[Hypothesis]:
    """Fits of a search of every room as new hypotheses for the next scans to confirm, each
    its own line (``serial * LINEAGES_PER_SCAN + k``: unique per scan ``serial``)."""
    return [
        Hypothesis(
            c.room_id,
            c.match.pose,
            c.match.matched_fraction,
            False,
            c.match.matched_fraction,
            1,
            serial * LINEAGES_PER_SCAN + k,
        )
        for k, c in enumerate(hits[:LINEAGES_PER_SCAN])
    ]


def _ambiguous(
    hyps: Sequence[Hypothesis],
    edges: Sequence[EdgeTransform],
    config: TrackingConfig,
    *,
    reason: str,
    lost: bool = False,
) -> TrackResult:
    alive = tuple(_dedupe(hyps, edges, config))
    return TrackResult(
        "ambiguous",
        None,
        None,
        0.0,
        alive,
        pending=tuple((h.lineage, h.room_id, h.pose) for h in alive),
        lost=lost,
        candidates=alive,
        reason=reason,
    )


def _confirming(
    hypotheses: Sequence[Hypothesis],
    fits: list[LocalFit],
    scan: tuple[FloatArray, Mapping[int, RoomModel]],
    edges: Sequence[EdgeTransform],
    global_decision: Decision | None,
    config: TrackingConfig,
    serial: int,
) -> TrackResult | None:
    """Unconfirmed hypotheses (a lost robot): keep those the motion explains as well as the
    best one does (``keep_ratio`` of its share); one left that fits above the threshold, and
    that the scan pins in its room (:func:`_pinned_in_room`), is confirmed. ``scan``: its
    cells and the models of the hypotheses' rooms."""
    moved: list[Hypothesis] = []
    for k, h in enumerate(hypotheses):
        own = [f for f in fits if f.parent == k]
        if own and own[0].share >= config.drop_below:
            moved.append(_moved(h, own[0], confirmed=False))
    top = max((h.share for h in moved), default=0.0)
    alive = _dedupe([h for h in moved if h.share >= config.keep_ratio * top], edges, config)
    if not alive:
        return None if global_decision is None else _lost(global_decision, edges, config, serial)
    best = alive[0]
    outlived = best.scans >= config.confirm_scans and all(
        _lead(best, r) >= config.confirm_margin for r in alive[1:]
    )
    alone = len(alive) == 1 or outlived
    if best.share >= config.threshold and alone and _pinned_in_room(best, *scan, config):
        h = replace(best, confirmed=True)
        return TrackResult(
            "recognized",
            h.room_id,
            h.pose,
            h.share,
            (h,),
            merge_now=True,
            confirm=h,
            candidates=(h,),
            reason="confirmed",
        )
    if global_decision is None:
        if best.share >= config.threshold and max(h.scans for h in alive) < config.confirm_scans:
            # a place that fits may still be left alone or outlive its rivals within
            # confirm_scans: the search of every room waits for that step
            return _ambiguous(alive, edges, config, reason="confirming")
        return None  # no place is left alone: the search of every room goes on
    return _ambiguous(
        _searched_on(alive, global_decision, edges, config, serial),
        edges,
        config,
        reason="confirming",
    )


def _pinned_in_room(
    h: Hypothesis, cells: FloatArray, models: Mapping[int, RoomModel], config: TrackingConfig
) -> bool:
    """Whether the scan alone pins ``h``'s place in its room (``decide`` there recognizes it
    within one fit's accuracy of ``h``): along a corridor that slides, every place the motion
    carries a lost robot to fits as well as the true one, so being left alone tells nothing."""
    model = models.get(h.room_id)
    if model is None:
        return False
    d = decide({h.room_id: model}, cells, config.threshold, radius_m=config.radius_m)
    if d.outcome != "recognized" or d.match is None:
        return False
    return d.match.pose.within(h.pose, config.gate_m, config.gate_rad)


def _lead(best: Hypothesis, rival: Hypothesis) -> float:
    """How much more evidence ``best`` gathered than ``rival`` over the scans both were
    followed (``best``'s mean share over the rival's scans): a place that joined later has
    not been tested by the motion as long, and is not outlived by the scans before it."""
    if rival.scans >= best.scans:
        return best.evidence - rival.evidence
    return best.evidence * rival.scans / best.scans - rival.evidence


def _searched_on(
    alive: Sequence[Hypothesis],
    decision: Decision,
    edges: Sequence[EdgeTransform],
    config: TrackingConfig,
    serial: int,
) -> list[Hypothesis]:
    """A lost robot's hypotheses when none is left alone: the places the search of every
    room finds now join them (the true place may not have been among the first ones), those
    that fit as well as the best (``keep_ratio`` of its share). The hypotheses carried stay
    as they were judged along the motion: a new place has not been tested by one yet."""
    top = max(
        [h.share for h in alive] + [c.match.matched_fraction for c in decision.fits],
        default=0.0,
    )
    floor = max(config.start_below, config.keep_ratio * top)
    fresh = _unconfirmed([c for c in decision.fits if c.match.matched_fraction >= floor], serial)
    kept = list(alive)
    for h in fresh:
        if not any(same_place(edges, k, h, config) for k in kept):
            kept.append(h)
    # at most max_hypotheses: the places that fit this scan best
    best = sorted(kept, key=lambda h: -h.share)[: config.max_hypotheses]
    return sorted(best, key=lambda h: (-h.evidence, -h.share))


def _lost(
    decision: Decision, edges: Sequence[EdgeTransform], config: TrackingConfig, serial: int
) -> TrackResult:
    """A robot with no motion or no hypothesis: start from the search of every room."""
    best = max((c.match.matched_fraction for c in decision.fits), default=0.0)
    if best < config.threshold:
        h = Hypothesis(-1, Pose2.identity(), 1.0, True, 1.0, 1)
        return TrackResult("new_room", None, None, 0.0, (h,), lost=True, reason="lost-new")
    floor = max(config.start_below, config.keep_ratio * best)
    kept = [c for c in decision.fits if c.match.matched_fraction >= floor]
    hyps = _unconfirmed(
        [c for c in kept if not _same_place_as_answer(decision, c, edges, config)], serial
    )
    alive = _dedupe(hyps, edges, config)
    if (
        len(alive) == 1
        and decision.outcome == "recognized"
        and _clear_of_threshold(alive[0].share, decision, config)
    ):
        # one place fits, clear of the threshold: the answer, but the model waits for the
        # next scan to confirm it
        h = alive[0]
        return TrackResult(
            "recognized",
            h.room_id,
            h.pose,
            h.share,
            (h,),
            pending=((h.lineage, h.room_id, h.pose),),
            lost=True,
            candidates=(h,),
            reason="lost-single",
        )
    return _ambiguous(alive, edges, config, reason="lost", lost=True)


def _clear_of_threshold(share: float, decision: Decision, config: TrackingConfig) -> bool:
    """Whether one view's ``share`` is above the threshold by ``lost_z`` of its standard
    errors (over the data cells of ``decision``'s match)."""
    n_cells = decision.match.data_points if decision.match is not None else 0
    return share - _rival_margin(share, n_cells, config.lost_z) >= config.threshold


def _same_place_as_answer(
    decision: Decision, c: Candidate, edges: Sequence[EdgeTransform], config: TrackingConfig
) -> bool:
    """Whether a fit of another room is the answer's place by ``decision.same_place`` (the
    duplicate test at the transform the two fits imply): one hypothesis, not two. Where the
    map links the two rooms, the map says (:func:`_dedupe`), not the test."""
    if decision.match is None or decision.room_id is None:
        return False
    if path_transform(edges, decision.room_id, c.room_id) is not None:
        return False
    tol_m, tol_rad = _path_tolerance(0.0, config)
    return any(
        p.room_id == decision.room_id
        and p.other_id == c.room_id
        and (p.room_from_other @ c.match.pose).within(decision.match.pose, tol_m, tol_rad)
        for p in decision.same_place
    )


def describe(model: RoomModel, points_xy: ArrayLike, pose: Pose2, *, radius_m: float) -> Match:
    """The memo's quality of the data at ``pose`` in ``model`` (what a recognition reports)."""
    cells = occupied_cells(as_points(points_xy), cell_size_m=model.cell_size_m)
    q = fit.fit_quality(fit.model_lookup(model), cells, pose, radius_m=radius_m)
    return Match(pose, q.matched_fraction, q.matched_model_points, q.data_points, q.variance_m2)


def merge_agrees_with_map(
    edges: Sequence[EdgeTransform],
    survivor: int,
    absorbed: int,
    survivor_from_absorbed: Pose2,
    config: TrackingConfig = DEFAULT_TRACKING,
) -> bool:
    """Whether merging two rooms at ``survivor_from_absorbed`` agrees with the map: where
    the map links them, the transform along its path must be the same within the path's
    drift (a look-alike place elsewhere in the building is not a duplicate). Rooms the map
    does not link agree."""
    found = path_transform(edges, absorbed, survivor)
    if found is None:
        return True
    s_from_a, length = found
    tol_m, tol_rad = _path_tolerance(length, config)
    return survivor_from_absorbed.within(s_from_a, tol_m, tol_rad)
