"""Each operation of the API as a request to send and a way to read its answer.

:class:`~roomrec_client.Client` and :class:`~roomrec_client.AsyncClient` build these and only
differ in how they send them. ``OPERATIONS`` names the client method of every ``operationId``
of ``openapi.json`` (``tests/client`` checks that none is missing).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from enum import Enum
from typing import Any, Generic, Protocol, TypeVar
from urllib.parse import quote

import httpx
from pydantic import BaseModel

from roomrec_client import models as m

T = TypeVar("T")
M = TypeVar("M", bound=BaseModel)

OPERATIONS: dict[str, str] = {
    "scans-create-scan": "send_scan",
    "scans-create-stereo-scan": "send_stereo",
    "scans-get-scan": "scan",
    "scans-list-scans": "scans",
    "rooms-list-rooms": "rooms",
    "rooms-get-room": "room",
    "rooms-get-room-history": "room_history",
    "rooms-get-room-look-alikes": "room_look_alikes",
    "rooms-update-room": "rename_room",
    "rooms-delete-room": "delete_room",
    "rooms-room-image-svg": "room_image_svg",
    "rooms-room-image-png": "room_image_png",
    "rooms-create-annotation": "annotate",
    "rooms-delete-annotation": "delete_annotation",
    "map-get-map": "map",
    "map-create-edge": "add_edge",
    "map-delete-edge": "delete_edge",
    "robots-get-robot": "robot",
    "robots-list-robots": "robots",
    "admin-run-merge-duplicates": "run_merge_job",
    "admin-run-decay": "run_decay_job",
    "admin-list-merges": "merges",
    "admin-list-job-runs": "job_runs",
    "admin-get-stats": "stats",
    "system-healthz": "health",
    "system-readyz": "ready",
    "system-version": "version",
    "system-metrics": "metrics",
    "dashboard-dashboard": "dashboard",
}


class Absent(Enum):
    """The type of :data:`ABSENT`: a scan sent with no ``hint`` at all."""

    ABSENT = "absent"


ABSENT = Absent.ABSENT
Hint = int | None | Absent  # a room id, None (lost: search every room) or ABSENT (tracked)


class PoseLike(Protocol):
    """Anything with ``x``, ``y`` (metres) and ``theta`` (radians): a Pose, a Pose2, ..."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...


class ToList(Protocol):
    """An array (numpy or alike) that turns into nested lists."""

    def tolist(self) -> Any: ...


