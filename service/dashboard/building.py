"""The building page's content: every active room drawn where the map's measured transforms
place it, the edges with their traversal counts, each robot at its last pose with its
tracking state and the time since its last scan, the counts and the health."""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime

from roomrec_core import model as core_model
from roomrec_core.geometry import Pose2
from roomrec_core.layout import MeasuredEdge, layout_rooms, spanning_forest
from service.dashboard.health import Health, health
from service.drawing import (
    BuildingPicture,
    Link,
    RobotSpot,
    RoomCells,
    RoomPicture,
    draw_building,
    room_cells,
)
from service.metrics import Metrics
from service.settings import Settings
from service.store import (
    EdgeRecord,
    ModelKey,
    Page,
    RobotRecord,
    RoomRecord,
    ScanFilter,
    ScanSummary,
    Store,
)

ROBOTS_SHOWN = 500  # robots read for the page (one page of the robots list each)
LATEST_SCANS = 10


def room_href(room_id: int) -> str:
    return f"/dashboard/rooms/{room_id}"


@dataclass(frozen=True)
class RobotRow:
    """A robot as the page lists it."""

    robot_id: str
    room_id: int | None
    pose: Pose2 | None
    state: str
    last_scan_id: int | None
    since_last_scan_s: float | None
    placed: bool


@dataclass(frozen=True)
class BuildingView:
    svg: str
    rooms: Sequence[RoomRecord]
    edges: Sequence[EdgeRecord]
    robots: Sequence[RobotRow]
    robots_total: int
    stats: dict[str, object]
    latest_scans: Page[ScanSummary]
    health: Health
    database_bytes: int
    parts: int  # the connected parts of the layout (1: every room related to every other)


def tracking_state(robot: RobotRecord) -> str:
    """``tracked`` (one confirmed hypothesis), ``ambiguous: n hypotheses``, ``unconfirmed``
    (one, waiting for the next scan), ``lost`` (none) or ``dead reckoning`` (a pose, no
    hypothesis)."""
    hyps = robot.hypotheses
    if len(hyps) > 1:
        return f"ambiguous: {len(hyps)} hypotheses"
    if len(hyps) == 1:
        return "tracked" if hyps[0].confirmed else "unconfirmed"
    return "dead reckoning" if robot.pose is not None and robot.room_id is not None else "lost"


def _robots(store: Store, now: datetime) -> tuple[list[RobotRecord], int]:
    robots: list[RobotRecord] = []
    cursor: str | None = None
    total = 0
    while len(robots) < ROBOTS_SHOWN:
        page = store.list_robots(limit=min(100, ROBOTS_SHOWN - len(robots)), cursor=cursor)
        robots += page.items
        total, cursor = page.count, page.next_cursor
        if cursor is None:
            break
    return robots, total


def _since(now: datetime, then: datetime | None) -> float | None:
    return None if then is None else max(0.0, (now - then).total_seconds())


CellsKey = tuple[ModelKey, int]  # a model's state and the decay minute (0 without decay)


class _Drawn:
    """What is kept per store between page loads: each room's cells by model state (a
    model's state is its key and, under time decay, the minute), and the last building
    with the state of the world it was drawn from. Bounded; thread-safe."""

    def __init__(self, rooms: int = 4096) -> None:
        self.rooms = rooms
        self.lock = threading.Lock()
        self.cells: OrderedDict[CellsKey, RoomCells] = OrderedDict()
        self.last: tuple[Hashable, _Laid] | None = None

    def cells_of(self, keys: Sequence[CellsKey]) -> dict[CellsKey, RoomCells]:
        with self.lock:
            return {k: self.cells[k] for k in keys if k in self.cells}

    def keep(self, drawn: dict[CellsKey, RoomCells]) -> None:
        with self.lock:
            self.cells.update(drawn)
            for key in drawn:
                self.cells.move_to_end(key)
            while len(self.cells) > self.rooms:
                self.cells.popitem(last=False)


DRAWN: weakref.WeakKeyDictionary[Store, _Drawn] = weakref.WeakKeyDictionary()
_DRAWN_LOCK = threading.Lock()
DECAY_REDRAW_S = 60.0


def _drawn(store: Store) -> _Drawn:
    with _DRAWN_LOCK:
        if store not in DRAWN:
            DRAWN[store] = _Drawn()
        return DRAWN[store]


