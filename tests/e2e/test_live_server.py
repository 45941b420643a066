"""Against real servers on loopback: concurrent robots lose no update; `roomrec serve` as a
subprocess answers /healthz and a scan."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import uvicorn

from roomrec_core import Pose2
from service.api.app import create_app
from service.settings import Settings
from tests.support import PG_URL_ENV, postgres_schema, separated_points

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'live.db'}"
        return
    base = os.environ.get(PG_URL_ENV)
    if not base:
        pytest.skip(f"PostgreSQL tests need {PG_URL_ENV}")
    with postgres_schema(base) as url:
        yield url


@pytest.fixture
def live_url(db_url: str) -> Iterator[str]:
    """A uvicorn server with the app in this process, on a random free port."""
    port = free_port()
    settings = Settings(db_url=db_url, merge_interval_s=0, decay_interval_s=0)
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline, "server did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(timeout=20)


def test_robots_uploading_at_once_lose_no_update(live_url: str) -> None:
    """Four robots in one room at once: every scan is merged, none is lost or refused."""
    rng = np.random.default_rng(5)
    room = separated_points(rng, 40)
    per_robot = 5
    robots = ("r1", "r2", "r3", "r4")
    with httpx.Client(base_url=live_url, timeout=60) as c:
        r = c.post(
            "/v1/scans", json={"robot_id": "r0", "mode": "new_room", "points": room.tolist()}
        )
        room_id = r.json()["room_id"]

    def pose() -> Pose2:
        x, y = rng.uniform([2.0, 2.0], [10.0, 7.0])
        return Pose2(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))

    views = {robot: [pose() for _ in range(per_robot)] for robot in robots}
    outcomes: dict[str, list[str]] = {r: [] for r in robots}
    start = threading.Barrier(len(robots))

    def robot(name: str) -> None:
        with httpx.Client(base_url=live_url, timeout=60) as c:
            start.wait()
            for pose in views[name]:
                body = {
                    "robot_id": name,
                    "hint": {"room_id": room_id},
                    "points": pose.inverse().apply(room).tolist(),
                }
                outcomes[name].append(c.post("/v1/scans", json=body).json()["outcome"])

    threads = [threading.Thread(target=robot, args=(n,)) for n in outcomes]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert outcomes == {r: ["recognized"] * per_robot for r in robots}
    with httpx.Client(base_url=live_url) as c:
        final = c.get(f"/v1/rooms/{room_id}").json()
    n = len(robots) * per_robot
    assert final["version"] == 1 + n
    weights = np.array(final["points"])[:, 2]
    # Every scan saw every feature: each weight counts all merges, none was lost.
    assert len(weights) == len(room)
    assert (weights == 1 + n).all()


def test_roomrec_serve_subprocess_answers_healthz_and_a_scan(tmp_path: Path) -> None:
    port = free_port()
    env = {**os.environ, "ROOMREC_MERGE_INTERVAL_S": "0", "ROOMREC_DECAY_INTERVAL_S": "0"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "service.cli",
            "serve",
            "--db",
            str(tmp_path / "sub.db"),
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
            try:
                health = httpx.get(f"{url}/healthz", timeout=2)
                break
            except httpx.TransportError:
                assert time.monotonic() < deadline, "roomrec serve did not come up"
                time.sleep(0.1)
        assert health.json() == {"status": "ok"}
        while (ready := httpx.get(f"{url}/readyz", timeout=5)).status_code != 200:
            assert time.monotonic() < deadline + 60, ready.text
            time.sleep(0.1)
        assert ready.json()["status"] == "ready"
        pts = separated_points(np.random.default_rng(1), 20).tolist()
        r = httpx.post(
            f"{url}/v1/scans",
            json={"robot_id": "r1", "points": pts},
            headers={"X-Request-ID": "e2e-scan-1"},
            timeout=30,
        )
        assert r.status_code == 201 and r.headers["x-request-id"] == "e2e-scan-1"
        assert r.json()["outcome"] == "new_room"
        assert (tmp_path / "sub.db").is_file()
    finally:
        proc.terminate()
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    # stdout is a pipe: JSON lines (ROOMREC_LOG_FORMAT=auto), uvicorn's among them; the scan's
    # record and its access line carry the request's id
    records = [json.loads(line) for line in out.decode().splitlines() if line.strip()]
    of_scan = [x for x in records if x["request_id"] == "e2e-scan-1"]
    assert [x["logger"] for x in of_scan] == ["roomrec.scans", "uvicorn.access"]
    assert of_scan[0]["event"] == "scan" and of_scan[0]["outcome"] == "new_room"
    assert "POST /v1/scans" in of_scan[1]["message"]
