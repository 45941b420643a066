"""The container files parse and say what a deployment needs (no Docker engine runs here)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCKER = ROOT / "docker"
PINNED_PYTHON = re.compile(r"^python:3\.11\.\d+-slim-bookworm(@sha256:[0-9a-f]{64})?$")


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    rows = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            keyword, _, rest = line.partition(" ")
            rows.append((keyword.upper(), rest.strip()))
    return rows


def test_dockerfile_builds_the_wheel_in_one_stage_and_runs_it_in_a_pinned_slim_base() -> None:
    rows = dockerfile_instructions()
    froms = [rest.split() for keyword, rest in rows if keyword == "FROM"]
    assert [f[1:] for f in froms] == [["AS", "builder"], ["AS", "runtime"]]
    assert all(PINNED_PYTHON.match(f[0]) for f in froms), froms
    runtime = rows[[i for i, (k, _) in enumerate(rows) if k == "FROM"][1] :]
    assert any(k == "COPY" and rest.startswith("--from=builder") for k, rest in runtime)
    assert not any(k == "COPY" and "roomrec_core" in rest for k, rest in runtime)
    users = [rest for keyword, rest in rows if keyword == "USER"]
    assert users and users[-1] not in ("root", "0")


def test_the_kernel_cache_is_compiled_at_build_time_by_the_runtime_user() -> None:
    rows = dockerfile_instructions()
    runtime = rows[[i for i, (k, _) in enumerate(rows) if k == "FROM"][1] :]
    env = " ".join(rest for keyword, rest in runtime if keyword == "ENV")
    cache = re.search(r"NUMBA_CACHE_DIR=(\S+)", env)
    assert cache and not cache.group(1).startswith("/data")  # not the volume
    keywords = [k for k, _ in runtime]
    user_at = keywords.index("USER")
    created = [i for i, (k, rest) in enumerate(runtime) if k == "RUN" and "useradd" in rest]
    assert created and created[0] < user_at
    assert "chown" in runtime[created[0]][1] and "$NUMBA_CACHE_DIR" in runtime[created[0]][1]
    warm = [i for i, (k, rest) in enumerate(runtime) if k == "RUN" and "warm_up()" in rest]
    assert warm and warm[0] > user_at  # warmed up as the user that runs the daemon
    assert "NUMBA_CPU_NAME=generic" in env  # the cache stays valid on another host's CPU


def test_dockerignore_keeps_the_venv_git_databases_caches_and_builds_out() -> None:
    lines = {
        line.strip().rstrip("/")
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert {".venv", ".git", "*.db", "**/__pycache__", "build", "dist", "docker/.env"} <= lines
    assert {".pytest_cache", ".mypy_cache", ".ruff_cache"} <= lines


def test_dockerfile_keeps_the_database_on_a_volume_and_checks_health() -> None:
    rows = dict(dockerfile_instructions())
    assert "/data" in rows["VOLUME"]
    assert "/readyz" in rows["HEALTHCHECK"]
    cmd = shlex.split(rows["CMD"].replace('"', "").replace(",", " ").strip("[]"))
    assert cmd[:2] == ["roomrec", "serve"]
    assert "/data/roomrec.db" in cmd


def test_compose_runs_the_daemon_with_a_volume_and_has_a_postgres_fleet_profile() -> None:
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    services = compose["services"]
    daemon = services["roomrec"]
    assert any(v.endswith(":/data") for v in daemon["volumes"])
    assert "fleet" in services["postgres"]["profiles"]
    fleet = [s for name, s in services.items() if name.startswith("roomrec-fleet")]
    assert len(fleet) >= 2
    for service in fleet:
        assert service["command"][:2] == ["roomrec", "serve"]
        assert "--db" not in service["command"]  # ROOMREC_DB_URL, from the env file
    assert set(compose["volumes"]) >= {"roomrec-data", "postgres-data"}


def test_compose_takes_its_secrets_from_an_env_file_and_pins_its_images() -> None:
    text = (DOCKER / "compose.yaml").read_text()
    compose = yaml.safe_load(text)
    for name, service in compose["services"].items():
        assert service.get("env_file") == ".env", name
        assert "environment" not in service, f"{name}: secrets go in docker/.env"
        image = service["image"]
        assert ":" in image and not image.endswith(":latest"), image
    assert re.fullmatch(r"postgres:\d+\.\d+(-\w+)?", compose["services"]["postgres"]["image"])
    assert "PASSWORD" not in text and "postgresql+psycopg://" not in text
    example = dict(
        line.split("=", 1)
        for line in (DOCKER / ".env.example").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    )
    assert {"POSTGRES_PASSWORD", "ROOMREC_DB_URL", "ROOMREC_ADMIN_TOKEN"} <= set(example)
    assert example["POSTGRES_PASSWORD"] in example["ROOMREC_DB_URL"]
    assert "docker/.env" in (ROOT / ".gitignore").read_text().split()


def test_dockerfile_installs_the_wheel_with_its_migrations_not_the_source_tree() -> None:
    runs = " ".join(rest for keyword, rest in dockerfile_instructions() if keyword == "RUN")
    copies = [rest.split() for keyword, rest in dockerfile_instructions() if keyword == "COPY"]
    assert "pip wheel" in runs and ".whl" in runs
    assert "pip install -e" not in runs and "--editable" not in runs
    assert any(parts[0] == "migrations" for parts in copies)
    assert "roomrec_migrations" in runs  # the link the wheel's package comes through


def test_the_container_serves_protected_unless_told_otherwise() -> None:
    rows = dict(dockerfile_instructions())
    assert "--insecure" not in rows["CMD"]
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    for name, service in compose["services"].items():
        if name.startswith("roomrec"):
            assert "--insecure" not in service.get("command", [])
            assert service["env_file"] == ".env", name  # ROOMREC_ADMIN_TOKEN, API keys
