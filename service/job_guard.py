"""One run of a job at a time, and a stop on shutdown.

A run holds, in this order, the job's process-local lock (two threads of one daemon never
run it together) and its lease in the database (:meth:`service.store.Store.take_job`: one
daemon at a time), renewed by a background thread while the job runs. The daemon's stop
flag, set when it shuts down, and a lost lease both tell the job to stop at its next step.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from service.store import JobBusy, JobHold, Store

log = logging.getLogger("roomrec.jobs")

# The longest pause between two renewals of a lease, seconds.
MAX_RENEW_S = 5.0


class LeaseLost(RuntimeError):
    """The run could not renew its lease (the database was unreachable): it stopped."""


@dataclass(frozen=True)
class Run:
    """One run holding its job: its holder name, and whether it lost its lease."""

    holder: str
    lost: threading.Event


class JobGuard:
    """The locks and leases of one daemon's jobs.

    Parameters
    ----------
    store : Store
        Where the leases are.
    holder : str
        This daemon's name; each run holds the lease as ``holder/<run>``.
    ttl_s : float
        A lease's life past its last renewal (how long a killed daemon blocks a job).
    """

    def __init__(self, *, store: Store, holder: str, ttl_s: float) -> None:
        self.store, self.holder, self.ttl_s = store, holder, ttl_s
        self.stop = threading.Event()
        self._guard = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}
        self._running: dict[str, str] = {}
        self._lost: dict[str, threading.Event] = {}

    def should_stop(self, job: str) -> bool:
        """True when the daemon stops or ``job``'s run lost its lease."""
        lost = self._lost.get(job)
        return self.stop.is_set() or (lost is not None and lost.is_set())

    @contextmanager
    def hold(self, job: str) -> Iterator[Run]:
        """Hold ``job`` for one run; ``JobBusy`` when it runs already, here or in another
        daemon."""
        lock = self._lock(job)
        if not lock.acquire(blocking=False):
            raise JobBusy(job, self._running.get(job))
        try:
            run_holder = f"{self.holder}/{uuid.uuid4().hex[:8]}"
            lease = self.store.take_job(job, run_holder, ttl_s=self.ttl_s)
            self._running[job], lost, done = run_holder, threading.Event(), threading.Event()
            self._lost[job] = lost
            renewer = threading.Thread(
                target=self._renew, args=(job, lease, done, lost), name=f"lease-{job}", daemon=True
            )
            renewer.start()
            try:
                yield Run(run_holder, lost)
            finally:
                done.set()
                renewer.join()
                self._running.pop(job, None)
                try:
                    lease.release()
                except Exception:  # it expires on its own (SQLite) or with the connection
                    log.exception("could not release the lease of job %s", job)
        finally:
            lock.release()

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until no job runs in this daemon, at most ``timeout_s``; True when none does."""
        deadline = time.monotonic() + timeout_s
        with self._guard:
            locks = list(self._locks.values())
        for lock in locks:
            if not lock.acquire(timeout=max(0.0, deadline - time.monotonic())):
                return False
            lock.release()
        return True

    def _lock(self, job: str) -> threading.Lock:
        with self._guard:
            return self._locks.setdefault(job, threading.Lock())

    def _renew(
        self, job: str, lease: JobHold, done: threading.Event, lost: threading.Event
    ) -> None:
        interval_s = min(MAX_RENEW_S, self.ttl_s / 3)
        while not done.wait(interval_s):
            if not lease.renew():
                log.warning(
                    "job %s lost its lease: it stops at its next step",
                    job,
                    extra={"event": "job_lease_lost", "job": job},
                )
                lost.set()
                return
