"""Prometheus metrics of one app, in the app's own registry (never the global one)."""

from __future__ import annotations

from collections.abc import Callable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest


class Metrics:
    """The daemon's metrics: scans by outcome, recognition latency, rooms, job runs.

    Parameters
    ----------
    count_rooms : callable
        Returns the number of active rooms; called at each scrape.
    """

    def __init__(self, *, count_rooms: Callable[[], int]) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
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
        self.rooms = Gauge("roomrec_rooms", "Active (not merged) rooms.", registry=self.registry)
        self.rooms.set_function(lambda: float(count_rooms()))
        self.job_runs = Counter(
            "roomrec_job_runs",
            "Background job runs, by job and status.",
            ["job", "status"],
            registry=self.registry,
        )

    def render(self) -> bytes:
        """The metrics in the Prometheus text exposition format."""
        return generate_latest(self.registry)
