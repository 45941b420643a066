"""Readiness: what ``/readyz`` checks, and the start-up that makes the daemon ready.

The daemon is ready when the migrations are applied, every recognition kernel is compiled
or loaded, the scans left pending by a stop are processed, and the database takes a write.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Engine
from sqlalchemy import exc as sa
from starlette.concurrency import run_in_threadpool

from service import db
from service.recovery import Recovery
from service.store import Store
from service.workers import Workers

log = logging.getLogger("roomrec.health")

# The errors of a database that is down, unreachable or full: worth trying again.
UNAVAILABLE = (sa.OperationalError, sa.InterfaceError, sa.TimeoutError)


@dataclass(eq=False)
class Readiness:
    """The state of the start-up, and the checks of ``/readyz``."""

    store: Store
    workers: Workers
    holder: str
    migrated: bool = False
    recovered: bool = False

    def problems(self) -> dict[str, str]:
        """Each check that fails -> why (empty: ready). The write check runs only once the
        database is migrated."""
        out: dict[str, str] = {}
        if not self.migrated:
            out["migrations"] = "not applied yet: the database is unreachable"
        if not self.workers.ready:
            out["kernels"] = "the recognition kernels are still compiling or loading"
        if self.migrated and not self.recovered:
            out["recovery"] = "scans stored before the start are being processed"
        if self.migrated:
            try:
                self.store.check_write(self.holder)
            except sa.SQLAlchemyError as exc:
                orig = getattr(exc, "orig", None) or exc
                first = (str(orig).strip().splitlines() or [type(orig).__name__])[0]
                out["database"] = f"a write fails ({first[:200]})"
        return out


def try_migrate(engine: Engine) -> bool:
    """Apply the migrations; False (logged) when the database is unreachable."""
    try:
        db.upgrade(engine)
        return True
    except UNAVAILABLE as exc:
        log.warning("the database is unreachable, migrations not applied yet: %s", exc)
        return False


async def start_up(
    readiness: Readiness,
    engine: Engine,
    recovery: Recovery,
    *,
    retry_s: float,
    grace_s: float,
    jobs: list[Callable[[], Awaitable[Any]]],
) -> None:
    """Migrate (trying again every ``retry_s`` while the database is unreachable), process
    the scans left pending, then run ``jobs`` (the scheduled job loops) until cancelled.

    Scans received in the ``grace_s`` before the start may be in another daemon's hands
    (a shared database): they are processed once that time has passed.
    """
    while not readiness.migrated:
        await asyncio.sleep(retry_s)
        readiness.migrated = await run_in_threadpool(try_migrate, engine)
    started_at = readiness.store.clock()
    await _recover(recovery, started_at - timedelta(seconds=grace_s), retry_s)
    readiness.recovered = True
    loops = [job() for job in jobs]
    if grace_s > 0:
        loops.append(_second_pass(recovery, started_at, grace_s, retry_s))
    await asyncio.gather(*loops)


async def _second_pass(
    recovery: Recovery, started_at: datetime, grace_s: float, retry_s: float
) -> None:
    """After the grace, the scans received shortly before the start."""
    await asyncio.sleep(grace_s)
    await _recover(recovery, started_at, retry_s)


async def _recover(recovery: Recovery, received_before: datetime, retry_s: float) -> None:
    """One recovery pass, tried again while the database is unavailable."""
    while True:
        try:
            await run_in_threadpool(recovery.run, received_before=received_before)
            return
        except UNAVAILABLE as exc:
            log.warning("recovery waits for the database: %s", exc)
            await asyncio.sleep(retry_s)
