"""``create_app(settings)``: the daemon's FastAPI app. Nothing is built at import time."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute
from sqlalchemy.exc import SQLAlchemyError
from starlette.concurrency import run_in_threadpool

from service import db, health
from service.access import LOOPBACK_NAMES, Access, is_loopback
from service.api import errors, observe
from service.api.body_limit import BodySizeLimit
from service.api.deps import AppState
from service.api.guards import HostCheck, KeyToCookie, SecurityHeaders
from service.api.routes import ROUTERS
from service.api.schemas import StereoMeta
from service.build import build_info
from service.health import Readiness
from service.jobs import Jobs
from service.logs import redact_access_log
from service.metrics import Metrics
from service.pipeline import Pipeline
from service.recovery import Recovery
from service.settings import Settings
from service.store import Clock, Store, utc_now
from service.workers import Workers

log = logging.getLogger("roomrec")

# How long the shutdown waits for running jobs to stop, seconds (a container's stop timeout
# is 10 s; uvicorn's graceful shutdown, see ``roomrec serve``, takes its share before).
JOB_STOP_WAIT_S = 1.5

DESCRIPTION = (
    "World model for mobile robots: recognizes which known room a robot is in from a "
    "360-degree scan of vertical edges, returns its pose, maintains weighted room models "
    "and a topological map (after MIT AI Memo 1186). Units: metres, radians; frames: REP-103."
)


def operation_id(route: APIRoute) -> str:
    """Stable operation ids: ``<tag>-<function-name>``."""
    tag = route.tags[0] if route.tags else "default"
    return f"{tag}-{route.name.replace('_', '-')}"


def build_state(
    settings: Settings, *, clock: Clock = utc_now, metrics: Metrics | None = None
) -> AppState:
    """Build what the routes use over a new engine (nothing connects yet; the lifespan
    migrates); ``metrics``: the app's, which outlive one lifespan (new ones by default)."""
    engine = db.make_engine(
        settings.db_url,
        busy_timeout_ms=settings.sqlite_busy_timeout_ms,
        synchronous=settings.sqlite_synchronous,
    )
    store = Store(engine, clock=clock)
    build = build_info(settings.git_sha)
    metrics = metrics if metrics is not None else Metrics(build=build)
    metrics.count_rooms = store.count_active_rooms
    workers = Workers(count=settings.workers, kind=settings.worker_kind)
    pipeline = Pipeline(store=store, settings=settings, workers=workers, metrics=metrics)
    jobs = Jobs(store=store, settings=settings, metrics=metrics)
    token = settings.admin_token
    access = Access(
        store,
        admin_token=None if token is None else token.get_secret_value(),
        recheck_s=settings.key_recheck_s,
    )
    return AppState(
        settings=settings,
        build=build,
        engine=engine,
        store=store,
        workers=workers,
        metrics=metrics,
        pipeline=pipeline,
        jobs=jobs,
        recovery=Recovery(store=store, pipeline=pipeline),
        readiness=Readiness(store=store, workers=workers, holder=jobs.holder),
        access=access,
    )


def _start_up(state: AppState) -> asyncio.Task[None]:
    """The background start-up (see :func:`service.health.start_up`) and the job loops."""
    settings = state.settings
    loops: list[Callable[[], Awaitable[Any]]] = [
        functools.partial(state.jobs.every, interval_s, job)
        for interval_s, job in (
            (settings.merge_interval_s, state.jobs.merge_duplicates),
            (settings.decay_interval_s, state.jobs.decay),
        )
        if interval_s > 0
    ]
    return asyncio.create_task(
        health.start_up(
            state.readiness,
            state.engine,
            state.recovery,
            retry_s=settings.retry_after_s,
            grace_s=settings.recovery_grace_s,
            jobs=loops,
        )
    )


def create_app(settings: Settings | None = None, *, clock: Clock = utc_now) -> FastAPI:
    """The daemon's app for ``settings`` (from the environment when omitted).

    The database is opened and migrated when the app starts (its lifespan), and the
    scheduled jobs run while it is up. ``clock`` replaces the system clock (tests).
    """
    settings = settings if settings is not None else Settings()
    # The HTTP metrics' middleware is added now, before the app starts: the registry is the
    # app's from here on, through every lifespan.
    metrics = Metrics(build=build_info(settings.git_sha))

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state = build_state(settings, clock=clock, metrics=metrics)
        # The first try before serving: routes find the schema they expect, or answer 503
        # while the start-up tries again in the background.
        state.readiness.migrated = await run_in_threadpool(health.try_migrate, state.engine)
        await run_in_threadpool(observe.warm_up, app)
        app.state.roomrec = state
        task = _start_up(state)
        log.info("roomrec up on %s", state.engine.url.render_as_string(hide_password=True))
        await run_in_threadpool(_log_access_mode, state)
        try:
            yield
        finally:
            # Running jobs stop at their next step (each is one transaction); wait briefly.
            if not await asyncio.to_thread(state.jobs.shutdown, JOB_STOP_WAIT_S):
                log.warning("a job still runs after %.0f s; stopping anyway", JOB_STOP_WAIT_S)
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            app.state.roomrec = None
            state.workers.shutdown()
            state.engine.dispose()

    app = FastAPI(
        title="roomrec",
        version="1",
        description=DESCRIPTION,
        lifespan=lifespan,
        generate_unique_id_function=operation_id,
        # served by service.api.routes.docs, behind the viewer role
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
    )
    app.state.retry_after_s = settings.retry_after_s
    _add_guards(app, settings)
    observe.instrument(app, metrics.registry)  # outermost: every answer has its request id
    errors.install(app)
    for router in ROUTERS:
        app.include_router(router)
    _document(app)
    return app


def _add_guards(app: FastAPI, settings: Settings) -> None:
    """The middleware, innermost first: the body limit, ``?key=`` to a cookie, the Host
    check (on loopback), the security headers (on every answer; the request id and the HTTP
    metrics go round them, see :func:`service.api.observe.instrument`)."""
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(KeyToCookie, pages=("/dashboard", "/docs"))
    if is_loopback(settings.host):
        app.add_middleware(HostCheck, allowed=LOOPBACK_NAMES | settings.allowed_host_names())
    app.add_middleware(SecurityHeaders)
    redact_access_log()


def _log_access_mode(state: AppState) -> None:
    """Log whether the daemon is open or protected (once the database is reachable: whether
    it has a key is not known before)."""
    settings = state.settings
    if settings.admin_token is None and not state.readiness.migrated:
        log.info("access: open or protected (API keys) is known once the database is reachable")
        return
    try:
        protected = state.access.protected()
    except SQLAlchemyError:
        log.info("access: open or protected (API keys) is known once the database is reachable")
        return
    if protected:
        how = "an admin token" if settings.admin_token is not None else "API keys"
        log.info("access: protected (%s); requests need a credential", how)
    elif is_loopback(settings.host):
        log.info("access: open (no API key, no admin token), on loopback only")
    else:
        log.warning(
            "access: OPEN on %s: no API key and no admin token, anyone who can reach the port "
            "can change the world model (roomrec keys create makes a key)",
            settings.host,
        )


def _document(app: FastAPI) -> None:
    """Add to the OpenAPI document the stereo upload's ``meta`` part (read from the form,
    not a body model) in the components, so clients can validate it, and the
    ``X-Request-ID`` header of every answer."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        doc = build()
        schema = StereoMeta.model_json_schema(ref_template="#/components/schemas/{model}")
        components = doc.setdefault("components", {}).setdefault("schemas", {})
        components.update(schema.pop("$defs", {}))
        components["StereoMeta"] = schema
        observe.document_request_id(doc)
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]