Points = Sequence[Sequence[float]] | ToList
Odometry = PoseLike | Mapping[str, float] | tuple[float, float, float] | None


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request and how to read its answer (after the status is checked)."""

    method: str
    path: str
    parse: Callable[[httpx.Response], T]
    params: dict[str, Any] = field(default_factory=dict)
    json: Any = None
    data: dict[str, str] | None = None
    files: list[tuple[str, tuple[str, bytes, str]]] | None = None


def model(cls: type[M]) -> Callable[[httpx.Response], M]:
    """Read the answer as a ``cls``."""
    return lambda r: cls.model_validate(r.json())


def nothing(r: httpx.Response) -> None:
    """A 204 answer: nothing to read."""


def text(r: httpx.Response) -> str:
    return r.text


def content(r: httpx.Response) -> bytes:
    return r.content


def pose_dict(
    pose: PoseLike | Mapping[str, float] | tuple[float, float, float],
) -> dict[str, float]:
    """``{x, y, theta}`` of a pose, a mapping or an ``(x, y, theta)`` tuple."""
    if isinstance(pose, Mapping):
        return {k: float(pose[k]) for k in ("x", "y", "theta")}
    if isinstance(pose, tuple):
        return dict(zip(("x", "y", "theta"), map(float, pose), strict=True))
    return {"x": float(pose.x), "y": float(pose.y), "theta": float(pose.theta)}


def _lists(points: Points) -> Any:
    return points.tolist() if hasattr(points, "tolist") else [list(p) for p in points]


def scan_meta(
    robot_id: str,
    *,
    mode: str,
    hint: Hint,
    odometry: Odometry,
    taken_at: datetime | str | None,
) -> dict[str, Any]:
    """The fields of a scan other than its features, as sent."""
    body: dict[str, Any] = {"robot_id": robot_id}
    if mode != "localize":
        body["mode"] = mode
    if taken_at is not None:
        body["taken_at"] = taken_at.isoformat() if isinstance(taken_at, datetime) else taken_at
    if hint is not ABSENT:
        body["hint"] = None if hint is None else {"room_id": int(hint)}
    if odometry is not None:
        body["odometry"] = pose_dict(odometry)
    return body


def send_scan(
    robot_id: str,
    *,
    points: Points | None,
    segments: Points | None,
    **meta: Any,
) -> Call[m.ScanOut]:
    """``POST /v1/scans``: exactly one of ``points`` and ``segments``."""
    if (points is None) == (segments is None):
        raise ValueError("send exactly one of points ([[x, y], ...]) or segments")
    body = scan_meta(robot_id, **meta)
    if points is not None:
        body["points"] = _lists(points)
    else:
        assert segments is not None
        body["segments"] = _lists(segments)
    return Call("POST", "/v1/scans", model(m.ScanOut), json=body)


def send_stereo(
    robot_id: str,
    *,
    camera: m.CameraIn | Mapping[str, float],
    views: Sequence[tuple[float, bytes, bytes]],
    **meta: Any,
) -> Call[m.ScanOut]:
    """``POST /v1/scans/stereo``: ``views`` are ``(heading_deg, left_png, right_png)``."""
    body = scan_meta(robot_id, **meta)
    cam = camera.model_dump() if isinstance(camera, BaseModel) else dict(camera)
    body["camera"] = cam
    body["views"] = []
    files: list[tuple[str, tuple[str, bytes, str]]] = []
    for i, (heading_deg, left, right) in enumerate(views):
        body["views"].append({"heading_deg": heading_deg, "left": f"l{i}", "right": f"r{i}"})
        files += [(f"l{i}", (f"l{i}", left, _image_type(left)))]
        files += [(f"r{i}", (f"r{i}", right, _image_type(right)))]
    return Call(
        "POST", "/v1/scans/stereo", model(m.ScanOut), data={"meta": json.dumps(body)}, files=files
    )


def _image_type(image: bytes) -> str:
    return "image/png" if image.startswith(b"\x89PNG") else "image/jpeg"


def auth_headers(api_key: str | None) -> dict[str, str]:
    """``Authorization: Bearer <api_key>``, or nothing without a key."""
    return {} if api_key is None else {"Authorization": f"Bearer {api_key}"}


def request_kwargs(call: Call[Any]) -> dict[str, Any]:
    """The keyword arguments of ``httpx.Client.request`` for ``call``."""
    kw: dict[str, Any] = {"params": call.params}
    if call.json is not None:
        kw["json"] = call.json
    if call.files is not None:
        kw["files"] = call.files
        kw["data"] = call.data
    return kw


def scan(scan_id: int) -> Call[m.ScanDetail]:
    return Call("GET", f"/v1/scans/{scan_id}", model(m.ScanDetail))


def page_params(limit: int | None, cursor: str | None, **filters: Any) -> dict[str, Any]:
    """The query of a paged list: the filters given, ``limit`` and ``cursor``."""
    params = {k: v for k, v in filters.items() if v is not None}
    for k, v in params.items():
        if isinstance(v, datetime):
            params[k] = v.isoformat()
    if limit is not None:
        params["limit"] = limit
    if cursor is not None:
        params["cursor"] = cursor
    return params


def scans(limit: int | None, cursor: str | None, **filters: Any) -> Call[m.ScanPage]:
    """``GET /v1/scans``: filters robot_id, outcome, room_id, since, until."""
    return Call("GET", "/v1/scans", model(m.ScanPage), params=page_params(limit, cursor, **filters))


def robots(limit: int | None, cursor: str | None) -> Call[m.RobotPage]:
    return Call("GET", "/v1/robots", model(m.RobotPage), params=page_params(limit, cursor))


def room_history(room_id: int, limit: int | None, cursor: str | None) -> Call[m.RoomHistoryOut]:
    params = page_params(limit, cursor)
    return Call("GET", f"/v1/rooms/{room_id}/history", model(m.RoomHistoryOut), params=params)


def job_runs(job: str | None, limit: int | None, cursor: str | None) -> Call[m.JobRunPage]:
    params = page_params(limit, cursor, job=job)
    return Call("GET", "/v1/admin/jobs", model(m.JobRunPage), params=params)


def rooms(include_merged: bool) -> Call[m.RoomList]:
    params = {"include_merged": "true"} if include_merged else {}
    return Call("GET", "/v1/rooms", model(m.RoomList), params=params)


def room(room_id: int) -> Call[m.RoomDetail]:
    return Call("GET", f"/v1/rooms/{room_id}", model(m.RoomDetail))


def room_look_alikes(room_id: int) -> Call[m.LookAlikeList]:
    return Call("GET", f"/v1/rooms/{room_id}/look-alikes", model(m.LookAlikeList))


def rename_room(room_id: int, name: str | None) -> Call[m.RoomOut]:
    return Call("PATCH", f"/v1/rooms/{room_id}", model(m.RoomOut), json={"name": name})


def delete_room(room_id: int) -> Call[None]:
    return Call("DELETE", f"/v1/rooms/{room_id}", nothing)


def room_image_svg(room_id: int) -> Call[str]:
    return Call("GET", f"/v1/rooms/{room_id}/image.svg", text)


def room_image_png(room_id: int, px_per_m: float | None) -> Call[bytes]:
    params = {} if px_per_m is None else {"px_per_m": px_per_m}
    return Call("GET", f"/v1/rooms/{room_id}/image.png", content, params=params)


def annotate(room_id: int, kind: str, x: float, y: float, label: str) -> Call[m.AnnotationOut]:
    body = {"kind": kind, "label": label, "x": x, "y": y}
    return Call("POST", f"/v1/rooms/{room_id}/annotations", model(m.AnnotationOut), json=body)


def delete_annotation(room_id: int, annotation_id: int) -> Call[None]:
    return Call("DELETE", f"/v1/rooms/{room_id}/annotations/{annotation_id}", nothing)


def world_map() -> Call[m.MapOut]:
    return Call("GET", "/v1/map", model(m.MapOut))


def add_edge(a: int, b: int, kind: str) -> Call[m.EdgeOut]:
    return Call("POST", "/v1/map/edges", model(m.EdgeOut), json={"a": a, "b": b, "kind": kind})


def delete_edge(edge_id: int) -> Call[None]:
    return Call("DELETE", f"/v1/map/edges/{edge_id}", nothing)


def robot(robot_id: str) -> Call[m.RobotOut]:
    return Call("GET", f"/v1/robots/{quote(robot_id, safe='')}", model(m.RobotOut))


def run_merge_job() -> Call[m.MergeJobOut]:
    return Call("POST", "/v1/admin/jobs/merge-duplicates", model(m.MergeJobOut))


def run_decay_job() -> Call[m.DecayJobOut]:
    return Call("POST", "/v1/admin/jobs/decay", model(m.DecayJobOut))


def merges() -> Call[m.MergeList]:
    return Call("GET", "/v1/admin/merges", model(m.MergeList))


def stats() -> Call[m.StatsOut]:
    return Call("GET", "/v1/admin/stats", model(m.StatsOut))


def health() -> Call[m.HealthOut]:
    return Call("GET", "/healthz", model(m.HealthOut))


def ready() -> Call[m.ReadyOut]:
    return Call("GET", "/readyz", model(m.ReadyOut))


def version() -> Call[m.VersionOut]:
    return Call("GET", "/v1/version", model(m.VersionOut))


def metrics() -> Call[str]:
    return Call("GET", "/metrics", text)


def dashboard() -> Call[str]:
    return Call("GET", "/dashboard", text)
