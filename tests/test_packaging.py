"""What the shipped code imports is installed by `make install` (the main dependencies); the
wheel ships everything the daemon needs (its migrations too)."""

from __future__ import annotations

import ast
import importlib.metadata as md
import os
import re
import shutil
import site
import sqlite3
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path
from typing import Any

import httpx
import pytest

from roomrec_eval.launch import free_port

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("roomrec_core", "service", "roomrec_eval", "roomrec_client")


def _imported_modules() -> set[str]:
    names: set[str] = set()
    for package in SHIPPED:
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.Import):
                    names.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - set(SHIPPED) - {"__future__"}


def _distribution(requirement: str) -> str:
    name = re.split(r"[\s<>=!~\[;(]", requirement.strip(), maxsplit=1)[0]
    return name.lower().replace("_", "-")


def _installed_with(roots: set[str]) -> set[str]:
    """The distributions ``roots`` install: themselves and what they require (no extras)."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            reqs = md.requires(name) or []
        except md.PackageNotFoundError:
            continue
        todo += [_distribution(r) for r in reqs if "extra ==" not in r]
    return seen


def test_every_third_party_import_of_the_shipped_code_is_installed_by_make_install() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    installed = _installed_with({_distribution(r) for r in project["dependencies"]})
    # the postgres, open3d and bags extras are imported only where they are asked for
    extras = {"psycopg", "open3d", "rosbags"}
    of_module = md.packages_distributions()
    missing = {
        module: dists
        for module in sorted(_imported_modules())
        if not (dists := {d.lower().replace("_", "-") for d in of_module.get(module, [module])})
        & (installed | extras)
    }
    assert not missing, (
        f"imported by roomrec_core/service/roomrec_eval, not installed by make install: {missing}"
    )


NOT_SOURCES = (
    ".git",
    ".venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".*_cache",
    ".hypothesis",
    "roomrec.db*",
)


def _run(*cmd: str | Path, **kwargs: Any) -> str:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{cmd} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def _wheel_venv(tmp_path: Path) -> tuple[Path, Path]:
    """Build the wheel from a clean copy of the sources (a build in the tree would reuse a
    stale ``build/``) and install it (no dependencies) into a new venv that borrows this
    interpreter's installed dependencies through a ``.pth`` file (their ``.pth`` files, the
    editable install's among them, are not run there); the wheel and the venv."""
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*NOT_SOURCES))
    _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", tmp_path / "dist", src)
    (wheel,) = (tmp_path / "dist").glob("roomrec-*.whl")
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", venv)
    python = venv / "bin" / "python"
    purelib = _run(python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))")
    (Path(purelib.strip()) / "roomrec-test-deps.pth").write_text("\n".join(site.getsitepackages()))
    _run(sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps", wheel)
    return wheel, venv


@pytest.mark.slow
def test_the_wheel_ships_the_migrations_and_its_daemon_serves(tmp_path: Path) -> None:
    wheel, venv = _wheel_venv(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    versions = {
        f"roomrec_migrations/versions/{p.name}" for p in ROOT.glob("migrations/versions/*.py")
    }
    assert {"roomrec_migrations/env.py", "roomrec_migrations/script.py.mako"} | versions <= names
    pages = {f"service/api/{p.relative_to(ROOT / 'service' / 'api')}" for p in _page_files()}
    assert pages and pages <= names, sorted(pages - names)  # the dashboard's templates, files
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROOMREC_", "PYTHON"))}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    where = _run(
        venv / "bin" / "python",
        "-c",
        "import roomrec_core, roomrec_migrations, service; "
        "print(roomrec_core.__file__, roomrec_migrations.__file__, service.__file__)",
        cwd=tmp_path,  # not the repository: nothing may come from the source tree
        env=env,
    ).split()
    assert all(Path(p).is_relative_to(venv) for p in where), where
    # the pages' templates and files load from the installed package (Swagger UI's from
    # fastapi-offline's)
    loaded = _run(
        venv / "bin" / "python",
        "-c",
        "from service.api.pages import environment; from service.api.routes import static; "
        "names = environment().list_templates(); "
        "sizes = [len(static.asset(n)[0]) for n in static.ASSETS]; "
        "print(len(names), min(sizes), static.__file__)",
        cwd=tmp_path,
        env=env,
    ).split()
    assert int(loaded[0]) == len(list((ROOT / "service/api/templates").glob("*.html")))
    assert int(loaded[1]) > 0 and Path(loaded[2]).is_relative_to(venv), loaded
    port, db_path = free_port(), tmp_path / "wheel.db"
    with open(tmp_path / "serve.log", "wb") as log:
        proc = subprocess.Popen(
            [venv / "bin" / "roomrec", "serve", "--db", db_path, "--port", str(port)],
            cwd=tmp_path,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        assert _healthz(proc, f"http://127.0.0.1:{port}") == 200, (
            tmp_path / "serve.log"
        ).read_text()
        assert httpx.get(f"http://127.0.0.1:{port}/v1/rooms").json()["count"] == 0
        # Ready too: the installed wheel's kernels compile (an empty cache: slow on a busy
        # machine; a SIGTERM during that compile does not wait for it: test_warm_up_stop).
        assert _ready(f"http://127.0.0.1:{port}"), (tmp_path / "serve.log").read_text()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    with sqlite3.connect(db_path) as conn:
        tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master")}
    assert {"alembic_version", "rooms", "scans"} <= tables


def _page_files() -> list[Path]:
    """The dashboard's templates and static files in the source tree."""
    api = ROOT / "service" / "api"
    return sorted([*api.glob("templates/*.html"), *api.glob("static/*")])


def _ready(base_url: str, timeout_s: float = 300.0) -> bool:
    """Whether ``GET /readyz`` answers 200 within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if httpx.get(base_url + "/readyz", timeout=5.0).status_code == 200:
            return True
        time.sleep(0.5)
    return False


def _healthz(proc: subprocess.Popen[bytes], base_url: str, timeout_s: float = 120.0) -> int | None:
    """``GET /healthz``'s status once the daemon answers; None if it exits or never answers."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            return httpx.get(base_url + "/healthz", timeout=2.0).status_code
        except httpx.TransportError:
            time.sleep(0.2)
    return None
