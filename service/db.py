"""Database engine and schema migrations.

SQLite gets WAL, foreign keys, a busy timeout and ``BEGIN IMMEDIATE`` for write
transactions (so two writers queue on the lock instead of failing on a stale snapshot).
The schema is changed only by the Alembic migrations in ``migrations/``, installed as the
package ``roomrec_migrations`` (the wheel ships it; an editable install maps it to the folder).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, inspect
from sqlalchemy.engine import make_url

MIGRATIONS_PACKAGE = "roomrec_migrations"

# Execution option that makes a SQLite transaction start with BEGIN IMMEDIATE.
WRITE_OPTION = "roomrec_write"


def make_engine(
    db_url: str, *, busy_timeout_ms: int = 10000, synchronous: str = "NORMAL"
) -> Engine:
    """An engine for ``db_url``; SQLite connections are configured for a concurrent daemon.

    Parameters
    ----------
    db_url : str
        SQLAlchemy URL, e.g. ``sqlite:///./roomrec.db`` or
        ``postgresql+psycopg://user@host/db``.
    busy_timeout_ms : int
        SQLite only: how long to wait for a lock.
    synchronous : {"OFF", "NORMAL", "FULL"}
        SQLite only: the ``synchronous`` pragma.
    """
    url = make_url(db_url)
    if url.get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True)
    if url.database and url.database != ":memory:":
        Path(url.database).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(
        url, connect_args={"check_same_thread": False, "timeout": busy_timeout_ms / 1000.0}
    )

    @event.listens_for(engine, "connect")
    def _configure(dbapi_conn: Any, _record: Any) -> None:
        dbapi_conn.isolation_level = None  # we emit BEGIN ourselves (see _begin)
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cur.execute(f"PRAGMA synchronous={synchronous}")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn: Any) -> None:
        write = conn.get_execution_options().get(WRITE_OPTION, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")

    return engine


def migrations_dir() -> Path:
    """The Alembic script directory (``env.py``, ``versions/``), wherever roomrec is installed.

    Raises
    ------
    RuntimeError
        The migrations are not installed (an editable install older than them) or not files
        on disk (e.g. roomrec imported from a zip archive).
    """
    try:
        root = resources.files(MIGRATIONS_PACKAGE)
    except ModuleNotFoundError as exc:
        raise RuntimeError(
            f"the migrations ({MIGRATIONS_PACKAGE}) are not installed: reinstall roomrec "
            "(make install, or pip install -e . in the repository)"
        ) from exc
    if not isinstance(root, Path) or not (root / "env.py").is_file():
        raise RuntimeError(
            f"the migrations ({MIGRATIONS_PACKAGE}) are not a folder on disk: {root!r}; "
            "install roomrec from its wheel or the repository (pip install .)"
        )
    return root.resolve()


def alembic_config(engine: Engine) -> Config:
    """An Alembic configuration for ``engine``, independent of the working directory."""
    cfg = Config()
    cfg.set_main_option("script_location", str(migrations_dir()))
    cfg.set_main_option(
        "sqlalchemy.url", engine.url.render_as_string(hide_password=False).replace("%", "%%")
    )
    return cfg


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Run the migrations up to ``revision`` on ``engine``'s database."""
    cfg = alembic_config(engine)
    with engine.connect() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)
        conn.commit()


def downgrade(engine: Engine, revision: str = "base") -> None:
    """Undo the migrations down to ``revision``."""
    cfg = alembic_config(engine)
    with engine.connect() as conn:
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, revision)
        conn.commit()


def table_names(engine: Engine) -> list[str]:
    """The tables that exist in the database, sorted."""
    return sorted(inspect(engine).get_table_names())
