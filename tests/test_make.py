"""`make run` takes its settings from ROOMREC_* (no fixed flags override them)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from roomrec_eval.launch import free_port

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

needs_make = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def _make(*args: str) -> list[str]:
    """``make`` in the repository, with this interpreter's bin as $(BIN) and the install
    stamp taken as up to date (no pip run)."""
    return ["make", "--no-print-directory", "-C", str(ROOT), "-o", ".venv/.installed", *args]


@needs_make
def test_make_run_passes_no_flag_that_would_override_the_environment() -> None:
    out = subprocess.run(_make("-n", "run"), capture_output=True, text=True, check=True).stdout
    serve = [line for line in out.splitlines() if "roomrec serve" in line]
    assert serve and all(
        flag not in line for line in serve for flag in ("--db", "--host", "--port")
    )


@pytest.mark.slow
@needs_make
@pytest.mark.skipif(not (BIN / "roomrec").exists(), reason="no roomrec command beside python")
def test_make_run_listens_on_roomrec_port_with_roomrec_db_url(tmp_path: Path) -> None:
    port = free_port()
    db = tmp_path / "make-run.db"
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROOMREC_")}
    env.update(
        ROOMREC_PORT=str(port), ROOMREC_DB_URL=f"sqlite:///{db}", ROOMREC_LOG_LEVEL="warning"
    )
    with open(tmp_path / "make-run.log", "wb") as log:
        proc = subprocess.Popen(
            _make("run", f"BIN={BIN}"),
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # make and the daemon in a group of their own, stopped below
        )
    try:
        deadline = time.monotonic() + 60.0
        status = None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                status = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1.0).status_code
                break
            except httpx.TransportError:
                time.sleep(0.2)
        assert status == 200, (tmp_path / "make-run.log").read_text()
        assert db.is_file()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
