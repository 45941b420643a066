"""The image endpoints' pictures of a weighted room model (darker = heavier, as in the memo's
figures), drawn by :mod:`service.drawing`."""

from __future__ import annotations

from collections.abc import Sequence

from roomrec_core.geometry import FloatArray
from service.drawing import Mark, PictureTooLarge, RoomPicture
from service.drawing import room_png as draw_png
from service.drawing import room_svg as draw_svg
from service.store import AnnotationRecord, Invalid


def picture(
    room_id: int,
    points_xy: FloatArray,
    weights: FloatArray,
    *,
    cell_size_m: float,
    title: str = "",
    annotations: Sequence[AnnotationRecord] = (),
) -> RoomPicture:
    """What is drawn of a room: its points, their current weights, its annotations."""
    marks = tuple(Mark(a.kind, a.label, a.x, a.y) for a in annotations)
    return RoomPicture(room_id, title, points_xy, weights, cell_size_m, marks)


def room_svg(
    points_xy: FloatArray,
    weights: FloatArray,
    *,
    cell_size_m: float,
    title: str = "",
    annotations: Sequence[AnnotationRecord] = (),
) -> str:
    """An SVG of the model: one square per point, y up, 100 px per metre."""
    pic = picture(
        0, points_xy, weights, cell_size_m=cell_size_m, title=title, annotations=annotations
    )
    return draw_svg(pic)


def room_png(
    points_xy: FloatArray,
    weights: FloatArray,
    *,
    cell_size_m: float,
    px_per_m: float = 40.0,
    max_pixels: int | None = None,
) -> bytes:
    """A PNG of the model: one square per point, y up, ``px_per_m`` pixels per metre.

    ``Invalid`` (nothing drawn) when the picture would hold more than ``max_pixels``.
    """
    pic = picture(0, points_xy, weights, cell_size_m=cell_size_m)
    try:
        return draw_png(pic, px_per_m=px_per_m, max_pixels=max_pixels)
    except PictureTooLarge as exc:
        raise Invalid(str(exc)) from None
