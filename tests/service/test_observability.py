"""What an operator sees: the request id on every answer and in every log line, JSON logs
with each scan's and job's fields, keys kept out of the logs, and the metrics (HTTP, process,
jobs, build) in each app's own registry."""

from __future__ import annotations

import io
import json
import logging
import re
import subprocess
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service import logs
from service.build import CHECKOUT, _checkout_sha, build_info
from service.commands import openapi_document
from tests.support import T0, FakeClock, body, make_client, room_points

HEX32 = re.compile(r"[0-9a-f]{32}")
TOKEN = "s3cret-Admin-Token-0xC0FFEE"


class Captured:
    """The lines one :func:`service.logs.handler` wrote."""

    def __init__(self, stream: io.StringIO) -> None:
        self.stream = stream

    def lines(self) -> list[str]:
        return self.stream.getvalue().splitlines()

    def records(self) -> list[dict[str, Any]]:
        return [json.loads(line) for line in self.lines()]


@pytest.fixture
def json_logs() -> Iterator[Captured]:
    """Every record at INFO and above, from any logger, as the daemon's JSON lines."""
    yield from _capture("json")


@pytest.fixture
def text_logs() -> Iterator[Captured]:
    yield from _capture("text")


def _capture(log_format: logs.LogFormat) -> Iterator[Captured]:
    stream = io.StringIO()
    handler = logs.handler(log_format, stream)
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    try:
        yield Captured(stream)
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


def _scan(client: TestClient, seed: int = 1, **fields: Any) -> Any:
    return client.post("/v1/scans", json=body(room_points(np.random.default_rng(seed)), **fields))


# ---- X-Request-ID -------------------------------------------------------------------------


def test_a_valid_request_id_is_echoed_and_a_missing_one_is_made(client: TestClient) -> None:
    for given in ("abc-123", "0b6f9a0e-8f7c-4c47-9d0e-3b8b2a1f5c11", "Root=1-5759e988:x/y+z"):
        r = client.get("/healthz", headers={"X-Request-ID": given})
        assert r.headers["x-request-id"] == given
    made = {client.get("/healthz").headers["x-request-id"] for _ in range(3)}
    assert len(made) == 3 and all(HEX32.fullmatch(m) for m in made)


@pytest.mark.parametrize(
    "bad", ["", "has space", "a" * 129, "<script>", "-starts-with-a-dash", 'quote"d', "é"]
)
def test_a_request_id_that_does_not_fit_is_replaced(client: TestClient, bad: str) -> None:
    r = client.get("/healthz", headers={"X-Request-ID": bad.encode()})
    assert HEX32.fullmatch(r.headers["x-request-id"])


def test_every_error_answer_carries_the_request_id(tmp_path: Path) -> None:
    rid = {"X-Request-ID": "err-1"}
    with make_client(tmp_path, raise_server_exceptions=False, max_body_bytes=1024) as c:
        state = c.app.state.roomrec  # type: ignore[attr-defined]
        answers = {
            404: c.get("/v1/rooms/99", headers=rid),
            422: c.post("/v1/scans", json={"robot_id": "r1"}, headers=rid),
            413: c.post("/v1/scans", content=b"x" * 2000, headers=rid),
            400: c.get("/healthz", headers={**rid, "Host": "evil.example"}),
        }

        def broken() -> None:
            raise RuntimeError("a bug")

        state.store.stats = broken
        answers[500] = c.get("/v1/admin/stats", headers=rid)
    for status, r in answers.items():
        assert r.status_code == status, (status, r.text)
        assert r.headers.get("x-request-id") == "err-1", status
    with make_client(tmp_path / "p", admin_token=TOKEN) as c:
        for status, r in {
            401: c.get("/v1/rooms", headers=rid),
            403: c.post("/v1/admin/jobs/decay", headers={**rid, "Authorization": "Bearer no"}),
        }.items():
            assert r.status_code in (401, 403) and r.headers["x-request-id"] == "err-1", status


def test_the_openapi_document_declares_the_request_id_on_every_answer() -> None:
    doc = json.loads(openapi_document())
    ref = {"$ref": "#/components/headers/X-Request-ID"}
    assert doc["components"]["headers"]["X-Request-ID"]["required"] is True
    answers = [
        (path, code, response)
        for path, item in doc["paths"].items()
        for op in item.values()
        for code, response in op["responses"].items()
    ]
    assert len(answers) > 50
    assert all(a[2]["headers"]["X-Request-ID"] == ref for a in answers)


# ---- logs -----------------------------------------------------------------------------------


