"""Simulated rooms with vertical features (corners, door frames, windows, shelves, furniture).

Rooms are built like the memo's offices: most features are wall-aligned lines of
vertical edges (corners, door jambs, window frames, bookcase sides, posters, pipes,
panel seams), plus free-standing furniture whose corners are vertical edges. Every
feature has a height range, so the memo's filter (at least 0.61 m tall) drops the
short ones (chair legs, outlets) as it would in a real room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2

DOOR_HEIGHT_M = 2.1


@dataclass(frozen=True)
class VerticalFeature:
    """A vertical edge in the room frame: a corner, a door jamb, a shelf side.

    ``intensity`` (0..1) is the grey level of the surface just counter-clockwise of the
    edge as seen from inside the room (for the stereo renderer). ``group`` ties the
    edges of one movable object together (-1: fixed to the building).
    """

    x_m: float
    y_m: float
    z_bottom_m: float
    z_top_m: float
    kind: str
    intensity: float = 0.5
    group: int = -1


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A free-standing object's footprint (K, 2), counter-clockwise, and its height.

    It hides what is behind it up to ``height_m``; ``group`` matches its features.
    """

    footprint_xy: FloatArray
    height_m: float
    group: int


@dataclass(frozen=True, eq=False)
class SimRoom:
    """A room: wall polygon (K, 2) counter-clockwise, height, and its vertical features."""

    walls_xy: FloatArray
    height_m: float
    features: tuple[VerticalFeature, ...]
    name: str = ""
    obstacles: tuple[Obstacle, ...] = field(default=())


def feature_array(room: SimRoom) -> FloatArray:
    """The features as an array (N, 4): x, y, z_bottom, z_top (room frame, metres)."""
    if not room.features:
        return np.empty((0, 4))
    return np.array([(f.x_m, f.y_m, f.z_bottom_m, f.z_top_m) for f in room.features])


def wall_polygon(
    width_m: float, depth_m: float, notch_xy_m: tuple[float, float] | None
) -> FloatArray:
    """A counter-clockwise rectangle ``width x depth``, or an L with the +x/+y corner cut out."""
    w, d = width_m, depth_m
    if notch_xy_m is None:
        return np.array([[0.0, 0.0], [w, 0.0], [w, d], [0.0, d]])
    nw, nd = notch_xy_m
    if not (0 < nw < w and 0 < nd < d):
        raise ValueError(
            f"the L's notch {notch_xy_m} must be smaller than the room ({width_m}, {depth_m})"
        )
    return np.array([[0.0, 0.0], [w, 0.0], [w, d - nd], [w - nw, d - nd], [w - nw, d], [0.0, d]])


def contains(polygon_xy: FloatArray, points_xy: FloatArray) -> np.ndarray:
    """Which points (N, 2) lie strictly inside the polygon (K, 2); even-odd rule."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    a = polygon_xy
    b = np.roll(polygon_xy, -1, axis=0)
    px, py = pts[:, 0:1], pts[:, 1:2]
    crosses = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    inside: np.ndarray = np.sum(crosses & (px < x_at), axis=1) % 2 == 1
    return inside


def distance_to_edges(polygon_xy: FloatArray, points_xy: FloatArray) -> FloatArray:
    """Distance (N,) from each point to the polygon's boundary, metres."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    a = polygon_xy[None, :, :]
    ab = (np.roll(polygon_xy, -1, axis=0) - polygon_xy)[None, :, :]
    ap = pts[:, None, :] - a
    t = np.clip(np.sum(ap * ab, axis=2) / np.sum(ab * ab, axis=2), 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab, axis=2)
    out: FloatArray = d.min(axis=1)
    return out


class _WallSlots:
    """Free stretches of each wall, so that doors, windows and shelves do not overlap."""

    def __init__(self, walls_xy: FloatArray, *, corner_margin_m: float = 0.25) -> None:
        self.start = walls_xy
        self.vec = np.roll(walls_xy, -1, axis=0) - walls_xy
        self.length = np.linalg.norm(self.vec, axis=1)
        self.taken: list[list[tuple[float, float]]] = [
            [(-1.0, corner_margin_m), (length - corner_margin_m, length + 1.0)]
            for length in self.length
        ]

    def place(
        self, rng: np.random.Generator, width_m: float, gap_m: float = 0.15
    ) -> tuple[int, float] | None:
        """A free (wall index, offset of the stretch's start) for ``width_m``, or None."""
        for _ in range(40):
            k = int(rng.choice(len(self.length), p=self.length / self.length.sum()))
            s = (
                float(rng.uniform(0.0, self.length[k] - width_m))
                if self.length[k] > width_m
                else -1
            )
            if s < 0:
                continue
            if all(s + width_m + gap_m <= lo or s >= hi + gap_m for lo, hi in self.taken[k]):
                self.taken[k].append((s, s + width_m))
                return k, s
        return None

    def point(self, k: int, s_m: float, inward_m: float = 0.0) -> tuple[float, float]:
        """The point ``s_m`` along wall ``k``, moved ``inward_m`` into the room (CCW: left)."""
        u = self.vec[k] / self.length[k]
        n = np.array([-u[1], u[0]])
        p = self.start[k] + s_m * u + inward_m * n
        return float(p[0]), float(p[1])


