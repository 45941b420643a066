"""Sub-commands of ``roomrec`` that run the daemon: serve, export-openapi."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.api.app import create_app
    from service.settings import Settings

    overrides: dict[str, Any] = {}
    if args.db_url:
        overrides["db_url"] = args.db_url
    elif args.db:
        overrides["db_url"] = f"sqlite:///{Path(args.db).expanduser().resolve()}"
    if args.host:
        overrides["host"] = args.host
    if args.port is not None:
        overrides["port"] = args.port
    settings = Settings(**overrides)
    logging.basicConfig(
        level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s %(message)s"
    )
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        log_config=None,  # keep the root logging set up above (uvicorn's would replace it)
    )
    return 0


def add_serve(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "serve",
        help="run the daemon",
        description="Run the roomrec daemon. Settings not given here come from ROOMREC_* "
        "environment variables (see the README's configuration table).",
    )
    p.add_argument(
        "--db",
        default=None,
        help="SQLite database file (default ./roomrec.db, or ROOMREC_DB_URL when set)",
    )
    p.add_argument("--db-url", default=None, help="any SQLAlchemy URL, e.g. PostgreSQL")
    p.add_argument("--host", default=None, help="listen address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="listen port (default 8080)")
    p.set_defaults(func=_serve)


def openapi_document() -> str:
    """The OpenAPI document of the app, deterministic (sorted keys, indent 2)."""
    from service.api.app import create_app
    from service.settings import Settings

    app = create_app(Settings(db_url="sqlite://", merge_interval_s=0, decay_interval_s=0))
    return json.dumps(app.openapi(), indent=2, sort_keys=True) + "\n"


def _export_openapi(args: argparse.Namespace) -> int:
    sys.stdout.write(openapi_document())
    return 0


def add_export_openapi(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("export-openapi", help="print the OpenAPI document")
    p.set_defaults(func=_export_openapi)
