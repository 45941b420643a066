"""A daemon stopped during its first kernel compile (an empty numba cache) does not wait for
the compile: SIGTERM ends it within a few seconds, its compile child with it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from roomrec_eval.launch import free_port

pytestmark = pytest.mark.slow


def _children(pid: int) -> set[int]:
    """The process ids whose parent is ``pid`` (Linux /proc)."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_serving(proc: subprocess.Popen[bytes], base_url: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(base_url + "/healthz", timeout=2.0).status_code == 200:
                return
        except httpx.TransportError:
            time.sleep(0.05)
    raise AssertionError(f"the daemon never answered /healthz (exit code {proc.poll()})")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads /proc (Linux)")
def test_sigterm_during_the_first_kernel_compile_exits_within_5_s(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROOMREC_")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")  # empty: every kernel compiles
    port = free_port()
    base_url = f"http://127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "service.cli", "serve", "--db", str(tmp_path / "r.db")]
    log_path = tmp_path / "serve.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [*cmd, "--port", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT
        )
    try:
        _wait_serving(proc, base_url)
        ready = httpx.get(base_url + "/readyz", timeout=5.0)
        # the compile takes seconds: the daemon serves, not ready, a compile child running
        assert ready.status_code == 503 and "kernels" in ready.json()["detail"], ready.text
        compiling = _children(proc.pid)
        assert compiling, "no compile child"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
        stopped_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log_path.read_text()
    assert stopped_s < 5.0, f"the daemon took {stopped_s:.1f} s to stop:\n{text[-2000:]}"
    # uvicorn, its shutdown done, ends by raising the signal again
    assert proc.returncode == -signal.SIGTERM, (proc.returncode, text[-2000:])
    assert "Application shutdown complete" in text and "Traceback" not in text, text[-2000:]
    deadline = time.monotonic() + 5.0
    while any(_alive(c) for c in compiling) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(c) for c in compiling), "the compile child outlived the daemon"
    print(f"the daemon stopped {stopped_s:.2f} s after SIGTERM during its first compile")
