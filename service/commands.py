"""Sub-commands of ``roomrec`` that run the daemon: serve, export-openapi."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger("roomrec")


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service import logs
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
    logs.configure(level=settings.log_level, log_format=settings.log_format)
    if not _may_serve(settings, insecure=args.insecure):
        return 2
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        log_config=None,  # keep the root logging set up above (uvicorn's would replace it)
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
    )
    server = uvicorn.Server(config)
    server.handle_exit = _stop_jobs_first(app, server.handle_exit)  # type: ignore[method-assign]
    server.run()
    return 0


def _may_serve(settings: Any, *, insecure: bool) -> bool:
    """Protected mode: an open daemon (no key, no admin token) serves on loopback only,
    unless ``--insecure`` (then with a warning)."""
    from service.access import exposure_problem, is_loopback
    from service.keys import opened_store

    def has_keys() -> bool:
        with opened_store(settings.db_url) as store:
            found: bool = store.has_keys()
            return found

    problem = exposure_problem(settings, insecure=insecure, has_keys=has_keys)
    if problem is not None:
        print(f"roomrec serve: {problem}", file=sys.stderr)
        return False
    if insecure and not is_loopback(settings.host):
        log.warning("--insecure: serving on %s whatever the credentials", settings.host)
    return True


# Requests still running this long after SIGTERM are cancelled (then the lifespan waits at
# most ``service.api.app.JOB_STOP_WAIT_S`` for the jobs): the daemon is gone within 5 s.
GRACEFUL_SHUTDOWN_S = 2


def _stop_jobs_first(app: Any, handle_exit: Callable[[int, Any], None]) -> Callable[..., None]:
    """uvicorn's signal handler that first tells the running jobs to stop, so an admin
    request running a job answers within one step instead of holding the shutdown."""

    def handle(sig: int, frame: Any) -> None:
        state = getattr(app.state, "roomrec", None)
        if state is not None:
            state.jobs.guard.stop.set()
        handle_exit(sig, frame)

    return handle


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
    p.add_argument(
        "--insecure",
        action="store_true",
        help="serve on a non-loopback address even with no API key and no admin token "
        "(anyone who can reach the port may then change the world model)",
    )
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