def make_room(
    rng: np.random.Generator,
    *,
    width_m: float,
    depth_m: float,
    height_m: float = 2.7,
    shape: str = "rect",
    notch_xy_m: tuple[float, float] | None = None,
    n_doors: int = 2,
    n_windows: int = 2,
    n_shelves: int = 2,
    n_furniture: int = 2,
    wall_clusters_per_m: float = 0.3,
    wall_edges_per_m: float = 0.3,
    n_chairs: int = 4,
    name: str = "",
) -> SimRoom:
    """Generate a furnished room.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    width_m, depth_m : float
        Outer size along x and y (the room frame has a corner at the origin).
    height_m : float
        Floor-to-ceiling height; corners span all of it.
    shape : {"rect", "L"}
        A rectangle, or an L with a corner cut out (``notch_xy_m``, by default a
        random 30-50 % of each side); the L's inner corner occludes part of the room.
    n_doors, n_windows, n_shelves : int
        Door frames (two jambs, 0 to 2.1 m), windows (two frame edges, 0.9 to 2.1 m),
        bookcases against the walls (two edges at the wall, two at the front).
    n_furniture : int
        Free-standing cabinets, desks and tables: a box whose four corners are
        vertical edges (0.7 to 1.9 m tall); each is a movable group and an obstacle.
    wall_clusters_per_m : float
        Mean number, per metre of wall, of clusters of wall edges: rows of filing
        cabinets (front edges 0.4 to 0.65 m from the wall), boards, radiators (0.6 to
        2 m wide, an edge every 0.3 to 0.5 m); the wall between clusters is bare, as in
        real offices, which is what tells two rooms of the same size apart.
    wall_edges_per_m : float
        Mean number of lone wall edges (pipes, panel seams, posters) per metre of wall;
        posters are often shorter than 0.61 m.
    n_chairs : int
        Chairs: four legs 0.45 m tall each, dropped by the memo's filter.
    name : str
        A label.

    Returns
    -------
    SimRoom
    """
    fit = _Furnishing(rng, _outline(rng, width_m, depth_m, height_m, shape, notch_xy_m), height_m)
    fit.add_corners()
    fit.add_openings(n_doors, n_windows, n_shelves)
    fit.add_wall_edges(wall_clusters_per_m, wall_edges_per_m)
    fit.add_free_standing(n_furniture, n_chairs)
    return fit.room(name)


def _outline(
    rng: np.random.Generator,
    width_m: float,
    depth_m: float,
    height_m: float,
    shape: str,
    notch_xy_m: tuple[float, float] | None,
) -> FloatArray:
    """The checked options' wall polygon; an L without ``notch_xy_m`` draws its notch."""
    if width_m <= 1.5 or depth_m <= 1.5:
        raise ValueError(f"a room must be larger than 1.5 m each way, got {width_m} x {depth_m}")
    if height_m <= DOOR_HEIGHT_M:
        raise ValueError(f"height_m must exceed the door height {DOOR_HEIGHT_M} m, got {height_m}")
    if shape not in ("rect", "L"):
        raise ValueError(f"shape must be 'rect' or 'L', got {shape!r}")
    if shape == "L" and notch_xy_m is None:
        notch_xy_m = (width_m * rng.uniform(0.3, 0.5), depth_m * rng.uniform(0.3, 0.5))
    return wall_polygon(width_m, depth_m, notch_xy_m if shape == "L" else None)


