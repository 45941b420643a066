"""Run the daemon in a child process on loopback: for the demo, the benchmark and e2e tests.

The child is ``python -m service.cli serve`` (a real uvicorn) on a SQLite file; the parent
talks to it over HTTP only, as a robot would.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx


@dataclass(frozen=True)
class Daemon:
    """A running daemon: where to reach it and where it logs."""

    base_url: str
    process: subprocess.Popen[bytes]
    log_path: Path


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def _log_tail(path: Path, n_lines: int = 20) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n_lines:])
    except OSError:
        return "(no log)"


@contextmanager
def daemon_process(
    *,
    db_path: Path,
    log_path: Path,
    host: str = "127.0.0.1",
    port: int | None = None,
    settings_env: Mapping[str, str] | None = None,
    startup_timeout_s: float = 60.0,
) -> Iterator[Daemon]:
    """Start ``roomrec serve`` on ``db_path`` and stop it on exit.

    Parameters
    ----------
    db_path : Path
        The SQLite file (created and migrated by the daemon).
    log_path : Path
        The daemon's stdout and stderr go here.
    host, port : str, int or None
        Where it listens; a free port when ``port`` is None.
    settings_env : mapping of str to str, optional
        ``ROOMREC_*`` variables for the daemon. Any ``ROOMREC_*`` variable of this process is
        not passed on, so the daemon runs with the defaults plus these.
    startup_timeout_s : float
        How long to wait for ``GET /readyz`` to answer 200 (migrated, kernels loaded).

    Yields
    ------
    Daemon
    """
    port = free_port(host) if port is None else port
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROOMREC_")}
    env.update(settings_env or {})
    cmd = [
        sys.executable,
        "-m",
        "service.cli",
        "serve",
        "--db",
        str(db_path),
        "--host",
        host,
        "--port",
        str(port),
    ]
    base_url = f"http://{host}:{port}"
    with open(log_path, "wb") as log_file:
        proc = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=env)
    try:
        _wait_healthy(proc, base_url, log_path, startup_timeout_s)
        yield Daemon(base_url, proc, log_path)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _wait_healthy(
    proc: subprocess.Popen[bytes], base_url: str, log_path: Path, timeout_s: float
) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"the daemon exited with code {proc.returncode} before answering; its log:\n"
                + _log_tail(log_path)
            )
        try:
            if httpx.get(base_url + "/readyz", timeout=2.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise RuntimeError(
        f"the daemon was not ready ({base_url}/readyz) within {timeout_s:.0f} s; its log:\n"
        + _log_tail(log_path)
    )
