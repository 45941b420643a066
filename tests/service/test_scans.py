"""POST /v1/scans in each mode, GET /v1/scans/{id}, and what each leaves in the store."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from numpy.testing import assert_allclose

from roomrec_core import Pose2
from tests.support import app_engine, body, dump, make_client, room_points, seen_from

RNG_SEED = 7


def _room(seed: int = RNG_SEED) -> np.ndarray:
    return room_points(np.random.default_rng(seed))


def test_new_room_founds_a_room_in_the_scan_frame(client: TestClient) -> None:
    pts = _room()
    r = client.post("/v1/scans", json=body(pts, mode="new_room"))
    assert r.status_code == 201
    out = r.json()
    assert out["outcome"] == "new_room"
    assert out["pose"] == {"x": 0.0, "y": 0.0, "theta": 0.0}
    room = client.get(f"/v1/rooms/{out['room_id']}").json()
    assert room["origin_scan_id"] == out["scan_id"]
    assert room["version"] == 1
    assert room["n_points"] == len(room["points"]) > 0
    assert all(w == 1.0 for _, _, w in room["points"])
    robot = client.get("/v1/robots/r1").json()
    assert robot["room_id"] == out["room_id"] and robot["last_scan_id"] == out["scan_id"]


def test_stored_scan_keeps_the_features_as_uploaded(client: TestClient) -> None:
    pts = _room()
    taken = (datetime.now(UTC) - timedelta(hours=1)).replace(microsecond=0)
    taken = taken.isoformat().replace("+00:00", "Z")
    out = client.post("/v1/scans", json=body(pts, mode="new_room", taken_at=taken)).json()
    scan = client.get(f"/v1/scans/{out['scan_id']}").json()
    assert_allclose(scan["points"], pts)
    assert scan["segments"] is None
    assert scan["taken_at"] == taken
    assert scan["mode"] == "new_room" and scan["outcome"] == "new_room"
    assert scan["room_id"] == out["room_id"] and scan["hint"] == "absent"


def test_localize_with_no_rooms_founds_one_and_query_stores_nothing(client: TestClient) -> None:
    pts = _room()
    before = dump(app_engine(client))
    q = client.post("/v1/scans", json=body(pts, mode="query"))
    assert q.status_code == 200
    assert q.json()["scan_id"] is None and q.json()["outcome"] == "unrecognized"
    assert q.json()["searched"] == "all"
    assert dump(app_engine(client)) == before
    r = client.post("/v1/scans", json=body(pts))
    assert r.status_code == 201
    assert r.json()["outcome"] == "new_room" and r.json()["searched"] == "all"


def test_segments_go_through_the_memo_filter_and_are_projected(client: TestClient) -> None:
    kept = [
        [1.0, 2.0, 0.1, 1.02, 2.0, 2.0],
        [3.0, -1.0, 0.2, 3.0, -1.0, 1.5],
        [-2.0, 0.5, 0.0, -2.0, 0.5, 2.4],
    ]
    dropped = [
        [0.0, 0.0, 1.0, 2.0, 0.0, 1.2],  # nearly horizontal
        [5.0, 5.0, 1.0, 5.0, 5.0, 1.3],  # too short
        [4.0, 1.0, 2.6, 4.0, 1.0, 3.5],
    ]  # ceiling
    r = client.post(
        "/v1/scans", json={"robot_id": "r1", "mode": "new_room", "segments": kept + dropped}
    )
    assert r.status_code == 201
    room = client.get(f"/v1/rooms/{r.json()['room_id']}").json()
    got = sorted((round(x, 2), round(y, 2)) for x, y, _ in room["points"])
    assert got == sorted([(1.01, 2.0), (3.0, -1.0), (-2.0, 0.5)])
    scan = client.get(f"/v1/scans/{r.json()['scan_id']}").json()
    assert scan["points"] is None and len(scan["segments"]) == 6


def test_scan_without_usable_features_is_stored_unrecognized(client: TestClient) -> None:
    r = client.post("/v1/scans", json={"robot_id": "r1", "mode": "new_room", "points": []})
    assert r.status_code == 201
    assert r.json()["outcome"] == "unrecognized" and r.json()["room_id"] is None
    assert client.get("/v1/rooms").json()["count"] == 0


def test_transition_between_rooms_becomes_an_edge(client: TestClient) -> None:
    a = client.post("/v1/scans", json=body(_room(1), mode="new_room")).json()["room_id"]
    b = client.post("/v1/scans", json=body(_room(2), mode="new_room")).json()["room_id"]
    edges = client.get("/v1/map").json()["edges"]
    assert [(e["a"], e["b"], e["kind"], e["traversals"]) for e in edges] == [
        (min(a, b), max(a, b), "transition", 1)
    ]


def test_scan_is_stored_before_it_is_processed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with make_client(tmp_path, raise_server_exceptions=False) as client:
        _stored_before_processed(client, monkeypatch)


def _stored_before_processed(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    client.post("/v1/scans", json=body(_room(1), mode="new_room"))
    pipeline = client.app.state.roomrec.pipeline  # type: ignore[attr-defined]

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("recognizer crashed")

    monkeypatch.setattr(pipeline.workers, "decide", broken)
    r = client.post("/v1/scans", json=body(_room(2), robot_id="r2"))
    assert r.status_code == 500
    assert "RuntimeError" in r.json()["detail"]
    scans = dump(app_engine(client))["scans"]
    assert len(scans) == 2  # the acknowledged-or-not scan is in the database, unprocessed


def test_localize_recognizes_another_viewpoint_with_its_pose(tmp_path: Path) -> None:
    pts = _room()
    robot_pose = Pose2(1.5, 0.8, 0.6)
    with make_client(tmp_path) as c:
        first = c.post("/v1/scans", json=body(pts, mode="new_room")).json()
        ann = c.post(
            f"/v1/rooms/{first['room_id']}/annotations",
            json={"kind": "door", "label": "exit", "x": 4.0, "y": 0.0},
        ).json()
        r = c.post("/v1/scans", json=body(seen_from(pts, robot_pose)))
        assert r.status_code == 201
        out = r.json()
        assert out["outcome"] == "recognized" and out["room_id"] == first["room_id"]
        assert out["searched"] == "hint"
        p = out["pose"]
        assert_allclose([p["x"], p["y"]], [robot_pose.x, robot_pose.y], atol=0.05)
        assert abs(math.remainder(p["theta"] - robot_pose.theta, 2 * math.pi)) < math.radians(1)
        assert out["match"]["matched_fraction"] >= 0.7
        assert out["candidates"][0]["room_id"] == first["room_id"]
        # The door comes back where the robot sees it, in the scan frame.
        door = out["annotations"][0]
        assert door["id"] == ann["id"]
        assert_allclose(
            [door["x"], door["y"]], robot_pose.inverse().apply([[4.0, 0.0]])[0], atol=0.05
        )
        room = c.get(f"/v1/rooms/{first['room_id']}").json()
        assert room["version"] == 2
        assert max(w for _, _, w in room["points"]) == 2.0
        robot = c.get("/v1/robots/r1").json()
        assert_allclose(robot["pose"]["x"], robot_pose.x, atol=0.05)


def test_query_recognizes_without_storing(tmp_path: Path) -> None:
    pts = _room()
    with make_client(tmp_path) as c:
        room_id = c.post("/v1/scans", json=body(pts, mode="new_room")).json()["room_id"]
        before = dump(app_engine(c))
        r = c.post(
            "/v1/scans",
            json=body(
                seen_from(pts, Pose2(0.5, 0.2, -0.3)), mode="query", robot_id="visitor", hint=None
            ),
        )
        assert r.status_code == 200
        assert r.json()["outcome"] == "recognized" and r.json()["room_id"] == room_id
        assert r.json()["scan_id"] is None and r.json()["searched"] == "all"
        assert dump(app_engine(c)) == before


def test_extend_room_aligns_to_the_hinted_room_and_merges(tmp_path: Path) -> None:
    pts = _room()
    pose = Pose2(-0.7, 1.1, 2.0)
    with make_client(tmp_path) as c:
        room_id = c.post("/v1/scans", json=body(pts, mode="new_room")).json()["room_id"]
        view = seen_from(pts[:45], pose)  # another viewpoint sees most of the room
        r = c.post(
            "/v1/scans",
            json=body(view, mode="extend_room", hint={"room_id": room_id}, robot_id="r2"),
        )
        assert r.status_code == 201, r.text
        out = r.json()
        assert out["outcome"] == "recognized" and out["room_id"] == room_id
        assert_allclose([out["pose"]["x"], out["pose"]["y"]], [pose.x, pose.y], atol=0.05)
        assert c.get(f"/v1/rooms/{room_id}").json()["version"] == 2


def test_extend_room_that_cannot_be_aligned_is_refused_and_changes_nothing(
    tmp_path: Path,
) -> None:
    with make_client(tmp_path) as c:
        room_id = c.post("/v1/scans", json=body(_room(1), mode="new_room")).json()["room_id"]
        before = dump(app_engine(c))
        other = np.random.default_rng(99).uniform(-30, -20, size=(40, 2))
        r = c.post("/v1/scans", json=body(other, mode="extend_room", hint={"room_id": room_id}))
        assert r.status_code == 422
        assert "aligned" in r.json()["detail"]
        assert dump(app_engine(c)) == before


def test_conflicting_update_is_retried_against_the_fresh_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Another writer updates the room between recognition and the write: no update is lost."""
    pts = _room()
    with make_client(tmp_path) as c:
        room_id = c.post("/v1/scans", json=body(pts, mode="new_room")).json()["room_id"]
        state = c.app.state.roomrec  # type: ignore[attr-defined]
        store, pipeline = state.store, state.pipeline
        # recognition: the tracker's step (tracking, the default) or decide (without)
        name = "track" if pipeline.settings.tracking else "decide"
        real_recognize = getattr(pipeline.workers, name)
        calls = {"n": 0}

        def recognize_then_interfere(*args: object, **kwargs: object) -> object:
            decision = real_recognize(*args, **kwargs)
            calls["n"] += 1
            if calls["n"] == 1:  # another robot's merge lands meanwhile
                from roomrec_core.model import merge_scan
                from service.store import ModelUpdate

                current = store.get_room(room_id)
                merged = merge_scan(current.model, pts, Pose2(), now_s=0.0, config=pipeline.config)
                store.replace_model(ModelUpdate(room_id, current.record.version, merged))
            return decision

        monkeypatch.setattr(pipeline.workers, name, recognize_then_interfere)
        r = c.post("/v1/scans", json=body(seen_from(pts, Pose2(0.3, 0.1, 0.2))))
        assert r.json()["outcome"] == "recognized"
        assert calls["n"] == 2  # recognition re-ran against the fresh model
        room = c.get(f"/v1/rooms/{room_id}").json()
        assert room["version"] == 3  # both updates are in
        assert max(w for _, _, w in room["points"]) == 3.0


