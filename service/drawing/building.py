"""The building: every room's model drawn where the layout places it
(:func:`roomrec_core.layout.layout_rooms`), the map's edges as lines with their traversal
counts, each robot at its last pose. Rooms link to their pages when ``room_href`` is given.

Built for a thousand rooms: a room is one group of at most six paths (one per grey level) in
its own frame, in whole centimetres (:func:`room_cells`, which a caller may keep per model
state), placed by the group's transform.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2
from service.drawing import svg
from service.drawing.room import PX_PER_M, RoomPicture, greys
from service.drawing.svg import INK, Frame, num

MARGIN_M = 2.0
LABEL_M = 0.6  # least text height in the building, metres (more in a large one)
SHOWN_MAX_PX = 1400.0  # the picture's larger side as first shown, pixels


@dataclass(frozen=True)
class Link:
    """A map edge between rooms ``a`` and ``b``; ``measured`` when its transform is known."""

    a: int
    b: int
    traversals: int
    kind: str
    measured: bool


@dataclass(frozen=True)
class RobotSpot:
    """A robot's last pose (``room_from_robot``, in room ``room_id``) and a caption."""

    robot_id: str
    room_id: int
    pose: Pose2
    caption: str


@dataclass(frozen=True)
class RoomCells:
    """One room ready to be placed: its cells drawn in its own frame (:func:`room_cells`),
    the box round its points and their centre (room frame, metres)."""

    room_id: int
    title: str
    cells: str
    extent: tuple[float, float, float, float]
    centre_xy: tuple[float, float]


