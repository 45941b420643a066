"""Settings, migrations and the committed OpenAPI document."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError
from sqlalchemy import inspect

from service import db
from service.commands import openapi_document
from service.settings import Settings
from service.store import tables

REPO = Path(__file__).resolve().parents[2]
API_MD = REPO / "docs" / "api.md"


def test_settings_defaults_are_safe() -> None:
    s = Settings(_env_file=None)
    assert s.db_url == "sqlite:///./roomrec.db"
    assert (s.host, s.port) == ("127.0.0.1", 8080)
    assert s.max_points == 100_000 and s.max_coordinate_m == 100.0
    assert s.admin_token is None and s.keep_stereo_images is False
    assert s.recognition_threshold == 0.7


def test_settings_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROOMREC_PORT", "9001")
    monkeypatch.setenv("ROOMREC_WEIGHTING_SCHEME", "time_decay")
    monkeypatch.setenv("ROOMREC_HALF_LIFE_S", "60")
    monkeypatch.setenv("ROOMREC_ADMIN_TOKEN", "hunter2")
    s = Settings()
    assert s.port == 9001
    cfg = s.maintenance_config()
    assert (cfg.scheme, cfg.half_life_s) == ("time_decay", 60.0)
    assert s.admin_token is not None and s.admin_token.get_secret_value() == "hunter2"
    assert "hunter2" not in repr(s)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("port", "70000"),
        ("weighting_scheme", "forever"),
        ("recognition_threshold", "1.5"),
        ("max_points", "0"),
    ],
)
def test_bad_settings_are_refused(monkeypatch: pytest.MonkeyPatch, name: str, value: str) -> None:
    monkeypatch.setenv(f"ROOMREC_{name.upper()}", value)
    with pytest.raises(ValidationError, match=name):
        Settings()


def test_every_setting_has_a_description() -> None:
    for name, field in Settings.model_fields.items():
        assert field.description, name


def test_migrations_build_the_orm_schema_from_empty_and_back(tmp_path: Path) -> None:
    engine = db.make_engine(f"sqlite:///{tmp_path / 'm.db'}")
    assert db.table_names(engine) == []
    db.upgrade(engine)
    insp = inspect(engine)
    for table in tables.Base.metadata.sorted_tables:
        got = {c["name"] for c in insp.get_columns(table.name)}
        assert got == {c.name for c in table.columns}, table.name
    db.upgrade(engine)  # idempotent
    db.downgrade(engine)
    assert db.table_names(engine) == ["alembic_version"]
    engine.dispose()


def test_sqlite_connections_use_wal_and_foreign_keys(tmp_path: Path) -> None:
    engine = db.make_engine(f"sqlite:///{tmp_path / 'p.db'}", busy_timeout_ms=1234)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 1234
    engine.dispose()


def test_alembic_cli_works_from_another_directory(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    env = {**os.environ, "ROOMREC_DB_URL": url}
    alembic = Path(sys.executable).parent / "alembic"
    subprocess.run(
        [str(alembic), "-c", str(REPO / "alembic.ini"), "upgrade", "head"],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
    )
    engine = db.make_engine(url)
    assert "rooms" in db.table_names(engine)
    engine.dispose()


def test_openapi_json_is_up_to_date() -> None:
    committed = (REPO / "openapi.json").read_text()
    assert committed == openapi_document(), "openapi.json is stale: run make openapi"


def test_operation_ids_are_tag_dash_name_and_unique() -> None:
    doc = json.loads(openapi_document())
    ids = [op["operationId"] for path in doc["paths"].values() for op in path.values()]
    assert len(ids) == len(set(ids))
    for op_id in ids:
        assert re.fullmatch(r"[a-z]+-[a-z0-9-]+", op_id), op_id


def test_every_path_of_the_contract_is_served_and_every_served_path_is_in_it() -> None:
    doc = json.loads(openapi_document())
    served = {
        (method.upper(), re.sub(r"\{[^}]+\}", "{}", path))
        for path, ops in doc["paths"].items()
        for method in ops
    }
    wanted = set()
    for method, path in re.findall(r"`(GET|POST|PATCH|DELETE) (/[^`\s]*)", API_MD.read_text()):
        path = path.split("?")[0]  # a list's query parameters, shown after the path
        wanted.add((method, re.sub(r"\{[^}]+\}", "{}", path)))
    assert wanted, "no endpoints found in api.md"
    assert wanted <= served, sorted(wanted - served)
    assert served <= wanted, f"document these in docs/api.md: {sorted(served - wanted)}"


def test_every_field_of_the_api_is_named_in_the_contract() -> None:
    schemas = json.loads(openapi_document())["components"]["schemas"]
    text = API_MD.read_text()
    missing = {
        name: unnamed
        for name, schema in schemas.items()
        if (
            unnamed := [f for f in schema.get("properties", {}) if not re.search(rf"\b{f}\b", text)]
        )
    }
    assert not missing, f"describe these fields in docs/api.md: {missing}"


def test_the_migrations_build_exactly_the_orm_tables(tmp_path: Path) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    engine = db.make_engine(f"sqlite:///{tmp_path / 'schema.db'}")
    db.upgrade(engine)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), tables.Base.metadata)
    assert diff == [], "add a migration for: " + repr(diff)
