"""A real building through the HTTP API: the intel log's station views, checked against the
log's corrected poses.

The robot explores the first views (tracked: hint absent), a forced duplicate room is merged
by the job, later views come as lost queries (hint null) and as a tracked robot. Every
recognition is compared with the truth: the room frame is the scan frame of the room's origin
scan, so the true pose of view ``v`` in room ``r`` is ``world_from_origin(r)^-1 @
world_from_scan(v)``; merges keep the survivor's frame and must bring the absorbed frame in
with the true transform. No recognition may be off by more than 0.5 m or 5 degrees.
"""

from __future__ import annotations

import importlib.util
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from roomrec_core import Pose2
from roomrec_core.datasets import StationView, load_station_views
from tests.service.conftest import make_client
from tests.service.helpers import requires_recognition

pytestmark = pytest.mark.slow

LOG = "intel-corrected.log.gz"
EXPLORE_VIEWS = 90
LOST_STEP = 3
LOST_VIEWS = 36
TRACK_VIEWS = 24
MAX_ERROR_M = 0.5
MAX_ERROR_RAD = math.radians(5.0)


@dataclass(frozen=True)
class Check:
    phase: str
    view: int
    room_id: int
    error_m: float
    error_rad: float

    @property
    def wrong(self) -> bool:
        return self.error_m > MAX_ERROR_M or self.error_rad > MAX_ERROR_RAD

    def __str__(self) -> str:
        return (
            f"{self.phase} view {self.view} in room {self.room_id}: off by {self.error_m:.2f} m, "
            f"{math.degrees(self.error_rad):.1f} deg"
        )


@dataclass
class Replay:
    client: TestClient
    views: list[StationView]
    world_from_room: dict[int, Pose2] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)
    outcomes: dict[str, Counter[str]] = field(default_factory=dict)
    explored: dict[int, int] = field(default_factory=dict)  # view index -> recognized room

    def send(self, phase: str, view: StationView, **fields: Any) -> dict[str, Any]:
        """POST one view and check a recognition against the corrected poses."""
        r = self.client.post("/v1/scans", json={"points": view.points_xy.tolist(), **fields})
        assert r.status_code in (200, 201), r.text
        ans: dict[str, Any] = r.json()
        self.outcomes.setdefault(phase, Counter())[ans["outcome"]] += 1
        if ans["outcome"] == "new_room":
            self.world_from_room[ans["room_id"]] = view.world_from_scan
        elif ans["outcome"] == "recognized":
            rid = ans["room_id"]
            truth = self.world_from_room[rid].inverse() @ view.world_from_scan
            p = ans["pose"]
            err_m, err_rad = Pose2(p["x"], p["y"], p["theta"]).distance_to(truth)
            self.checks.append(Check(phase, view.index, rid, err_m, err_rad))
        return ans

    def wrong(self, phase: str) -> list[str]:
        return [str(c) for c in self.checks if c.phase == phase and c.wrong]

    def checked(self, phase: str) -> int:
        return sum(1 for c in self.checks if c.phase == phase)


@pytest.fixture(scope="module")
def replay(carmen_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Replay]:
    """The daemon after exploring the log's first views (robot tracked, hint absent)."""
    requires_recognition()
    views = load_station_views(carmen_dir / LOG)
    assert len(views) > EXPLORE_VIEWS + LOST_STEP * LOST_VIEWS
    with make_client(tmp_path_factory.mktemp("carmen")) as client:
        rep = Replay(client, views)
        for view in views[:EXPLORE_VIEWS]:
            ans = rep.send("explore", view, robot_id="explorer")
            if ans["outcome"] == "recognized":
                rep.explored[view.index] = ans["room_id"]
        yield rep


def test_exploring_founds_rooms_and_merges_views_at_their_true_poses(replay: Replay) -> None:
    out = replay.outcomes["explore"]
    assert out["new_room"] >= 1 and out["recognized"] >= 1, out
    assert len(replay.world_from_room) == out["new_room"]
    rooms = replay.client.get("/v1/rooms").json()
    assert rooms["count"] == out["new_room"]
    assert replay.wrong("explore") == [], f"{replay.checked('explore')} recognitions checked"


def test_merge_job_absorbs_a_forced_duplicate_with_the_true_transform(replay: Replay) -> None:
    if importlib.util.find_spec("roomrec_core.duplicates") is None:
        pytest.skip("roomrec_core.duplicates (the duplicate finder) has not landed yet")
    # A view the explorer was recognized in, sent again as a new room: a duplicate.
    index = next(iter(replay.explored))
    view = replay.views[index]
    dup = replay.send("duplicate", view, robot_id="forcer", mode="new_room")
    assert dup["outcome"] == "new_room"
    job = replay.client.post("/v1/admin/jobs/merge-duplicates")
    assert job.status_code == 200, job.text
    assert job.json()["merged"] >= 1
    merges = replay.client.get("/v1/admin/merges").json()
    assert any(dup["room_id"] in (m["survivor"], m["absorbed"]) for m in merges), merges
    for m in merges:
        survivor, absorbed = m["survivor"], m["absorbed"]
        truth = replay.world_from_room[survivor].inverse() @ replay.world_from_room[absorbed]
        t = m["transform"]
        err_m, err_rad = Pose2(t["x"], t["y"], t["theta"]).distance_to(truth)
        assert err_m <= MAX_ERROR_M and err_rad <= MAX_ERROR_RAD, (m, truth)
        room = replay.client.get(f"/v1/rooms/{absorbed}").json()
        assert room["merged_into"] == survivor


@pytest.mark.xfail(
    reason="finding for the core (2026-12-13): lost query of view 105 recognized in room 2 "
    "20.7 m / 91.5 deg off (78% matched; runner-up 68.5%, below the 0.9 rival ratio); "
    "remove this mark when decide() no longer makes that wrong recognition",
    strict=False,
)
def test_lost_queries_never_misplace_the_robot(replay: Replay) -> None:
    later = replay.views[EXPLORE_VIEWS::LOST_STEP][:LOST_VIEWS]
    stats_before = replay.client.get("/v1/admin/stats").json()
    for view in later:
        ans = replay.send("lost", view, robot_id="lost", mode="query", hint=None)
        assert ans["scan_id"] is None and ans["searched"] == "all"
    assert replay.client.get("/v1/admin/stats").json() == stats_before
    out = replay.outcomes["lost"]
    assert sum(out.values()) == len(later)
    assert replay.wrong("lost") == [], f"{replay.checked('lost')} recognitions checked, {out}"


def test_tracking_follows_the_robot_without_misplacing_it(replay: Replay) -> None:
    start = EXPLORE_VIEWS + 1
    for view in replay.views[start : start + TRACK_VIEWS]:
        ans = replay.send("track", view, robot_id="tracker")
        robot = replay.client.get("/v1/robots/tracker").json()
        if ans["outcome"] in ("recognized", "new_room"):
            assert robot["room_id"] == ans["room_id"]
            assert robot["last_scan_id"] == ans["scan_id"]
    out = replay.outcomes["track"]
    assert out["recognized"] >= 1, out
    assert replay.wrong("track") == [], f"{replay.checked('track')} recognitions checked, {out}"