def test_json_log_lines_carry_the_request_id_and_the_scans_fields(
    client: TestClient, json_logs: Captured
) -> None:
    founded = _scan(client, mode="new_room", robot_id="bot-7")
    r = client.post(
        "/v1/scans",
        json=body(room_points(np.random.default_rng(1)), robot_id="bot-7"),
        headers={"X-Request-ID": "scan-req-42"},
    )
    assert r.status_code == 201 and r.headers["x-request-id"] == "scan-req-42"
    records = json_logs.records()  # every line is one JSON object
    assert records and all({"timestamp", "level", "logger", "message"} <= set(x) for x in records)
    scans = [x for x in records if x.get("event") == "scan"]
    assert [x["request_id"] for x in scans] == [founded.headers["x-request-id"], "scan-req-42"]
    line = scans[1]
    assert line["logger"] == "roomrec.scans" and line["level"] == "INFO"
    answer = r.json()
    assert (line["scan_id"], line["robot_id"], line["mode"]) == (
        answer["scan_id"],
        "bot-7",
        "localize",
    )
    assert (line["outcome"], line["room_id"]) == (answer["outcome"], answer["room_id"])
    assert line["outcome"] == "recognized"
    assert 0 < line["recognize_ms"] <= line["total_ms"]
    assert line["timestamp"].endswith("+00:00")
    # every line written while that request was answered carries its id
    assert {
        x["request_id"] for x in records if x["message"].startswith(f"scan {answer['scan_id']}")
    } == {"scan-req-42"}


def test_a_job_run_is_logged_with_its_status_and_duration(
    client: TestClient, json_logs: Captured
) -> None:
    client.post("/v1/admin/jobs/decay", headers={"X-Request-ID": "job-1"})
    jobs = [x for x in json_logs.records() if x.get("event") == "job"]
    assert len(jobs) == 1
    job = jobs[0]
    assert (job["job"], job["status"], job["trigger"], job["request_id"]) == (
        "decay",
        "ok",
        "admin",
        "job-1",
    )
    assert job["duration_s"] >= 0 and job["detail"] == {"rooms": 0, "pruned_points": 0}


def test_text_log_lines_show_the_request_id_and_the_fields(
    client: TestClient, text_logs: Captured
) -> None:
    _scan(client, mode="new_room", robot_id="bot-9")
    client.post("/v1/admin/jobs/decay", headers={"X-Request-ID": "txt-1"})
    line = next(x for x in text_logs.lines() if '"event": "job"' in x)
    assert " INFO roomrec.jobs [txt-1] job decay: ok {" in line
    fields = json.loads(line[line.index("{") :])
    assert fields["status"] == "ok" and "request_id" not in fields


def test_keys_never_reach_the_logs(
    tmp_path: Path, json_logs: Captured, monkeypatch: pytest.MonkeyPatch
) -> None:
    # uvicorn's own logging config (an earlier in-process server in this run) can stop
    # uvicorn.access from propagating to the root handler under test: let it through.
    for name in ("uvicorn", "uvicorn.access"):
        logger = logging.getLogger(name)
        monkeypatch.setattr(logger, "propagate", True)
        monkeypatch.setattr(logger, "disabled", False)
        monkeypatch.setattr(logger, "level", logging.NOTSET)
    with make_client(tmp_path, admin_token=TOKEN) as c:
        bearer = {"Authorization": f"Bearer {TOKEN}"}
        assert c.get(f"/dashboard?key={TOKEN}", follow_redirects=False).status_code == 303
        assert c.get("/v1/admin/stats", headers=bearer).status_code == 200
        scan = body(room_points(np.random.default_rng(2)), mode="new_room")
        assert c.post("/v1/scans", json=scan, headers=bearer).status_code == 201
        c.get("/v1/rooms", headers={"Authorization": f"Bearer {TOKEN}x"})  # refused
    # what uvicorn's access log writes for the dashboard request (no uvicorn in TestClient)
    logs.redact_access_log()
    logging.getLogger("uvicorn.access").info(
        '%s - "%s %s HTTP/%s" %d', "127.0.0.1:5", "GET", f"/dashboard?key={TOKEN}&x=1", "1.1", 303
    )
    text = json_logs.stream.getvalue()
    assert json_logs.records() and TOKEN not in text
    access = [r for r in json_logs.records() if r["logger"] == "uvicorn.access"][-1]
    assert "/dashboard?key=***&x=1" in access["message"]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_auto_is_text_on_a_terminal_and_json_elsewhere() -> None:
    assert logs.resolve("auto", _Terminal()) == "text"
    assert logs.resolve("auto", io.StringIO()) == "json"
    assert logs.resolve("json", _Terminal()) == "json"
    assert logs.resolve("text", io.StringIO()) == "text"


