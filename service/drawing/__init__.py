"""Every picture the daemon draws, as SVG (and the room model also as PNG): a room model, a
scan over a model at a pose, the building. Arrays and poses in, text or bytes out: no store,
no web (the image endpoints and the dashboard pages call these)."""

from service.drawing.building import (
    BuildingPicture,
    Link,
    RobotSpot,
    RoomCells,
    building_svg,
    draw_building,
    room_cells,
)
from service.drawing.chart import history_svg
from service.drawing.overlay import overlay_svg
from service.drawing.room import Mark, PictureTooLarge, RoomPicture, room_png, room_svg

__all__ = [
    "BuildingPicture",
    "Link",
    "Mark",
    "PictureTooLarge",
    "RobotSpot",
    "RoomCells",
    "RoomPicture",
    "building_svg",
    "draw_building",
    "history_svg",
    "overlay_svg",
    "room_cells",
    "room_png",
    "room_svg",
]
