"""End to end through HTTP: a simulated robot explores three simulated rooms, revisits them,
a forced duplicate is merged by the job, and decay forgets furniture that went away."""

from __future__ import annotations

import math
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from roomrec_core import Pose2
from roomrec_core.sim import SimRoom, make_room, random_pose_in, remove_objects, scan
from tests.support import FakeClock, make_client

pytestmark = pytest.mark.slow

MAX_ERR_M = 0.15
MAX_ERR_RAD = math.radians(2.0)


def _rooms(rng: np.random.Generator) -> list[SimRoom]:
    sizes = ((7.0, 5.0, "lab"), (4.5, 4.0, "office"), (9.0, 3.5, "hall"))
    return [make_room(rng, width_m=w, depth_m=d, name=n) for w, d, n in sizes]


def _near(room: SimRoom, base: Pose2, rng: np.random.Generator, *, within_m: float = 1.0) -> Pose2:
    """A pose clear of walls and furniture within ``within_m`` of ``base``, facing anywhere."""
    for _ in range(500):
        pose = random_pose_in(room, rng)
        if math.hypot(pose.x - base.x, pose.y - base.y) <= within_m:
            return pose
    raise AssertionError(f"no clear pose within {within_m} m of {base}")


def _post(c: TestClient, pts: np.ndarray, **fields: Any) -> dict[str, Any]:
    r = c.post("/v1/scans", json={"robot_id": "r1", "points": pts.tolist(), **fields})
    assert r.status_code in (200, 201), r.text
    out: dict[str, Any] = r.json()
    return out


def _assert_pose(got: dict[str, float], want: Pose2) -> None:
    d_m, d_rad = Pose2(got["x"], got["y"], got["theta"]).distance_to(want)
    assert d_m < MAX_ERR_M and d_rad < MAX_ERR_RAD, (got, want)


def test_robot_explores_three_rooms_and_is_recognized_on_revisits(tmp_path: Path) -> None:
    rng = np.random.default_rng(2026)
    rooms = _rooms(rng)
    origin = [random_pose_in(r, rng) for r in rooms]
    with make_client(tmp_path) as c:
        # Exploration: each room is new, so each first scan founds a room.
        room_ids = []
        for room, pose in zip(rooms, origin, strict=True):
            out = _post(c, scan(room, pose, rng))
            assert out["outcome"] == "new_room", (room.name, out["candidates"])
            room_ids.append(out["room_id"])
        assert len(set(room_ids)) == 3
        # Two tours of revisits, from other places in each room. The simulated rooms share
        # no frame and the robot sends no odometry, so it is carried from room to room: it
        # says so (hint null, every room searched). An ambiguous answer is allowed (the
        # robot then looks again from another place); a wrong one is not.
        ambiguous = 0
        for _ in range(2):
            for k, room in enumerate(rooms):
                for attempt in range(3):
                    pose = _near(room, origin[k], rng)
                    carried = {"hint": None} if attempt == 0 else {}
                    out = _post(c, scan(room, pose, rng), **carried)
                    assert out["outcome"] in ("recognized", "ambiguous"), out
                    if out["outcome"] == "recognized":
                        break
                    ambiguous += 1
                assert out["outcome"] == "recognized", "three ambiguous answers in a row"
                assert out["room_id"] == room_ids[k]
                # The room frame is the frame of the room's first scan.
                _assert_pose(out["pose"], origin[k].inverse() @ pose)
        assert ambiguous <= 2
        assert c.get("/v1/rooms").json()["count"] == 3
        edges = {(e["a"], e["b"]): e["traversals"] for e in c.get("/v1/map").json()["edges"]}
        a, b, h = room_ids
        # lab->office->hall while exploring; a robot carried to a room crossed no edge
        assert edges == {(a, b): 1, (b, h): 1}
        robot = c.get("/v1/robots/r1").json()
        assert robot["room_id"] == h