def room_cells(room: RoomPicture) -> RoomCells:
    """The room's cells in its own frame (whole centimetres, y up) as one path per grey
    level (six), darker = heavier."""
    bins = (np.minimum(greys(room.weights) // 40, 5) * 40).astype(np.uint8)  # 0, 40, ..., 200
    side = max(1, round(room.cell_size_m * 100))
    corners = np.rint((room.points_xy - room.cell_size_m / 2) * 100).astype(np.int64)
    step = f"h{side}v{side}h-{side}z"
    paths = []
    for g in sorted(set(bins.tolist())):
        d = "".join([f"M{x} {y}{step}" for x, y in corners[bins == g].tolist()])
        paths.append(f'<path fill="rgb({g},{g},{g})" d="{d}"/>')
    pts = room.points_xy
    if len(pts):
        (x0, y0), (x1, y1) = pts.min(axis=0).tolist(), pts.max(axis=0).tolist()
        cx, cy = pts.mean(axis=0).tolist()
    else:
        x0 = y0 = x1 = y1 = cx = cy = 0.0
    return RoomCells(room.room_id, room.title, "".join(paths), (x0, y0, x1, y1), (cx, cy))


def _placed(
    rooms: Sequence[RoomCells], placed: Mapping[int, Pose2]
) -> tuple[FloatArray, FloatArray]:
    """Every room's box corners, shape (4 n, 2), and centre, shape (n, 2), in the building
    frame (all rooms at once: one array operation, not a thousand small ones)."""
    if not rooms:
        return np.empty((0, 2)), np.empty((0, 2))
    where = [placed.get(r.room_id, Pose2()) for r in rooms]
    theta = np.array([p.theta for p in where])
    shift = np.array([[p.x, p.y] for p in where])
    box = np.array([r.extent for r in rooms])  # x0, y0, x1, y1
    local = np.stack(
        [
            box[:, [0, 1]],
            box[:, [2, 1]],
            box[:, [2, 3]],
            box[:, [0, 3]],
            np.array([r.centre_xy for r in rooms]),
        ],
        axis=1,
    )  # (n, 5, 2): the four corners, the centre
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x = c * local[..., 0] - s * local[..., 1] + shift[:, None, 0]
    y = s * local[..., 0] + c * local[..., 1] + shift[:, None, 1]
    out = np.stack([x, y], axis=-1)
    return out[:, :4].reshape(-1, 2), out[:, 4]


def _room_group(frame: Frame, room: RoomCells, where: Pose2, href: str | None) -> str:
    """The room's cells placed by ``where`` (building_from_room): one group transform."""
    c, s = math.cos(where.theta), math.sin(where.theta)
    k = frame.px_per_m / 100.0  # the cells are in centimetres
    matrix = (
        f"matrix({c * k:.6g} {-s * k:.6g} {-s * k:.6g} {-c * k:.6g} "
        f"{num(float(frame.u(where.x)))} {num(float(frame.v(where.y)))})"
    )
    body = (
        f'<g class="room" data-room="{room.room_id}" transform="{matrix}">'
        f"<title>{escape(room.title)}</title>{room.cells}</g>"
    )
    return f"<a href={quoteattr(href)}>{body}</a>" if href else body


def label_px(frame: Frame) -> float:
    """The labels' height: :data:`LABEL_M`, or more so that they read in a large building."""
    return max(LABEL_M * frame.px_per_m, 0.016 * max(frame.width, frame.height))


def _links(frame: Frame, links: Sequence[Link], centres: Mapping[int, FloatArray]) -> list[str]:
    size = label_px(frame)
    count = svg.attributes(fill="#2166ac", text_anchor="middle")
    out = []
    for link in links:
        if link.a not in centres or link.b not in centres:
            continue
        (xa, ya), (xb, yb) = centres[link.a].tolist(), centres[link.b].tolist()
        dash = "" if link.measured else f' stroke-dasharray="{num(size)} {num(size / 2)}"'
        out.append(
            f'<g class="edge"><title>rooms {link.a} - {link.b} ({escape(link.kind)}): '
            f"{link.traversals} traversals</title>"
            f'<path d="M{frame.uv(xa, ya)}L{frame.uv(xb, yb)}" stroke="#4393c3" '
            f'stroke-width="{num(size / 5)}" fill="none"{dash}/>'
            + svg.text(
                frame,
                (xa + xb) / 2,
                (ya + yb) / 2,
                str(link.traversals),
                size=size * 0.8,
                extra=count,
            )
            + "</g>"
        )
    return out


def _robots(frame: Frame, robots: Sequence[RobotSpot], placed: Mapping[int, Pose2]) -> list[str]:
    out = []
    for r in robots:
        if r.room_id not in placed:
            continue
        at = placed[r.room_id] @ r.pose
        size_m = label_px(frame) / frame.px_per_m
        out.append(
            f'<g class="robot-spot" data-robot={quoteattr(r.robot_id)}>'
            + svg.robot(frame, at, size_m=size_m * 1.2, label=r.caption)
            + svg.text(
                frame,
                at.x + size_m,
                at.y + size_m,
                r.robot_id,
                size=size_m * frame.px_per_m,
                fill=svg.ROBOT,
                font_weight="bold",
            )
            + "</g>"
        )
    return out


@dataclass(frozen=True)
class BuildingPicture:
    """The building drawn without its robots (which move with every scan): the rooms, edges
    and labels, ready to take the robots of the moment (:meth:`with_robots`)."""

    frame: Frame
    placed: Mapping[int, Pose2]
    head: str
    tail: str

    def with_robots(self, robots: Sequence[RobotSpot]) -> str:
        return svg.join([self.head, *_robots(self.frame, robots, self.placed), self.tail])


def draw_building(
    rooms: Sequence[RoomCells],
    placed: Mapping[int, Pose2],
    *,
    links: Sequence[Link] = (),
    room_href: Callable[[int], str] | None = None,
    title: str = "the building",
) -> BuildingPicture:
    """The building's rooms at ``placed`` (building_from_room), 100 units per metre, shown
    with its larger side at most :data:`SHOWN_MAX_PX` pixels; edges between the rooms'
    centres."""
    corners, centre_xy = _placed(rooms, placed)
    centres = {r.room_id: c for r, c in zip(rooms, centre_xy, strict=True)}
    frame = Frame.around(corners, margin_m=MARGIN_M, px_per_m=PX_PER_M)
    shown = min(40.0, SHOWN_MAX_PX / max(frame.width_m, frame.height_m))
    size = label_px(frame)
    look = svg.attributes(fill=INK, text_anchor="middle", class_="room-label")
    labels = [
        svg.text(frame, float(c[0]), float(c[1]), str(rid), size=size, extra=look)
        for rid, c in centres.items()
    ]
    groups = [
        _room_group(
            frame, r, placed.get(r.room_id, Pose2()), room_href(r.room_id) if room_href else None
        )
        for r in rooms
    ]
    head = svg.join(
        [
            frame.open(title, css_class="building", display_px_per_m=shown),
            f'<rect width="{frame.width:.1f}" height="{frame.height:.1f}" fill="white"/>',
            *groups,
            *_links(frame, links, centres),
            *labels,
        ]
    )
    return BuildingPicture(frame, dict(placed), head, svg.join([svg.scale_bar(frame), "</svg>"]))


def building_svg(
    rooms: Sequence[RoomPicture],
    placed: Mapping[int, Pose2],
    *,
    links: Sequence[Link] = (),
    robots: Sequence[RobotSpot] = (),
    room_href: Callable[[int], str] | None = None,
    title: str = "the building",
) -> str:
    """The building as SVG with its robots (see :func:`draw_building`)."""
    pieces = [room_cells(r) for r in rooms]
    picture = draw_building(pieces, placed, links=links, room_href=room_href, title=title)
    return picture.with_robots(robots)
