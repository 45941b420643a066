"""A real building through the HTTP API: the intel log's station views, checked against the
log's corrected poses.

The robot explores the first views (tracked: hint absent), a forced duplicate room is merged
by the job, later views come as lost queries (hint null) and as a tracked robot. Every
recognition is compared with the truth: the room frame is the scan frame of the room's origin
scan, so the true pose of view ``v`` in room ``r`` is ``world_from_origin(r)^-1 @
world_from_scan(v)``; merges keep the survivor's frame and must bring the absorbed frame in
with the true transform. No recognition may be off by more than 0.5 m or 5 degrees. The truth
is checked by the code of ``roomrec eval replay`` (``roomrec_eval.replay.RoomFrames``).
"""

from __future__ import annotations

import importlib.util
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from roomrec_core.datasets import StationView, load_station_views
from roomrec_eval.replay import Recognition, RoomFrames
from roomrec_eval.truth import error_is_wrong
from tests.support import make_client

pytestmark = pytest.mark.slow

EXPLORE_VIEWS = 90
LOST_STEP = 3
LOST_VIEWS = 36
TRACK_VIEWS = 24


@dataclass(frozen=True)
class Check:
    """A recognition of one phase, checked against the truth by ``roomrec eval replay``'s code."""

    phase: str
    recognition: Recognition

    def __str__(self) -> str:
        return f"{self.phase} {self.recognition}"


@dataclass
class Replay:
    """What the daemon answered during the replay, and the truth to check it against."""

    client: TestClient
    views: list[StationView]
    frames: RoomFrames = field(default_factory=RoomFrames)
    checks: list[Check] = field(default_factory=list)
    outcomes: dict[str, Counter[str]] = field(default_factory=dict)
    answers: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    explored: dict[int, int] = field(default_factory=dict)  # view index -> recognized room
    rooms_after_explore: int = 0
    duplicate: dict[str, Any] | None = None
    merge_job: dict[str, Any] | None = None
    merges: list[dict[str, Any]] = field(default_factory=list)
    merged_into: dict[int, int | None] = field(default_factory=dict)
    stats_before_lost: dict[str, Any] = field(default_factory=dict)
    stats_after_lost: dict[str, Any] = field(default_factory=dict)
    robot_after_track: list[dict[str, Any]] = field(default_factory=list)

    def send(self, phase: str, view: StationView, **fields: Any) -> dict[str, Any]:
        """POST one view and check a recognition against the corrected poses."""
        r = self.client.post("/v1/scans", json={"points": view.points_xy.tolist(), **fields})
        assert r.status_code in (200, 201), r.text
        ans: dict[str, Any] = r.json()
        self.outcomes.setdefault(phase, Counter())[ans["outcome"]] += 1
        self.answers.setdefault(phase, []).append(ans)
        checked = self.frames.check(ans, view)
        if checked is not None:
            self.checks.append(Check(phase, checked))
        return ans


def explore(rep: Replay) -> None:
    """The robot's first views, tracked (hint absent): new rooms, or merged where recognized."""
    for view in rep.views[:EXPLORE_VIEWS]:
        ans = rep.send("explore", view, robot_id="explorer")
        if ans["outcome"] == "recognized":
            rep.explored[view.index] = ans["room_id"]
    rep.rooms_after_explore = rep.client.get("/v1/rooms").json()["count"]


def merge_a_forced_duplicate(rep: Replay) -> None:
    """A view the explorer was recognized in, sent again as a new room; then the merge job."""
    view = rep.views[next(iter(rep.explored))]
    rep.duplicate = rep.send("duplicate", view, robot_id="forcer", mode="new_room")
    job = rep.client.post("/v1/admin/jobs/merge-duplicates")
    assert job.status_code == 200, job.text
    rep.merge_job = job.json()
    rep.merges = rep.client.get("/v1/admin/merges").json()["data"]
    for m in rep.merges:
        room = rep.client.get(f"/v1/rooms/{m['absorbed']}").json()
        rep.merged_into[m["absorbed"]] = room["merged_into"]


