"""Background jobs: merging duplicate rooms, and time decay with low-weight pruning.

Each run takes the job's lease in the database first, so when several daemons share
one database a job runs in only one of them at a time. A run that fails is logged and
recorded; the next scheduled run tries again. The daemon never dies of a job.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import uuid
from collections.abc import Callable
from typing import Any

from starlette.concurrency import run_in_threadpool

from roomrec_core import duplicates, tracking
from roomrec_core import model as core_model
from service.metrics import Metrics
from service.settings import Settings
from service.store import ModelUpdate, Store, VersionConflict

log = logging.getLogger("roomrec.jobs")

MERGE = "merge-duplicates"
DECAY = "decay"


class JobFailed(RuntimeError):
    """A job run raised; the cause is chained."""


def default_holder() -> str:
    """A name for this daemon process, unique across machines sharing a database."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Jobs:
    """The daemon's jobs over one store.

    Parameters
    ----------
    store, settings, metrics
        What the jobs read, write and count.
    holder : str
        This daemon's name in the lease table.
    find_duplicates : callable, optional
        ``(models, *, threshold) -> [DuplicatePair]``; the core's
        ``roomrec_core.duplicates.find_duplicates`` by default.
    """

    def __init__(
        self,
        *,
        store: Store,
        settings: Settings,
        metrics: Metrics,
        holder: str | None = None,
        find_duplicates: Callable[..., list[Any]] | None = None,
    ) -> None:
        self.store = store
        self.find_duplicates = find_duplicates or duplicates.find_duplicates
        self.settings = settings
        self.metrics = metrics
        self.holder = holder or default_holder()
        self.config = settings.maintenance_config()

    # ---- on demand -------------------------------------------------------------------

    def merge_duplicates(self, *, trigger: str = "admin") -> dict[str, Any]:
        """Run the duplicate merge now: ``{ran, merged, compared}``."""
        return self._run(MERGE, trigger, self.find_and_merge, {"merged": 0, "compared": 0})

    def decay(self, *, trigger: str = "admin") -> dict[str, Any]:
        """Run decay and pruning now: ``{ran, rooms, pruned_points}``."""
        return self._run(DECAY, trigger, self.decay_and_prune, {"rooms": 0, "pruned_points": 0})

    # ---- on a schedule -----------------------------------------------------------------

    async def every(self, interval_s: float, run: Callable[..., dict[str, Any]]) -> None:
        """Run ``run(trigger="schedule")`` every ``interval_s`` seconds, forever."""
        while True:
            await asyncio.sleep(interval_s)
            try:
                await run_in_threadpool(run, trigger="schedule")
            except Exception:  # logged and recorded by _run; try again next time
                pass

    # ---- the jobs ----------------------------------------------------------------------

    def _run(
        self, name: str, trigger: str, body: Callable[[], dict[str, Any]], idle: dict[str, Any]
    ) -> dict[str, Any]:
        if not self.store.try_lease(name, self.holder, ttl_s=self.settings.job_lease_s):
            self.metrics.job_runs.labels(job=name, status="skipped").inc()
            log.info('{"event": "job", "job": "%s", "status": "skipped"}', name)
            return {"ran": False, **idle}
        started = self.store.clock()
        status, detail = "failed", {}
        try:
            detail = body()
            status = "ok"
            return {"ran": True, **detail}
        except Exception as exc:
            detail = {"error": f"{type(exc).__name__}: {exc}"}
            log.exception("job %s failed; it runs again at its next interval", name)
            raise JobFailed(f"job {name} failed: {type(exc).__name__}: {exc}") from exc
        finally:
            self.metrics.job_runs.labels(job=name, status=status).inc()
            try:
                self.store.record_job_run(
                    job=name,
                    holder=self.holder,
                    trigger=trigger,
                    status=status,
                    detail=detail,
                    started_at=started,
                )
                self.store.release_lease(name, self.holder)
            except Exception:
                log.exception("could not record the run of job %s", name)
            log.info(
                '{"event": "job", "job": "%s", "status": "%s", "trigger": "%s"}',
                name,
                status,
                trigger,
            )

    def find_and_merge(self) -> dict[str, Any]:
        """The merge job's work (no lease, not recorded): ``{merged, compared}``."""
        # 1. Every active model, and the pairs the core says are one place.
        states = self.store.active_models()
        n = len(states)
        pairs = self.find_duplicates(
            {rid: st.model for rid, st in states.items()},
            threshold=self.settings.duplicate_threshold,
        )
        # 2. Merge pair by pair; a room absorbed in this run takes no further part.
        gone: set[int] = set()
        merged = refused = 0
        for pair in pairs:
            if pair.survivor_id in gone or pair.absorbed_id in gone:
                continue
            if not tracking.merge_agrees_with_map(
                self.store.edge_transforms(),
                pair.survivor_id,
                pair.absorbed_id,
                pair.survivor_from_absorbed,
                self.settings.tracking_config(),
            ):
                refused += 1
                log.info(
                    '{"event": "merge_refused", "survivor": %d, "absorbed": %d, '
                    '"why": "the map relates the two rooms by another transform"}',
                    pair.survivor_id,
                    pair.absorbed_id,
                )
                continue
            survivor, absorbed = states[pair.survivor_id], states[pair.absorbed_id]
            model = core_model.merge_models(
                survivor.model, absorbed.model, pair.survivor_from_absorbed, config=self.config
            )
            try:
                self.store.apply_merge(
                    survivor=survivor,
                    absorbed=absorbed,
                    survivor_from_absorbed=pair.survivor_from_absorbed,
                    merged=model,
                )
            except VersionConflict:
                log.info(
                    "rooms %d/%d changed during the merge; next run",
                    pair.survivor_id,
                    pair.absorbed_id,
                )
                continue
            gone.add(pair.absorbed_id)
            merged += 1
            fresh = self.store.models_of([pair.survivor_id])
            if pair.survivor_id in fresh:
                states[pair.survivor_id] = fresh[pair.survivor_id]
            log.info(
                '{"event": "merge", "survivor": %d, "absorbed": %d}',
                pair.survivor_id,
                pair.absorbed_id,
            )
        return {"merged": merged, "compared": n * (n - 1) // 2, "refused_by_map": refused}

    def decay_and_prune(self) -> dict[str, Any]:
        """The decay job's work (no lease, not recorded): ``{rooms, pruned_points}``."""
        now_s = self.store.clock().timestamp()
        rooms = pruned = 0
        for rid, state in self.store.active_models().items():
            model = core_model.apply_decay(state.model, now_s=now_s, config=self.config)
            if len(model) == len(state.model):
                continue
            try:
                self.store.replace_model(ModelUpdate(rid, state.version, model))
            except VersionConflict:
                continue  # a scan updated it meanwhile; the next run decays it
            rooms += 1
            pruned += len(state.model) - len(model)
        return {"rooms": rooms, "pruned_points": pruned}
