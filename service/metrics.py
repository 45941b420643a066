"""Prometheus metrics of one app, in the app's own registry (never the global one).

The app (``service.api.app``) also registers prometheus-fastapi-instrumentator's HTTP
metrics (``http_requests_total{handler, method, status}``, ``http_request_duration_seconds``,
sizes) into :attr:`Metrics.registry`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    GCCollector,
    Histogram,
    Info,
    PlatformCollector,
    ProcessCollector,
    generate_latest,
)

from service.build import BuildInfo, build_info

JOB_BUCKETS_S = (0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 10.0, 30.0, 60.0, 300.0, 900.0, 3600.0)


class Metrics:
    """The daemon's metrics: scans by outcome, recognition latency, rooms, jobs, the build,
    and the process (CPU, memory, open files, GC; Linux ``/proc``).

    Parameters
    ----------
    build : BuildInfo, optional
        Exposed as ``roomrec_build_info{version, python, git_sha} 1`` (this process's
        :func:`service.build.build_info` by default).
    count_rooms : callable, optional
        Returns the number of active rooms; called at each scrape (NaN while unset: the
        app sets it when its store is up).
    """

    def __init__(
        self, *, build: BuildInfo | None = None, count_rooms: Callable[[], int] | None = None
    ) -> None:
        build = build if build is not None else build_info()
        self.registry = CollectorRegistry(auto_describe=True)
        self.count_rooms = count_rooms
        self._scan_metrics()
        self.rooms = Gauge("roomrec_rooms", "Active (not merged) rooms.", registry=self.registry)
        self.rooms.set_function(
            lambda: math.nan if self.count_rooms is None else float(self.count_rooms())
        )
        self._job_metrics()
        Info("roomrec_build", "What the daemon was built from.", registry=self.registry).info(
            {"version": build.version, "python": build.python, "git_sha": build.git_sha}
        )
        ProcessCollector(registry=self.registry)
        PlatformCollector(registry=self.registry)
        GCCollector(registry=self.registry)

    def _scan_metrics(self) -> None:
        self.scans = Counter(
            "roomrec_scans",
            "Scans processed, by mode and outcome.",
            ["mode", "outcome"],
            registry=self.registry,
        )
        self.recognition_seconds = Histogram(
            "roomrec_recognition_seconds",
            "Time spent recognizing one scan against its candidate rooms.",
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0),
            registry=self.registry,
        )
        self.scan_seconds = Histogram(
            "roomrec_scan_seconds",
            "Time to handle one scan end to end (store, recognize, update).",
            buckets=(0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
            registry=self.registry,
        )
        self.update_conflicts = Counter(
            "roomrec_update_conflicts",
            "Optimistic model updates that found the room changed and were retried.",
            registry=self.registry,
        )

    def _job_metrics(self) -> None:
        self.job_runs = Counter(
            "roomrec_job_runs",
            "Background job runs, by job and status (ok, failed, refused: another run held "
            "the job).",
            ["job", "status"],
            registry=self.registry,
        )
        self.job_seconds = Histogram(
            "roomrec_job_duration_seconds",
            "Duration of the job runs that ran (ok or failed), by job and status.",
            ["job", "status"],
            buckets=JOB_BUCKETS_S,
            registry=self.registry,
        )
        self.job_last_success = Gauge(
            "roomrec_job_last_success_timestamp_seconds",
            "When a run of the job last ended ok in this daemon, Unix time (absent before "
            "the first).",
            ["job"],
            registry=self.registry,
        )

    def job_run(
        self, job: str, status: str, *, duration_s: float | None, ended_at_s: float
    ) -> None:
        """Count one run of ``job``; ``duration_s`` is None for a refused run (it did not
        run); an ``ok`` run sets the job's last success to ``ended_at_s``."""
        self.job_runs.labels(job=job, status=status).inc()
        if duration_s is not None:
            self.job_seconds.labels(job=job, status=status).observe(duration_s)
        if status == "ok":
            self.job_last_success.labels(job=job).set(ended_at_s)

    def render(self) -> bytes:
        """The metrics in the Prometheus text exposition format."""
        return generate_latest(self.registry)