def lost_queries(rep: Replay) -> None:
    rep.stats_before_lost = rep.client.get("/v1/admin/stats").json()
    for view in rep.views[EXPLORE_VIEWS::LOST_STEP][:LOST_VIEWS]:
        rep.send("lost", view, robot_id="lost", mode="query", hint=None)
    rep.stats_after_lost = rep.client.get("/v1/admin/stats").json()


def tracking(rep: Replay) -> None:
    start = EXPLORE_VIEWS + 1
    for view in rep.views[start : start + TRACK_VIEWS]:
        rep.send("track", view, robot_id="tracker")
        rep.robot_after_track.append(rep.client.get("/v1/robots/tracker").json())


@pytest.fixture(scope="module")
def replay(intel_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Replay]:
    """The whole replay through the API: explore, merge, lost queries, tracking."""
    views = load_station_views(intel_log)
    assert len(views) > EXPLORE_VIEWS + LOST_STEP * LOST_VIEWS
    with make_client(tmp_path_factory.mktemp("carmen")) as client:
        rep = Replay(client, views)
        explore(rep)
        if importlib.util.find_spec("roomrec_core.duplicates") is not None:
            merge_a_forced_duplicate(rep)
        lost_queries(rep)
        tracking(rep)
        yield rep


def test_exploring_founds_rooms_and_merges_views_into_them(replay: Replay) -> None:
    out = replay.outcomes["explore"]
    assert out["new_room"] >= 1 and out["recognized"] >= 1, out
    # rooms founded: by new_room answers, and by recognitions far out in their room
    founded = sum(a.get("founded_room_id") is not None for a in replay.answers["explore"])
    assert replay.rooms_after_explore == out["new_room"] + founded
    assert sum(out.values()) == EXPLORE_VIEWS


def test_every_merge_brings_the_absorbed_frame_in_with_the_true_transform(replay: Replay) -> None:
    assert replay.merge_job is not None
    assert replay.duplicate is not None and replay.duplicate["outcome"] == "new_room"
    assert replay.merge_job["merged"] == len(replay.merges)
    absorbed_by = {m["absorbed"]: m["survivor"] for m in replay.merges}
    for m in replay.merges:
        error = replay.frames.merge_error(m)
        assert not error_is_wrong(*error), (m, error)
        final = m["survivor"]  # or the room that absorbed the survivor later in the run
        while final in absorbed_by:
            final = absorbed_by[final]
        assert replay.merged_into[m["absorbed"]] == final


def test_merge_job_absorbs_the_forced_duplicate(replay: Replay) -> None:
    assert replay.merge_job is not None
    assert replay.duplicate is not None
    dup = replay.duplicate["room_id"]
    assert any(dup in (m["survivor"], m["absorbed"]) for m in replay.merges), replay.merges


def test_lost_queries_search_every_room_and_store_nothing(replay: Replay) -> None:
    answers = replay.answers["lost"]
    assert len(answers) == LOST_VIEWS
    assert all(a["scan_id"] is None and a["searched"] == "all" for a in answers)
    assert replay.stats_after_lost == replay.stats_before_lost
    assert replay.outcomes["lost"]["recognized"] >= 1, replay.outcomes["lost"]


def test_tracking_moves_the_robot_to_the_room_it_is_recognized_in(replay: Replay) -> None:
    for ans, robot in zip(replay.answers["track"], replay.robot_after_track, strict=True):
        if ans["outcome"] in ("recognized", "new_room"):
            # a recognition far out in its room moves the robot on into the room it founded
            assert robot["room_id"] == (ans.get("founded_room_id") or ans["room_id"])
            assert robot["last_scan_id"] == ans["scan_id"]
    assert replay.outcomes["track"]["recognized"] >= 1, replay.outcomes["track"]


def test_no_recognition_puts_the_robot_more_than_half_a_metre_or_5_degrees_off(
    replay: Replay,
) -> None:
    counts = Counter(c.phase for c in replay.checks)
    assert counts["explore"] >= 10, counts
    wrong = [str(c) for c in replay.checks if c.recognition.wrong]
    assert not wrong, f"{len(wrong)} of {len(replay.checks)} wrong ({counts}): " + "; ".join(wrong)
