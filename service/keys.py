"""``roomrec keys create|list|revoke``: the API keys in the database, through the store.

``create`` prints the new key alone on stdout (the only time it is shown: the database keeps
a salted hash); what it did goes to stderr, so ``KEY=$(roomrec keys create ...)`` works.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Any

from service.domain import ROLES


def database_url(args: argparse.Namespace) -> str:
    """The URL of ``--db-url``, ``--db PATH`` or else ``ROOMREC_DB_URL`` (its default)."""
    if getattr(args, "db_url", None):
        url: str = args.db_url
        return url
    if getattr(args, "db", None):
        return f"sqlite:///{Path(args.db).expanduser().resolve()}"
    from service.settings import Settings

    return Settings().db_url


@contextmanager
def opened_store(db_url: str) -> Iterator[Any]:
    """A :class:`~service.store.Store` on the migrated database at ``db_url``."""
    from service import db
    from service.store import Store

    engine = db.make_engine(db_url)
    try:
        db.upgrade(engine)
        yield Store(engine)
    finally:
        engine.dispose()


def _when(at: datetime | None) -> str:
    return "-" if at is None else at.strftime("%Y-%m-%dT%H:%M:%SZ")


def _create(args: argparse.Namespace) -> int:
    from service.store import Conflict, Invalid

    with opened_store(database_url(args)) as store:
        try:
            record, secret = store.create_key(args.name, args.role)
        except (Conflict, Invalid) as exc:
            print(f"roomrec keys create: {exc}", file=sys.stderr)
            return 1
    print(
        f"created key {record.name!r} (role {record.role}, prefix {record.prefix}); "
        "it is shown this once, keep it now:",
        file=sys.stderr,
    )
    print(secret)
    return 0


def _list(args: argparse.Namespace) -> int:
    with opened_store(database_url(args)) as store:
        records = store.list_keys()
    rows = [("name", "role", "prefix", "created", "last used", "revoked")]
    rows += [
        (r.name, r.role, r.prefix, _when(r.created_at), _when(r.last_used_at), _when(r.revoked_at))
        for r in records
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    return 0


def _revoke(args: argparse.Namespace) -> int:
    from service.store import NotFound

    with opened_store(database_url(args)) as store:
        try:
            record = store.revoke_key(args.name)
        except NotFound as exc:
            print(f"roomrec keys revoke: {exc}", file=sys.stderr)
            return 1
    print(f"revoked key {record.name!r} (prefix {record.prefix}) at {_when(record.revoked_at)}")
    return 0


def _database_options(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--db", default=None, help="SQLite database file (default: ROOMREC_DB_URL)")
    where.add_argument("--db-url", default=None, help="any SQLAlchemy URL, e.g. PostgreSQL")


def add_parser(sub: Any) -> None:
    """Mount ``roomrec keys`` on the command's sub-parsers."""
    keys: argparse.ArgumentParser = sub.add_parser(
        "keys",
        help="create, list and revoke API keys",
        description="API keys: robot (send scans, read the world model), viewer (read "
        "everything, the dashboard), admin (everything). The database keeps a salted hash.",
    )
    keys_sub = keys.add_subparsers(dest="keys_command", required=True)
    create = keys_sub.add_parser("create", help="create a key and print it (once)")
    _database_options(create)
    create.add_argument("--role", required=True, choices=ROLES)
    create.add_argument("--name", required=True, help="who or what uses it, unique")
    create.set_defaults(func=_create)
    listing = keys_sub.add_parser("list", help="list the keys (never the keys themselves)")
    _database_options(listing)
    listing.set_defaults(func=_list)
    revoke = keys_sub.add_parser("revoke", help="revoke a key: it answers 401 from then on")
    _database_options(revoke)
    revoke.add_argument("name", help="the key's name")
    revoke.set_defaults(func=_revoke)