class _Furnishing:
    """A room being furnished: its walls, free wall stretches, features and obstacles.

    The ``add_*`` steps draw from ``rng`` in the order :func:`make_room` calls them.
    """

    def __init__(self, rng: np.random.Generator, walls_xy: FloatArray, height_m: float) -> None:
        self.rng = rng
        self.walls = walls_xy
        self.height_m = height_m
        self.slots = _WallSlots(walls_xy)
        self.feats: list[VerticalFeature] = []
        self.obstacles: list[Obstacle] = []

    def room(self, name: str) -> SimRoom:
        """The furnished room."""
        return SimRoom(
            self.walls, float(self.height_m), tuple(self.feats), name, tuple(self.obstacles)
        )

    def _grey(self) -> float:
        return float(self.rng.uniform(0.1, 0.95))

    def _wall_edge(
        self, k: int, s: float, z0: float, z1: float, kind: str, inward: float = 0.0
    ) -> None:
        """A feature ``s`` metres along wall ``k``, ``inward`` metres into the room."""
        x, y = self.slots.point(k, s, inward)
        self.feats.append(VerticalFeature(x, y, z0, z1, kind, self._grey()))

    def add_corners(self) -> None:
        """Corners of the building: full height."""
        for x, y in self.walls:
            self.feats.append(
                VerticalFeature(float(x), float(y), 0.0, self.height_m, "corner", self._grey())
            )

    def add_openings(self, n_doors: int, n_windows: int, n_shelves: int) -> None:
        """Door frames, windows and bookcases: each takes a stretch of wall."""
        rng, slots, height_m = self.rng, self.slots, self.height_m
        for _ in range(n_doors):
            width = float(rng.uniform(0.8, 1.0))
            slot = slots.place(rng, width)
            if slot is not None:
                for s in (slot[1], slot[1] + width):
                    self._wall_edge(slot[0], s, 0.0, DOOR_HEIGHT_M, "door")
        for _ in range(n_windows):
            width = float(rng.uniform(0.9, 1.8))
            slot = slots.place(rng, width)
            if slot is not None:
                z0, z1 = (
                    float(rng.uniform(0.8, 1.0)),
                    float(rng.uniform(1.9, min(2.3, height_m - 0.1))),
                )
                for s in (slot[1], slot[1] + width):
                    self._wall_edge(slot[0], s, z0, z1, "window")
        for _ in range(n_shelves):
            width = float(rng.uniform(0.8, 1.4))
            slot = slots.place(rng, width)
            if slot is not None:
                top = float(rng.uniform(1.6, min(2.3, height_m - 0.1)))
                depth = float(rng.uniform(0.28, 0.4))
                for s in (slot[1], slot[1] + width):
                    self._wall_edge(slot[0], s, 0.0, top, "shelf")
                # The front: its two sides and the uprights between its sections.
                sections = max(1, round(width / 0.45))
                for s in np.linspace(slot[1], slot[1] + width, sections + 1):
                    self._wall_edge(slot[0], float(s), 0.0, top, "shelf", inward=depth)

    def add_wall_edges(self, clusters_per_m: float, edges_per_m: float) -> None:
        """Other wall edges: clusters (cabinets, boards, radiators), then lone ones.

        Bare wall is left between the clusters; the lone ones are pipes, panel seams and
        posters.
        """
        rng, slots, height_m = self.rng, self.slots, self.height_m
        perimeter = float(slots.length.sum())
        for _ in range(int(rng.poisson(clusters_per_m * perimeter))):
            width = float(rng.uniform(0.6, 2.0))
            slot = slots.place(rng, width)
            if slot is None:
                continue
            self._add_cluster(slot, width)
        for _ in range(int(rng.poisson(edges_per_m * perimeter))):
            slot = slots.place(rng, 0.05, gap_m=0.05)
            if slot is None:
                continue
            kind = str(rng.choice(["pipe", "seam", "poster"]))
            if kind == "poster":
                z0 = float(rng.uniform(0.8, 1.4))
                z1 = z0 + float(rng.uniform(0.4, 1.0))
            else:
                z0, z1 = 0.0, height_m
            self._wall_edge(slot[0], slot[1], z0, min(z1, height_m), kind)

    def _add_cluster(self, slot: tuple[int, float], width: float) -> None:
        """One cluster of wall edges on the stretch ``slot`` of ``width`` metres."""
        rng, height_m = self.rng, self.height_m
        kind = str(rng.choice(["cabinet", "board", "radiator"], p=[0.5, 0.3, 0.2]))
        # Depth of the cluster's front from the wall: a row of filing cabinets stands
        # out 0.4-0.65 m (its back corners meet the wall), a radiator ~0.1 m, a board is flat.
        if kind == "cabinet":
            z0, z1 = 0.0, float(rng.uniform(0.9, 2.0))
            inward = float(rng.uniform(0.4, 0.65))
            for s_m in (slot[1], slot[1] + width):
                self._wall_edge(slot[0], s_m, z0, min(z1, height_m), kind)
        elif kind == "board":
            z0 = float(rng.uniform(0.7, 1.0))
            z1 = z0 + float(rng.uniform(0.7, 1.2))
            inward = 0.0
        else:
            z0, z1 = 0.1, float(rng.uniform(0.8, 1.0))
            inward = float(rng.uniform(0.08, 0.15))
        n_edges = max(2, round(width / float(rng.uniform(0.3, 0.5))) + 1)
        for s_m in np.linspace(slot[1], slot[1] + width, n_edges):
            s_m = float(s_m + rng.normal(0.0, 0.03))
            self._wall_edge(slot[0], s_m, z0, min(z1, height_m), kind, inward=inward)

    def add_free_standing(self, n_furniture: int, n_chairs: int) -> None:
        """Furniture (boxes with four vertical corner edges, obstacles), then chairs."""
        rng, walls, feats, obstacles = self.rng, self.walls, self.feats, self.obstacles
        group = 0
        for _ in range(n_furniture):
            size = (float(rng.uniform(0.5, 1.6)), float(rng.uniform(0.4, 0.9)))
            top = float(rng.choice([0.75, 1.1, 1.4, 1.9], p=[0.5, 0.25, 0.15, 0.1]))
            box = _place_box(rng, walls, size, [o.footprint_xy for o in obstacles])
            if box is None:
                continue
            obstacles.append(Obstacle(box, top, group))
            kind = "furniture"
            for x, y in box:
                feats.append(
                    VerticalFeature(float(x), float(y), 0.0, top, kind, self._grey(), group)
                )
            group += 1
        for _ in range(n_chairs):
            box = _place_box(rng, walls, (0.45, 0.45), [o.footprint_xy for o in obstacles])
            if box is None:
                continue
            for x, y in box:
                feats.append(
                    VerticalFeature(float(x), float(y), 0.0, 0.45, "chair", self._grey(), group)
                )
            group += 1


