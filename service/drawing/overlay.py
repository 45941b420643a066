"""A scan drawn over the model it was matched to, at the recognized pose: the model in light
greys, the scan's cells as dots (green: a model point within the match radius, red: none),
the robot where the pose puts it, and the discriminating places of an ambiguous answer."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.overlay import Overlay
from service.drawing import svg
from service.drawing.room import PX_PER_M, RoomPicture, greys, mark_symbol
from service.drawing.svg import MATCHED, UNMATCHED, Frame, num

DISCRIMINATING = "#7b3294"  # purple


def _light_cells(frame: Frame, picture: RoomPicture) -> list[str]:
    """The model in six light grey levels (one path each), heavier darker."""
    if len(picture.points_xy) == 0:
        return []
    levels = 120 + (greys(picture.weights) * 115) // 220  # 120 (heaviest) .. 235
    bins = np.round(levels / 23).astype(np.int64) * 23
    out = []
    for g in sorted(set(bins.tolist())):
        d = svg.cells_path(frame, picture.points_xy[bins == g], picture.cell_size_m)
        out.append(f'<path class="model" fill="rgb({g},{g},{g})" d="{d}"/>')
    return out


def _dots(frame: Frame, cells_xy: FloatArray, css_class: str, colour: str, r_m: float) -> str:
    r = num(r_m * frame.px_per_m)
    return "".join(
        f'<circle class="{css_class}" cx="{num(float(frame.u(x)))}" cy="{num(float(frame.v(y)))}" '
        f'r="{r}" fill="{colour}"/>'
        for x, y in cells_xy.tolist()
    )


def _diamonds(frame: Frame, places_xy: FloatArray, size_m: float) -> str:
    s = size_m * frame.px_per_m
    return "".join(
        f'<path class="discriminating" d="M{num(float(frame.u(x)))} {num(float(frame.v(y)) - s)}'
        f'l{num(s)} {num(s)}l{num(-s)} {num(s)}l{num(-s)} {num(-s)}z" fill="none" '
        f'stroke="{DISCRIMINATING}" stroke-width="{num(s / 4)}"/>'
        for x, y in places_xy.tolist()
    )


def overlay_svg(
    picture: RoomPicture,
    laid: Overlay,
    *,
    room_from_scan: Pose2,
    discriminating_scan_xy: FloatArray | None = None,
    title: str = "",
    px_per_m: float = PX_PER_M,
    display_px_per_m: float | None = None,
) -> str:
    """The overlay as SVG.

    Parameters
    ----------
    picture : RoomPicture
        The model (room frame).
    laid : Overlay
        The scan's cells in the room frame and which are matched
        (:func:`roomrec_core.overlay.overlay`).
    room_from_scan : Pose2
        The pose the scan is laid at: the robot is drawn there.
    discriminating_scan_xy : ndarray, shape (K, 2), optional
        Places (scan frame) where an ambiguous answer's candidates differ.
    """
    places = np.empty((0, 2)) if discriminating_scan_xy is None else discriminating_scan_xy
    places_room = room_from_scan.apply(places) if len(places) else np.empty((0, 2))
    robot_xy = np.array([[room_from_scan.x, room_from_scan.y]])
    framed = RoomPicture(
        picture.room_id,
        picture.title,
        picture.points_xy,
        picture.weights,
        picture.cell_size_m,
        picture.marks,
        extra_xy=np.vstack([laid.cells_room_xy.reshape(-1, 2), places_room, robot_xy]),
    )
    r_m = picture.cell_size_m / 3
    n_matched = int(laid.matched.sum())
    n_unmatched = len(laid.matched) - n_matched
    entries = _legend(n_matched, n_unmatched, laid.radius_m, len(places_room))
    frame = framed.frame(px_per_m).with_legend(len(entries))
    return svg.join(
        [
            frame.open(
                title or picture.title, css_class="overlay", display_px_per_m=display_px_per_m
            ),
            f'<rect width="{frame.width:.1f}" height="{frame.height:.1f}" fill="white"/>',
            *_light_cells(frame, picture),
            svg.axes(frame),
            *(mark_symbol(frame, m) for m in picture.marks),
            _dots(frame, laid.cells_room_xy[laid.matched], "matched", MATCHED, r_m),
            _dots(frame, laid.cells_room_xy[~laid.matched], "unmatched", UNMATCHED, r_m),
            _diamonds(frame, places_room, picture.cell_size_m * 0.5),
            svg.robot(frame, room_from_scan, size_m=0.45, label="the robot, at this pose"),
            svg.scale_bar(frame),
            svg.legend(frame, entries),
            "</svg>",
        ]
    )


def _legend(
    matched: int, unmatched: int, radius_m: float, places: int
) -> Sequence[tuple[str, str]]:
    entries = [
        (MATCHED, f"{matched} scan cells with a model point within {radius_m:.2f} m"),
        (UNMATCHED, f"{unmatched} scan cells without"),
        ("#bbbbbb", "the model (darker = heavier)"),
    ]
    if places:
        entries.append((DISCRIMINATING, f"{places} places where the candidates differ"))
    return entries
