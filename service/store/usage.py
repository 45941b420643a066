"""How much room the database takes (the dashboard's health)."""

from __future__ import annotations

from sqlalchemy import text

from service.store.base import StoreBase


class UsageStore(StoreBase):
    """The database's size."""

    def database_size_bytes(self) -> int:
        """Bytes the database takes: SQLite's pages (the main file; the write-ahead log
        apart), PostgreSQL's ``pg_database_size`` of the current database."""
        with self._reading_core() as conn:
            if conn.dialect.name == "sqlite":
                pages = conn.execute(text("PRAGMA page_count")).scalar_one()
                size = conn.execute(text("PRAGMA page_size")).scalar_one()
                return int(pages) * int(size)
            if conn.dialect.name == "postgresql":
                query = text("SELECT pg_database_size(current_database())")
                return int(conn.execute(query).scalar_one())
        raise NotImplementedError(f"no size for a {conn.dialect.name} database")
