"""Background jobs: merging duplicate rooms (then recording each room's look-alikes), and
time decay with low-weight pruning.

The merge job merges the duplicate finder's pairs, then the pairs stored scans' recognitions
found to be one place (``Decision.same_place``, kept in ``merge_candidates``). After
merging it replaces every room's look-alikes (``roomrec_core.look_alikes.find_look_alikes``,
with the map's frames from its edge transforms): lost-mode recognition reads them
(``Store.known_look_alikes``, read again only when the table changed).

One run of a job at a time across every daemon on the database and within one daemon
(:class:`service.job_guard.JobGuard`); a run asked for while another runs is refused
(``JobBusy``, answered 409). Every run is recorded in ``job_runs``: ``ok``, ``failed`` or
``refused``. A job stops at its next step (between two merges, between two rooms) when the
daemon shuts down; each step is one transaction, so a stop leaves no partial state. A run
that fails is logged and recorded; the next scheduled run tries again. The daemon never dies
of a job.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
import uuid
from collections.abc import Callable
from datetime import datetime
from typing import Any

from starlette.concurrency import run_in_threadpool

from roomrec_core import duplicates, look_alikes, tracking
from roomrec_core import model as core_model
from roomrec_core.same_place import same_place_at
from service.job_guard import JobGuard, LeaseLost, Run
from service.metrics import Metrics
from service.settings import Settings
from service.store import JobBusy, ModelUpdate, Store, VersionConflict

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
        self.guard = JobGuard(store=store, holder=self.holder, ttl_s=settings.job_lease_s)

    # ---- on demand -------------------------------------------------------------------

    def merge_duplicates(self, *, trigger: str = "admin") -> dict[str, Any]:
        """Run the duplicate merge now: ``{ran, merged, compared, refused_by_map}``;
        ``JobBusy`` when it runs already."""
        return self._run(MERGE, trigger, self.find_and_merge)

    def decay(self, *, trigger: str = "admin") -> dict[str, Any]:
        """Run decay and pruning now: ``{ran, rooms, pruned_points}``; ``JobBusy`` when it
        runs already."""
        return self._run(DECAY, trigger, self.decay_and_prune)

    def shutdown(self, timeout_s: float) -> bool:
        """Tell running jobs to stop at their next step and wait for them, at most
        ``timeout_s``; True when none runs any more."""
        self.guard.stop.set()
        return self.guard.wait_idle(timeout_s)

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

    def _run(self, name: str, trigger: str, body: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        try:
            with self.guard.hold(name) as run:
                # The record is written while the run still holds the job: runs' intervals
                # in job_runs never overlap.
                return self._hold_and_run(name, trigger, body, run)
        except JobBusy as exc:
            self._record(name, trigger, "refused", {"running": exc.holder}, self.store.clock())
            raise

    def _hold_and_run(
        self, name: str, trigger: str, body: Callable[[], dict[str, Any]], run: Run
    ) -> dict[str, Any]:
        started, t0 = self.store.clock(), time.perf_counter()
        status, detail = "failed", {}
        try:
            detail = body()
            if run.lost.is_set():
                raise LeaseLost("the job's lease could not be renewed (database unreachable?)")
            status = "ok"
            return {"ran": True, **detail}
        except Exception as exc:
            detail = {"error": f"{type(exc).__name__}: {exc}"}
            log.exception("job %s failed; it runs again at its next interval", name)
            raise JobFailed(f"job {name} failed: {type(exc).__name__}: {exc}") from exc
        finally:
            if self.guard.stop.is_set():
                detail = {**detail, "stopped": True}
            self._record(name, trigger, status, detail, started, time.perf_counter() - t0)

    def _record(
        self,
        name: str,
        trigger: str,
        status: str,
        detail: dict[str, Any],
        started: datetime,
        duration_s: float | None = None,
    ) -> None:
        """Record one run (``duration_s`` None: refused, it did not run): in ``job_runs``,
        the metrics and the log."""
        self.metrics.job_run(
            name, status, duration_s=duration_s, ended_at_s=self.store.clock().timestamp()
        )
        try:
            self.store.record_job_run(
                job=name,
                holder=self.holder,
                trigger=trigger,
                status=status,
                detail=detail,
                started_at=started,
            )
        except Exception:
            log.exception("could not record the run of job %s", name)
        fields: dict[str, Any] = {"event": "job", "job": name, "status": status, "trigger": trigger}
        if duration_s is not None:
            fields["duration_s"] = round(duration_s, 3)
        log.info("job %s: %s", name, status, extra={**fields, "detail": detail})

    def _stopping(self, job: str) -> bool:
        """Between two steps: True when the job must stop (after the test pause, if set)."""
        if self.settings.job_step_pause_s > 0:
            self.guard.stop.wait(self.settings.job_step_pause_s)
        return self.guard.should_stop(job)

    def find_and_merge(self) -> dict[str, Any]:
        """The merge job's work (no lease, not recorded): ``{merged, compared,
        refused_by_map, handed, look_alikes, look_alike_ms_per_room}``; it stops between two
        pairs when :meth:`_stopping` says so."""
        if self._stopping(MERGE):
            return {"merged": 0, "compared": 0, "refused_by_map": 0}
        counts = {"merged": 0, "refused_by_map": 0, "conflict": 0}
        # 1. The pairs the core's duplicate finder says are one place, then 2. those
        # recognitions handed on (``Decision.same_place``) that are still one place on the
        # models after the first merges.
        states = self.store.active_models()
        n = len(states)
        pairs = self.find_duplicates(
            {rid: st.model for rid, st in states.items()},
            threshold=self.settings.duplicate_threshold,
        )
        self._merge_all(pairs, states, counts)
        if counts["merged"]:
            states = self.store.active_models()
        handed = self._handed_pairs(states)
        self._merge_all(handed, states, counts)
        # 3. What each room looks like that is not the same place, for lost-mode recognition.
        alikes = {} if self._stopping(MERGE) else self._record_look_alikes()
        return {
            "merged": counts["merged"],
            "compared": n * (n - 1) // 2,
            "refused_by_map": counts["refused_by_map"],
            "handed": len(handed),
            **alikes,
        }

    def _merge_all(self, pairs: list[Any], states: dict[int, Any], counts: dict[str, int]) -> None:
        """Merge pair by pair (one transaction each), counting the outcomes; a room absorbed
        here takes no further part."""
        gone: set[int] = set()
        for pair in pairs:
            if pair.survivor_id in gone or pair.absorbed_id in gone:
                continue
            if self._stopping(MERGE):
                break
            outcome = self._merge_pair(pair, states)
            counts[outcome] += 1
            if outcome == "merged":
                gone.add(pair.absorbed_id)

    def _handed_pairs(self, states: dict[int, Any]) -> list[duplicates.DuplicatePair]:
        """The pairs recognitions found to be one place, still one place by the duplicate
        test on the current models (at the transform it refines), as the merge job's pairs
        (the heavier model survives, as in the duplicate finder)."""
        out = []
        for p in self.store.take_merge_candidates():
            if p.room_id not in states or p.other_id not in states:
                continue
            a, b = states[p.room_id].model, states[p.other_id].model
            tf = same_place_at(a, b, p.room_from_other, threshold=self.settings.duplicate_threshold)
            if tf is None:
                continue
            out.append(duplicates.DuplicatePair.oriented(p.room_id, a, p.other_id, b, tf))
        return out

    def _record_look_alikes(self) -> dict[str, Any]:
        """Find every active room's look-alikes (the map's frames from its edge transforms
        say which fits are the same place) and replace the stored ones: ``{look_alikes,
        look_alike_ms_per_room}``."""
        t0 = time.perf_counter()
        models = {rid: st.model for rid, st in self.store.active_models().items()}
        frames, map_of = look_alikes.map_frames(self.store.edge_transforms())
        found = look_alikes.find_look_alikes(
            models,
            building_from_room=frames,
            map_of=map_of,
            threshold=self.settings.duplicate_threshold,
            radius_m=self.settings.match_radius_m,
        )
        written = self.store.replace_look_alikes(found)
        per_room_ms = (time.perf_counter() - t0) * 1000.0 / max(len(models), 1)
        return {"look_alikes": written, "look_alike_ms_per_room": round(per_room_ms, 1)}

    def _merge_pair(self, pair: Any, states: dict[int, Any]) -> str:
        """Merge one duplicate pair: ``"merged"``, ``"refused_by_map"`` or ``"conflict"``."""
        sid, aid, tf = pair.survivor_id, pair.absorbed_id, pair.survivor_from_absorbed
        if not tracking.merge_agrees_with_map(
            self.store.edge_transforms(), sid, aid, tf, self.settings.tracking_config()
        ):
            log.info(
                "merge of rooms %d and %d refused: the map relates them by another transform",
                sid,
                aid,
                extra={"event": "merge_refused", "survivor": sid, "absorbed": aid},
            )
            return "refused_by_map"
        survivor, absorbed = states[sid], states[aid]
        model = core_model.merge_models(survivor.model, absorbed.model, tf, config=self.config)
        try:
            self.store.apply_merge(
                survivor=survivor, absorbed=absorbed, survivor_from_absorbed=tf, merged=model
            )
        except VersionConflict:
            log.info("rooms %d/%d changed during the merge; next run", sid, aid)
            return "conflict"
        fresh = self.store.models_of([sid])
        if sid in fresh:
            states[sid] = fresh[sid]
        log.info(
            "room %d merged into room %d",
            aid,
            sid,
            extra={"event": "merge", "survivor": sid, "absorbed": aid},
        )
        return "merged"

    def decay_and_prune(self) -> dict[str, Any]:
        """The decay job's work (no lease, not recorded): ``{rooms, pruned_points}``; it
        stops between two rooms when :meth:`_stopping` says so."""
        now_s = self.store.clock().timestamp()
        rooms = pruned = 0
        for rid, state in self.store.active_models().items():
            if self._stopping(DECAY):
                break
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
