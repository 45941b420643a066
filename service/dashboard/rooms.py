"""A room's page: its model drawn as in the memo's Figures 10-12, the scans merged into it,
its versions over time (points and total weight), the merges it absorbed (which room, when,
with which transform) and the points pruned by decay."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from roomrec_core import model as core_model
from service.drawing import Mark, RoomPicture, history_svg, room_svg
from service.settings import Settings
from service.store import (
    AnnotationRecord,
    MergeRecord,
    Page,
    RoomHistory,
    RoomRecord,
    RoomVersionRecord,
    ScanFilter,
    ScanSummary,
    Store,
)

SCANS_SHOWN = 25
VERSIONS_SHOWN = 200


@dataclass(frozen=True)
class RoomView:
    room: RoomRecord
    svg: str
    history_svg: str
    annotations: Sequence[AnnotationRecord]
    total_weight_now: float
    scans: Page[ScanSummary]
    history: RoomHistory
    merges: Sequence[MergeRecord]
    pruned_points: int


def room_view(
    store: Store, settings: Settings, room_id: int, *, versions_cursor: str | None = None
) -> RoomView:
    """Read room ``room_id`` (merged away or not) and its history."""
    state = store.get_room(room_id)
    model = state.model
    weights = core_model.current_weights(
        model, now_s=store.clock().timestamp(), config=settings.maintenance_config()
    )
    annotations = store.annotations(room_id)
    marks = tuple(Mark(a.kind, a.label, a.x, a.y) for a in annotations)
    title = state.record.name or f"room {room_id}"
    picture = RoomPicture(room_id, title, model.points_xy, weights, model.cell_size_m, marks)
    history = store.room_history(room_id, limit=VERSIONS_SHOWN, cursor=versions_cursor)
    versions: Sequence[RoomVersionRecord] = history.versions.items
    return RoomView(
        room=state.record,
        svg=room_svg(picture),
        history_svg=history_svg(
            [(v.at.timestamp(), v.n_points, v.total_weight) for v in reversed(versions)]
        ),
        annotations=annotations,
        total_weight_now=float(weights.sum()),
        scans=store.list_scans(ScanFilter(room_id=room_id), limit=SCANS_SHOWN),
        history=history,
        merges=history.merges,
        pruned_points=sum(v.change.pruned_points or 0 for v in versions),
    )