def test_recognition_runs_in_a_process_pool_when_configured(tmp_path: Path) -> None:
    pts = _room()
    pose = Pose2(0.4, -0.3, 1.0)
    with make_client(tmp_path, worker_kind="process", workers=1) as c:
        room_id = c.post("/v1/scans", json=body(pts, mode="new_room")).json()["room_id"]
        out = c.post("/v1/scans", json=body(seen_from(pts, pose))).json()
        assert out["outcome"] == "recognized" and out["room_id"] == room_id
        assert_allclose([out["pose"]["x"], out["pose"]["y"]], [pose.x, pose.y], atol=0.05)


def _odometry(motion: Pose2) -> dict[str, float]:
    return {"x": motion.x, "y": motion.y, "theta": motion.theta}


def test_odometry_that_agrees_lets_the_recognition_stand(tmp_path: Path) -> None:
    pts = _room()
    first_pose, second_pose = Pose2(1.5, 0.8, 0.6), Pose2(2.5, 1.4, 0.7)
    with make_client(tmp_path) as c:
        c.post("/v1/scans", json=body(pts, mode="new_room"))
        c.post("/v1/scans", json=body(seen_from(pts, first_pose)))
        motion = first_pose.inverse() @ second_pose  # what the wheels measured
        r = c.post("/v1/scans", json=body(seen_from(pts, second_pose), odometry=_odometry(motion)))
        out = r.json()
        assert out["outcome"] == "recognized"
        assert out["pose"]["x"] == pytest.approx(second_pose.x, abs=0.05)


