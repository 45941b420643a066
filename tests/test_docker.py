"""The container files parse and say what a deployment needs (no Docker engine runs here)."""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

DOCKER = Path(__file__).resolve().parents[1] / "docker"


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    rows = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            keyword, _, rest = line.partition(" ")
            rows.append((keyword.upper(), rest.strip()))
    return rows


def test_dockerfile_uses_a_slim_python_base_and_a_non_root_user() -> None:
    rows = dockerfile_instructions()
    assert rows[0][0] == "FROM" and "python:3.11-slim" in rows[0][1]
    users = [rest for keyword, rest in rows if keyword == "USER"]
    assert users and users[-1] not in ("root", "0")


def test_dockerfile_keeps_the_database_on_a_volume_and_checks_health() -> None:
    rows = dict(dockerfile_instructions())
    assert "/data" in rows["VOLUME"]
    assert "/healthz" in rows["HEALTHCHECK"]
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
        assert any("postgresql" in part for part in service["command"])
    assert set(compose["volumes"]) >= {"roomrec-data", "postgres-data"}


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
            assert "ROOMREC_ADMIN_TOKEN" in service["environment"], name
