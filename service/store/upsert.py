"""One prebuilt INSERT ... ON CONFLICT UPDATE per dialect (the robot and edge writes)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import Connection, Executable, insert, update

from service.store import tables as t


class Upsert:
    """INSERT a row or, when one with the same ``keys`` exists, set its ``columns`` to the new
    row's and apply ``extra`` (expressions of the existing row). One prebuilt statement on
    SQLite and PostgreSQL (so concurrent first inserts cannot collide there); an update and
    an insert on other databases."""

    def __init__(
        self,
        dialect: str,
        table: type[t.Base],
        keys: list[str],
        columns: list[str],
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.table, self.keys, self.columns, self.extra = table, keys, columns, extra or {}
        self.stmt: Executable | None = None
        if dialect == "postgresql":
            from sqlalchemy.dialects.postgresql import insert as pg_insert

            pg = pg_insert(table)
            self.stmt = pg.on_conflict_do_update(
                index_elements=keys, set_={**{c: pg.excluded[c] for c in columns}, **self.extra}
            )
        elif dialect == "sqlite":
            from sqlalchemy.dialects.sqlite import insert as sqlite_insert

            lite = sqlite_insert(table)
            self.stmt = lite.on_conflict_do_update(
                index_elements=keys, set_={**{c: lite.excluded[c] for c in columns}, **self.extra}
            )

    def __call__(self, conn: Connection, values: dict[str, Any]) -> None:
        if self.stmt is not None:
            conn.execute(self.stmt, values)
            return
        cols = self.table.__table__.c
        res = conn.execute(
            update(self.table)
            .where(*(cols[k] == values[k] for k in self.keys))
            .values(**{c: values[c] for c in self.columns}, **self.extra)
        )
        if res.rowcount == 0:
            conn.execute(insert(self.table).values(**values))