def test_forced_duplicate_room_is_merged_by_the_job(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    room = _rooms(rng)[0]
    first = random_pose_in(room, rng)
    second = _near(room, first, rng)
    with make_client(tmp_path) as c:
        a = _post(c, scan(room, first, rng), mode="new_room")["room_id"]
        c.post(f"/v1/rooms/{a}/annotations", json={"kind": "door", "x": 1.0, "y": 0.5})
        dup = _post(c, scan(room, second, rng), mode="new_room", robot_id="r2")
        b = dup["room_id"]
        c.post(f"/v1/rooms/{b}/annotations", json={"kind": "charger", "x": 0.0, "y": 1.0})
        out = c.post("/v1/admin/jobs/merge-duplicates").json()
        assert out["merged"] == 1 and out["compared"] == 1
        merges = c.get("/v1/admin/merges").json()["data"]
        assert len(merges) == 1
        m = merges[0]
        assert {m["survivor"], m["absorbed"]} == {a, b}
        survivor, absorbed = m["survivor"], m["absorbed"]
        frames = {a: first, b: second}  # room frame = its origin scan's frame
        want = frames[survivor].inverse() @ frames[absorbed]
        _assert_pose(m["transform"], want)
        gone = c.get(f"/v1/rooms/{absorbed}").json()
        assert gone["merged_into"] == survivor
        assert [r["id"] for r in c.get("/v1/rooms").json()["data"]] == [survivor]
        everything = c.get("/v1/rooms", params={"include_merged": "true"}).json()
        assert everything["count"] == 2
        kept = c.get(f"/v1/rooms/{survivor}").json()
        assert sorted(x["kind"] for x in kept["annotations"]) == ["charger", "door"]
        for robot in ("r1", "r2"):
            assert c.get(f"/v1/robots/{robot}").json()["room_id"] == survivor
        # A hint naming the absorbed room now means the survivor.
        again = _post(c, scan(room, _near(room, first, rng), rng), hint={"room_id": absorbed})
        assert again["outcome"] == "recognized" and again["room_id"] == survivor
        assert c.post("/v1/admin/jobs/merge-duplicates").json()["merged"] == 0


def test_decay_prunes_a_piece_of_furniture_that_went_away(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    room = make_room(rng, width_m=6.0, depth_m=5.0, n_furniture=3)
    clock = FakeClock()
    first = random_pose_in(room, rng)

    def quiet_scan(world: SimRoom, pose: Pose2) -> np.ndarray:
        return scan(world, pose, rng, hallucinations=0.0, blind_spot_prob=0.0)

    day = 86400.0
    with make_client(
        tmp_path, clock=clock, weighting_scheme="time_decay", half_life_s=day, prune_below=0.3
    ) as c:
        room_id = _post(c, quiet_scan(room, first), taken_at=clock().isoformat())["room_id"]
        model = np.array(c.get(f"/v1/rooms/{room_id}").json()["points"])[:, :2]
        # The piece of furniture that the first scan saw best goes away.
        groups = {f.group for f in room.features if f.group >= 0}
        in_room = first.inverse()

        def feats(g: int) -> np.ndarray:
            xy = [[f.x_m, f.y_m] for f in room.features if f.group == g]
            return in_room.apply(np.array(xy))

        def seen(xy: np.ndarray, pts: np.ndarray) -> int:
            d = np.linalg.norm(pts[None, :, :] - xy[:, None, :], axis=2)
            return int((d.min(axis=1) < 0.5).sum())

        def isolated(g: int) -> bool:  # nothing else stands where it stood
            others = [[f.x_m, f.y_m] for f in room.features if f.group != g]
            return seen(feats(g), in_room.apply(np.array(others))) == 0 if others else True

        gone = max((g for g in groups if isolated(g)), key=lambda g: seen(feats(g), model))
        assert seen(feats(gone), model) > 0
        changed = remove_objects(room, {gone})
        # A day later the robot comes back twice; the rest of the room is refreshed.
        clock.advance(day)
        for _ in range(2):
            out = _post(
                c,
                quiet_scan(changed, _near(changed, first, rng, within_m=0.5)),
                taken_at=clock().isoformat(),
            )
            assert out["outcome"] == "recognized" and out["room_id"] == room_id
        before = np.array(c.get(f"/v1/rooms/{room_id}").json()["points"])[:, :2]
        assert seen(feats(gone), before) > 0  # still remembered, fading
        # Two more days without a sighting: the furniture's weight is 1/8, below 0.3.
        clock.now += timedelta(days=2)
        out = c.post("/v1/admin/jobs/decay").json()
        assert out["ran"] and out["pruned_points"] > 0
        after = np.array(c.get(f"/v1/rooms/{room_id}").json()["points"])
        assert seen(feats(gone), after[:, :2]) == 0
        assert len(after) >= len(before) // 2  # the refreshed room stays
        assert (after[:, 2] >= 0.3).all()
