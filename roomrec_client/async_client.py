"""``AsyncClient``: the :class:`~roomrec_client.Client` for asyncio, one coroutine per
operation of the roomrec HTTP API (same names, same arguments, same answers and errors)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime
from types import TracebackType
from typing import Self, TypeVar

import httpx

from roomrec_client import models as m
from roomrec_client import operations as op
from roomrec_client.errors import raise_for_answer
from roomrec_client.operations import (
    ABSENT,
    Call,
    Hint,
    Odometry,
    Points,
    auth_headers,
    request_kwargs,
)

T = TypeVar("T")


class AsyncClient:
    """An asyncio client of one daemon (the methods of :class:`~roomrec_client.Client`, awaited).

    Parameters
    ----------
    url : str
        The daemon's base URL, e.g. ``http://127.0.0.1:8080``.
    api_key : str, optional
        Sent as ``Authorization: Bearer <api_key>`` with every request.
    timeout_s : float
        Per-request timeout, seconds (a merge job may take a while).
    http : httpx.AsyncClient, optional
        The HTTP client to send through (e.g. on an ``httpx.ASGITransport``); ``url`` and
        ``timeout_s`` are then the caller's business.

    Examples
    --------
    >>> async with AsyncClient("http://127.0.0.1:8080") as rr:  # doctest: +SKIP
    ...     answer = await rr.send_scan("r1", points=[[1.0, 2.0], [3.0, -1.0], [-2.0, 0.5]])
    ...     print(answer.outcome, answer.room_id, answer.pose)
    """

    def __init__(
        self,
        url: str = "http://127.0.0.1:8080",
        api_key: str | None = None,
        *,
        timeout_s: float = 120.0,
        http: httpx.AsyncClient | None = None,
    ) -> None:
        self._owned = http is None
        self._http = (
            http if http is not None else httpx.AsyncClient(base_url=url, timeout=timeout_s)
        )
        self._headers = auth_headers(api_key)

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the connections (not those of an ``http`` client passed in)."""
        if self._owned:
            await self._http.aclose()

    async def _run(self, call: Call[T]) -> T:
        r = await self._http.request(
            call.method, call.path, headers=self._headers, **request_kwargs(call)
        )
        raise_for_answer(r)
        return call.parse(r)

    # ---- scans ----

    async def send_scan(
        self,
        robot_id: str,
        *,
        points: Points | None = None,
        segments: Points | None = None,
        mode: str = "localize",
        hint: Hint = ABSENT,
        odometry: Odometry = None,
        taken_at: datetime | str | None = None,
    ) -> m.ScanOut:
        """``POST /v1/scans``: one scan of ``points`` ``[[x, y], ...]`` or ``segments``.

        ``hint`` is a room id, None (the robot is lost: every room is searched) or
        :data:`~roomrec_client.ABSENT` (the daemon tracks the robot); ``odometry`` is this
        scan's frame in the previous scan's frame (anything with x, y, theta).
        """
        meta = {"mode": mode, "hint": hint, "odometry": odometry, "taken_at": taken_at}
        return await self._run(op.send_scan(robot_id, points=points, segments=segments, **meta))

    async def send_stereo(
        self,
        robot_id: str,
        *,
        camera: m.CameraIn | Mapping[str, float],
        views: Sequence[tuple[float, bytes, bytes]],
        mode: str = "localize",
        hint: Hint = ABSENT,
        odometry: Odometry = None,
        taken_at: datetime | str | None = None,
    ) -> m.ScanOut:
        """``POST /v1/scans/stereo``: ``views`` are ``(heading_deg, left, right)`` images."""
        meta = {"mode": mode, "hint": hint, "odometry": odometry, "taken_at": taken_at}
        return await self._run(op.send_stereo(robot_id, camera=camera, views=views, **meta))

    async def scan(self, scan_id: int) -> m.ScanDetail:
        """``GET /v1/scans/{scan_id}``: a stored scan and its outcome."""
        return await self._run(op.scan(scan_id))

    async def scans(
        self,
        *,
        robot_id: str | None = None,
        outcome: str | None = None,
        room_id: int | None = None,
        since: datetime | str | None = None,
        until: datetime | str | None = None,
        limit: int | None = None,
        cursor: str | None = None,
    ) -> m.ScanPage:
        """``GET /v1/scans``: one page of the stored scans, newest first; pass the answer's
        ``next_cursor`` as ``cursor`` for the next."""
        filters = {"robot_id": robot_id, "outcome": outcome, "room_id": room_id}
        return await self._run(op.scans(limit, cursor, since=since, until=until, **filters))

    # ---- rooms ----

    async def rooms(self, *, include_merged: bool = False) -> m.RoomList:
        """``GET /v1/rooms``."""
        return await self._run(op.rooms(include_merged))

    async def room(self, room_id: int) -> m.RoomDetail:
        """``GET /v1/rooms/{room_id}``: the room with its weighted points."""
        return await self._run(op.room(room_id))

    async def room_history(
        self, room_id: int, *, limit: int | None = None, cursor: str | None = None
    ) -> m.RoomHistoryOut:
        """``GET /v1/rooms/{room_id}/history``: its versions (a page, newest first), merges."""
        return await self._run(op.room_history(room_id, limit, cursor))

    async def room_look_alikes(self, room_id: int) -> m.LookAlikeList:
        """``GET /v1/rooms/{room_id}/look-alikes``: the places its model fits that are not
        the same place, best share first (as the last merge job found them)."""
        return await self._run(op.room_look_alikes(room_id))

    async def rename_room(self, room_id: int, name: str | None) -> m.RoomOut:
        """``PATCH /v1/rooms/{room_id}``."""
        return await self._run(op.rename_room(room_id, name))

    async def delete_room(self, room_id: int) -> None:
        """``DELETE /v1/rooms/{room_id}`` (admin)."""
        await self._run(op.delete_room(room_id))

    async def room_image_svg(self, room_id: int) -> str:
        """``GET /v1/rooms/{room_id}/image.svg``."""
        return await self._run(op.room_image_svg(room_id))

    async def room_image_png(self, room_id: int, *, px_per_m: float | None = None) -> bytes:
        """``GET /v1/rooms/{room_id}/image.png``."""
        return await self._run(op.room_image_png(room_id, px_per_m))

    async def annotate(
        self, room_id: int, kind: str, x: float, y: float, *, label: str = ""
    ) -> m.AnnotationOut:
        """``POST /v1/rooms/{room_id}/annotations`` at ``(x, y)`` in the room frame."""
        return await self._run(op.annotate(room_id, kind, x, y, label))

    async def delete_annotation(self, room_id: int, annotation_id: int) -> None:
        """``DELETE /v1/rooms/{room_id}/annotations/{annotation_id}``."""
        await self._run(op.delete_annotation(room_id, annotation_id))

    # ---- map and robots ----

    async def map(self) -> m.MapOut:
        """``GET /v1/map``: the rooms and the edges between them."""
        return await self._run(op.world_map())

    async def add_edge(self, a: int, b: int, *, kind: str = "door") -> m.EdgeOut:
        """``POST /v1/map/edges``."""
        return await self._run(op.add_edge(a, b, kind))

    async def delete_edge(self, edge_id: int) -> None:
        """``DELETE /v1/map/edges/{edge_id}``."""
        await self._run(op.delete_edge(edge_id))

    async def robot(self, robot_id: str) -> m.RobotOut:
        """``GET /v1/robots/{robot_id}``: where the daemon believes the robot is."""
        return await self._run(op.robot(robot_id))

    async def robots(self, *, limit: int | None = None, cursor: str | None = None) -> m.RobotPage:
        """``GET /v1/robots``: one page of the robots, by id."""
        return await self._run(op.robots(limit, cursor))

    # ---- admin and system ----

    async def run_merge_job(self) -> m.MergeJobOut:
        """``POST /v1/admin/jobs/merge-duplicates``: run the duplicate merge now."""
        return await self._run(op.run_merge_job())

    async def run_decay_job(self) -> m.DecayJobOut:
        """``POST /v1/admin/jobs/decay``."""
        return await self._run(op.run_decay_job())

    async def merges(self) -> m.MergeList:
        """``GET /v1/admin/merges`` (oldest first)."""
        return await self._run(op.merges())

    async def job_runs(
        self, *, job: str | None = None, limit: int | None = None, cursor: str | None = None
    ) -> m.JobRunPage:
        """``GET /v1/admin/jobs``: one page of the recorded job runs, newest first."""
        return await self._run(op.job_runs(job, limit, cursor))

    async def stats(self) -> m.StatsOut:
        """``GET /v1/admin/stats``."""
        return await self._run(op.stats())

    async def health(self) -> m.HealthOut:
        """``GET /healthz``: liveness."""
        return await self._run(op.health())

    async def ready(self) -> m.ReadyOut:
        """``GET /readyz``: raises :class:`~roomrec_client.ServerUnavailable` when not ready."""
        return await self._run(op.ready())

    async def version(self) -> m.VersionOut:
        """``GET /v1/version``: the daemon's package version, Python and commit."""
        return await self._run(op.version())

    async def metrics(self) -> str:
        """``GET /metrics`` (Prometheus text)."""
        return await self._run(op.metrics())

    async def dashboard(self) -> str:
        """``GET /dashboard`` (HTML)."""
        return await self._run(op.dashboard())