def _pieces(
    store: Store, settings: Settings, rooms: Sequence[RoomRecord], bucket: int
) -> list[RoomCells]:
    """Every active room's cells: kept ones as they are, the others drawn from their
    models (read from the store) with their weights as of now."""
    drawn = _drawn(store)
    keys = {r.id: (ModelKey(r.id, r.version, r.origin_scan_id), bucket) for r in rooms}
    held = drawn.cells_of(list(keys.values()))
    missing = [k[0] for k in keys.values() if k not in held]
    if missing:
        now_s = store.clock().timestamp()
        config = settings.maintenance_config()
        new: dict[CellsKey, RoomCells] = {}
        for rid, vm in store.models_at(missing).items():
            m = vm.model
            weights = core_model.current_weights(m, now_s=now_s, config=config)
            new[(vm.key, bucket)] = room_cells(
                RoomPicture(rid, "", m.points_xy, weights, m.cell_size_m)
            )
        drawn.keep(new)
        held.update(new)
    # a model read newer than the map's key is drawn too; a room merged or deleted since
    # the map was read is left out
    by_room = {key[0].room_id: cells for key, cells in held.items()}
    return [
        replace(by_room[r.id], title=r.name or f"room {r.id}") for r in rooms if r.id in by_room
    ]


def measured_edges(edges: Sequence[EdgeRecord]) -> list[MeasuredEdge]:
    return [
        MeasuredEdge(e.a, e.b, e.a_from_b, observations=e.observations, sigma_m=e.sigma_m)
        for e in edges
        if e.a_from_b is not None
    ]


@dataclass(frozen=True)
class _Laid:
    """The building drawn for one state of the world: the picture, the rooms' places and
    how many connected parts the layout has."""

    picture: BuildingPicture
    parts: int


def _bucket(settings: Settings, now_s: float) -> int:
    """The minute under time decay (the weights fade: drawn again each minute), else 0."""
    fading = settings.maintenance_config().scheme == "time_decay"
    return int(now_s // DECAY_REDRAW_S) if fading else 0


def _state(rooms: Sequence[RoomRecord], edges: Sequence[EdgeRecord], bucket: int) -> Hashable:
    """What the picture depends on, but the robots."""
    return (
        tuple((r.id, r.version, r.origin_scan_id, r.name) for r in rooms),
        tuple(
            (e.id, e.a, e.b, e.kind, e.traversals, e.a_from_b, e.sigma_m, e.observations)
            for e in edges
        ),
        bucket,
    )


def _lay_out(
    store: Store,
    settings: Settings,
    rooms: Sequence[RoomRecord],
    edges: Sequence[EdgeRecord],
    bucket: int,
) -> _Laid:
    """Place the rooms and draw them (each room's cells drawn only when its model changed)."""
    pieces = _pieces(store, settings, rooms, bucket)
    measured = measured_edges(edges)
    placed = layout_rooms(
        [p.room_id for p in pieces], measured, extents={p.room_id: p.extent for p in pieces}
    )
    links = [Link(e.a, e.b, e.traversals, e.kind, e.a_from_b is not None) for e in edges]
    picture = draw_building(pieces, placed, links=links, room_href=room_href)
    return _Laid(picture, len(placed) - len(spanning_forest(placed, measured)))


def building_view(store: Store, settings: Settings, metrics: Metrics) -> BuildingView:
    """Read and lay out the building as it is now (drawn again only when it changed)."""
    now = store.clock()
    rooms, edges = store.world_map()
    bucket = _bucket(settings, now.timestamp())
    key = _state(rooms, edges, bucket)
    drawn = _drawn(store)
    last = drawn.last
    if last is not None and last[0] == key:
        laid = last[1]
    else:
        laid = _lay_out(store, settings, rooms, edges, bucket)
        drawn.last = (key, laid)
    placed = laid.picture.placed
    robots, robots_total = _robots(store, now)
    rows = [
        RobotRow(
            robot_id=r.robot_id,
            room_id=r.room_id,
            pose=r.pose,
            state=tracking_state(r),
            last_scan_id=r.last_scan_id,
            since_last_scan_s=_since(now, r.last_taken_at or r.updated_at),
            placed=r.room_id in placed and r.pose is not None,
        )
        for r in robots
    ]
    spots = [
        RobotSpot(r.robot_id, r.room_id, r.pose, f"{r.robot_id}: {r.state}")
        for r in rows
        if r.placed and r.room_id is not None and r.pose is not None
    ]
    return BuildingView(
        svg=laid.picture.with_robots(spots),
        rooms=rooms,
        edges=edges,
        robots=rows,
        robots_total=robots_total,
        stats=store.stats(),
        latest_scans=store.list_scans(ScanFilter(), limit=LATEST_SCANS),
        health=health(metrics.registry),  # the metrics' clock is the system's
        database_bytes=store.database_size_bytes(),
        parts=laid.parts,
    )