def test_odometry_that_disagrees_makes_it_ambiguous_and_dead_reckons(tmp_path: Path) -> None:
    pts = _room()
    first_pose, second_pose = Pose2(1.5, 0.8, 0.6), Pose2(2.5, 1.4, 0.7)
    with make_client(tmp_path) as c:
        room_id = c.post("/v1/scans", json=body(pts, mode="new_room")).json()["room_id"]
        c.post("/v1/scans", json=body(seen_from(pts, first_pose)))
        version = c.get(f"/v1/rooms/{room_id}").json()["version"]
        # the scan is taken at second_pose, but the wheels say the robot went 3 m back
        motion = Pose2(-3.0, 0.0, math.pi)
        r = c.post("/v1/scans", json=body(seen_from(pts, second_pose), odometry=_odometry(motion)))
        assert r.status_code == 201
        out = r.json()
        assert out["outcome"] == "ambiguous" and out["pose"] is None
        assert len(out["discriminating"]) > 0
        assert c.get(f"/v1/rooms/{room_id}").json()["version"] == version  # nothing merged
        robot = c.get("/v1/robots/r1").json()
        predicted = first_pose @ motion
        assert robot["room_id"] == room_id
        assert robot["pose"]["x"] == pytest.approx(predicted.x, abs=0.06)
        assert robot["pose"]["y"] == pytest.approx(predicted.y, abs=0.06)
