"""Rooms: their models, names, pictures and annotations."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Query, Response

from roomrec_core import model as core_model
from service.api import convert, images
from service.api import listings as ls
from service.api import schemas as s
from service.api.auth import ADMIN, READER
from service.api.deps import Cursor, IdPath, Limit, SettingsDep, StoreDep
from service.api.errors import ERRORS
from service.api.inputs import check_point, scan_limits
from service.settings import Settings
from service.store import RoomState, Store

router = APIRouter(prefix="/v1/rooms", tags=["rooms"], responses=ERRORS)


def _current_weights(
    store: Store, settings: Settings, room_id: int
) -> tuple[RoomState, np.ndarray]:
    """The room and its points' weights as of now (decay applied)."""
    state = store.get_room(room_id)
    weights = core_model.current_weights(
        state.model, now_s=store.clock().timestamp(), config=settings.maintenance_config()
    )
    return state, weights


@router.get("", dependencies=[READER])
def list_rooms(
    store: StoreDep,
    include_merged: bool = Query(False, description="Also list rooms absorbed by a merge."),
) -> s.RoomList:
    """The rooms of the world model."""
    rooms = [convert.room(r) for r in store.list_rooms(include_merged=include_merged)]
    return s.RoomList(data=rooms, count=len(rooms))


@router.get("/{room_id}", dependencies=[READER])
def get_room(room_id: IdPath, store: StoreDep, settings: SettingsDep) -> s.RoomDetail:
    """A room with its model points ``[x, y, weight]`` (current weights) and annotations."""
    state, weights = _current_weights(store, settings, room_id)
    pts = np.column_stack([state.model.points_xy, weights]).tolist()
    return s.RoomDetail(
        **convert.room(state.record).model_dump(),
        points=pts,
        annotations=[convert.annotation(a) for a in store.annotations(room_id)],
    )


@router.get("/{room_id}/history", dependencies=[READER])
def get_room_history(
    room_id: IdPath, store: StoreDep, limit: Limit = 50, cursor: Cursor = None
) -> ls.RoomHistoryOut:
    """The room's model versions over time (newest first, with what changed each one) and
    the merges it took part in."""
    return convert.room_history(store.room_history(room_id, limit, cursor))


@router.get("/{room_id}/look-alikes", dependencies=[READER])
def get_room_look_alikes(room_id: IdPath, store: StoreDep) -> s.LookAlikeList:
    """The places the room's model fits that are not the same place (best share first), as
    the last merge job found them: a lost robot there is told them apart or ``ambiguous``."""
    rows = [
        s.LookAlikeOut(
            other_room_id=r.other_room_id,
            other_from_room=s.Pose(
                x=r.other_from_room.x, y=r.other_from_room.y, theta=r.other_from_room.theta
            ),
            share=r.share,
            found_at=r.found_at,
        )
        for r in store.look_alikes_of(room_id)
    ]
    return s.LookAlikeList(data=rows, count=len(rows))


@router.patch("/{room_id}", dependencies=[ADMIN])
def update_room(room_id: IdPath, body: s.RoomPatch, store: StoreDep) -> s.RoomOut:
    """Rename a room."""
    return convert.room(store.rename_room(room_id, body.name))


@router.delete("/{room_id}", status_code=204, dependencies=[ADMIN])
def delete_room(room_id: IdPath, store: StoreDep) -> Response:
    """Delete a room, its annotations and its edges (scans keep their data, room unset)."""
    store.delete_room(room_id)
    return Response(status_code=204)


@router.get(
    "/{room_id}/image.svg",
    dependencies=[READER],
    response_class=Response,
    responses={200: {"content": {"image/svg+xml": {}}, "description": "the model, SVG"}},
)
def room_image_svg(room_id: IdPath, store: StoreDep, settings: SettingsDep) -> Response:
    """The weighted model as SVG, darker = heavier, with the origin and axes (x red, y
    green), a scale bar in metres, a legend of the weights and the annotations."""
    state, weights = _current_weights(store, settings, room_id)
    svg = images.room_svg(
        state.model.points_xy,
        weights,
        cell_size_m=state.model.cell_size_m,
        title=state.record.name or f"room {room_id}",
        annotations=store.annotations(room_id),
    )
    return Response(svg, media_type="image/svg+xml")


@router.get(
    "/{room_id}/image.png",
    dependencies=[READER],
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "the model, PNG"}},
)
def room_image_png(
    room_id: IdPath,
    store: StoreDep,
    settings: SettingsDep,
    px_per_m: float = Query(40.0, gt=0, le=400, description="Pixels per metre."),
) -> Response:
    """The weighted model as PNG, darker = heavier, with the axes and a scale bar."""
    state, weights = _current_weights(store, settings, room_id)
    png = images.room_png(
        state.model.points_xy,
        weights,
        cell_size_m=state.model.cell_size_m,
        px_per_m=px_per_m,
        max_pixels=settings.max_render_pixels,
    )
    return Response(png, media_type="image/png")


@router.post("/{room_id}/annotations", status_code=201, dependencies=[ADMIN])
def create_annotation(
    room_id: IdPath, body: s.AnnotationIn, store: StoreDep, settings: SettingsDep
) -> s.AnnotationOut:
    """Mark a place in the room (room frame): a door, a charger, a shelf."""
    check_point("the annotation (x, y)", body.x, body.y, limits=scan_limits(settings))
    return convert.annotation(
        store.add_annotation(room_id, kind=body.kind, label=body.label, x=body.x, y=body.y)
    )


@router.delete("/{room_id}/annotations/{annotation_id}", status_code=204, dependencies=[ADMIN])
def delete_annotation(room_id: IdPath, annotation_id: IdPath, store: StoreDep) -> Response:
    """Remove an annotation."""
    store.delete_annotation(room_id, annotation_id)
    return Response(status_code=204)