def test_configure_installs_one_handler_and_leaves_a_configured_root_alone() -> None:
    root = logging.Logger("a-root")  # outside the hierarchy: the test runner's root stays
    first, second = io.StringIO(), io.StringIO()
    assert logs.configure(level="warning", log_format="json", stream=first, root=root)
    assert logs.configure(level="info", log_format="json", stream=second, root=root)
    assert [type(h) for h in root.handlers] == [logs.DaemonHandler]
    root.info("hello", extra={"event": "x", "n": 3})
    assert first.getvalue() == ""
    line = json.loads(second.getvalue())
    assert (line["message"], line["event"], line["n"], line["level"]) == ("hello", "x", 3, "INFO")
    assert line["request_id"] is None  # outside a request

    theirs = logging.Logger("their-root")
    foreign = logging.StreamHandler(io.StringIO())
    theirs.addHandler(foreign)
    assert not logs.configure(level="info", log_format="json", root=theirs)
    assert theirs.handlers == [foreign]


# ---- metrics --------------------------------------------------------------------------------


def test_metrics_expose_http_requests_by_route_template_method_and_status(tmp_path: Path) -> None:
    with make_client(tmp_path / "a") as a, make_client(tmp_path / "b") as b:
        a.get("/v1/rooms/7")
        a.get("/v1/rooms/8")
        a.post("/v1/scans", json={"robot_id": "r1"})
        a.get("/no/such/path")
        text = a.get("/metrics").text
        assert (
            'http_requests_total{handler="/v1/rooms/{room_id}",method="GET",status="404"} 2.0'
            in text
        )
        assert 'http_requests_total{handler="/v1/scans",method="POST",status="422"} 1.0' in text
        assert 'http_requests_total{handler="none",method="GET",status="404"} 1.0' in text
        assert 'http_request_duration_seconds_bucket{handler="/v1/rooms/{room_id}",' in text
        other = b.get("/metrics").text  # its own registry: no request of app a
        assert "/v1/rooms/{room_id}" not in other


def test_metrics_expose_the_process_and_the_build(tmp_path: Path) -> None:
    with make_client(tmp_path, git_sha="f" * 40) as c:
        text = c.get("/metrics").text
        version = c.get("/v1/version").json()
    for name in (
        "process_resident_memory_bytes",
        "process_cpu_seconds_total",
        "process_open_fds",
        "python_info",
        "python_gc_collections_total",
    ):
        assert re.search(rf"^{name}(\{{.*\}})? \S+$", text, flags=re.M), name
    info = build_info("f" * 40)
    assert version == {"version": info.version, "python": info.python, "git_sha": "f" * 40}
    assert (
        f'roomrec_build_info{{git_sha="{"f" * 40}",python="{info.python}",'
        f'version="{info.version}"}} 1.0' in text
    )


def test_build_info_reads_the_package_and_the_checkout() -> None:
    _checkout_sha.cache_clear()  # read once per process: a commit made since must not fail this
    info = build_info()
    assert info.version == metadata.version("roomrec")
    head = subprocess.run(
        ["git", "-C", str(CHECKOUT), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    expected = head.stdout.strip() if head.returncode == 0 else "unknown"
    assert info.git_sha == expected
    assert build_info("").git_sha == expected  # an empty ROOMREC_GIT_SHA is unset


def test_job_metrics_count_runs_time_them_and_keep_the_last_success(
    tmp_path: Path, clock: FakeClock
) -> None:
    with make_client(tmp_path, clock=clock) as c:
        state = c.app.state.roomrec  # type: ignore[attr-defined]
        assert c.post("/v1/admin/jobs/decay").status_code == 200
        with state.jobs.guard.hold("decay"):  # another run holds the job
            assert c.post("/v1/admin/jobs/decay").status_code == 409

        def broken() -> dict[str, int]:
            raise RuntimeError("disk full")

        clock.advance(60)
        state.jobs.decay_and_prune = broken
        failed = c.post("/v1/admin/jobs/decay")
        assert failed.status_code == 500 and "disk full" in failed.json()["detail"]
        text = c.get("/metrics").text
    for status in ("ok", "refused", "failed"):
        assert f'roomrec_job_runs_total{{job="decay",status="{status}"}} 1.0' in text
    for status in ("ok", "failed"):
        assert f'roomrec_job_duration_seconds_count{{job="decay",status="{status}"}} 1.0' in text
    assert 'roomrec_job_duration_seconds_count{job="decay",status="refused"}' not in text
    # the failed run, a minute later, leaves the last success where the ok run put it
    last = re.search(
        r'^roomrec_job_last_success_timestamp_seconds\{job="decay"\} (\S+)$', text, re.M
    )
    assert last is not None and float(last.group(1)) == T0.timestamp()
    assert 'roomrec_job_last_success_timestamp_seconds{job="merge-duplicates"}' not in text