def _place_box(
    rng: np.random.Generator,
    walls_xy: FloatArray,
    size_m: tuple[float, float],
    others: list[FloatArray],
    *,
    clearance_m: float = 0.4,
) -> FloatArray | None:
    """A random footprint (4, 2) inside the walls, clear of the walls and of ``others``."""
    lo, hi = walls_xy.min(axis=0), walls_xy.max(axis=0)
    half = np.array(size_m) / 2.0
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    for _ in range(50):
        centre = rng.uniform(lo + clearance_m, hi - clearance_m)
        theta = float(rng.choice([0.0, math.pi / 2])) + float(rng.normal(0.0, 0.15))
        box = Pose2(float(centre[0]), float(centre[1]), theta).apply(corners)
        if not np.all(contains(walls_xy, box)):
            continue
        if np.min(distance_to_edges(walls_xy, box)) < clearance_m:
            continue
        if any(np.linalg.norm(o.mean(axis=0) - centre) < clearance_m + 1.2 for o in others):
            continue
        return box
    return None


def similar_rooms(
    rng: np.random.Generator,
    n: int,
    *,
    width_m: float,
    depth_m: float,
    jitter_m: float = 0.25,
    shape: str = "rect",
) -> list[SimRoom]:
    """``n`` differently furnished rooms of nearly the same size (like the memo's 913 and 914).

    Each side is ``width_m`` / ``depth_m`` plus a uniform jitter of up to ``jitter_m``.
    """
    rooms = []
    for i in range(n):
        w = width_m + float(rng.uniform(-jitter_m, jitter_m))
        d = depth_m + float(rng.uniform(-jitter_m, jitter_m))
        rooms.append(make_room(rng, width_m=w, depth_m=d, shape=shape, name=f"similar-{i}"))
    return rooms


def make_building(rng: np.random.Generator, n_rooms: int) -> list[SimRoom]:
    """``n_rooms`` rooms of assorted sizes and shapes (rectangles and Ls, 3.5 to 10 m)."""
    rooms = []
    for i in range(n_rooms):
        w, d = float(rng.uniform(3.5, 10.0)), float(rng.uniform(3.0, 7.0))
        shape = "L" if rng.random() < 0.3 else "rect"
        furniture = int(rng.integers(1, 5))
        rooms.append(
            make_room(
                rng, width_m=w, depth_m=d, shape=shape, n_furniture=furniture, name=f"room-{i}"
            )
        )
    return rooms


def random_pose_in(room: SimRoom, rng: np.random.Generator, *, clearance_m: float = 0.5) -> Pose2:
    """A random robot pose (room_from_scan) inside the room, clear of walls and furniture."""
    walls = np.asarray(room.walls_xy, dtype=np.float64)
    lo, hi = walls.min(axis=0), walls.max(axis=0)
    for _ in range(1000):
        p = rng.uniform(lo, hi).reshape(1, 2)
        if not contains(walls, p)[0] or distance_to_edges(walls, p)[0] < clearance_m:
            continue
        if any(
            contains(o.footprint_xy, p)[0] or distance_to_edges(o.footprint_xy, p)[0] < clearance_m
            for o in room.obstacles
        ):
            continue
        return Pose2(float(p[0, 0]), float(p[0, 1]), float(rng.uniform(-math.pi, math.pi)))
    raise ValueError(
        f"no free spot {clearance_m} m clear of walls and furniture; lower clearance_m"
    )
