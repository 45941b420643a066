"""The dashboard's health line, from the daemon's own metrics (``service.metrics``): scans
handled and their rate since the daemon started, percentiles of the time to handle a scan
(estimated from the histogram's buckets, as Prometheus' ``histogram_quantile`` does)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from prometheus_client import CollectorRegistry

QUANTILES = (0.5, 0.9, 0.99)


@dataclass(frozen=True)
class Health:
    """What the metrics say.

    Attributes
    ----------
    scans : int
        Scans handled by this daemon since it started.
    uptime_s : float
        Seconds since its metrics were set up (the daemon's start).
    latency_ms : tuple of (quantile, ms or None)
        Estimated percentiles of the end-to-end time of a scan (``roomrec_scan_seconds``);
        None before any scan.
    recognition_ms : tuple of (quantile, ms or None)
        The same of the recognition step alone (``roomrec_recognition_seconds``).
    """

    scans: int
    uptime_s: float
    latency_ms: tuple[tuple[float, float | None], ...]
    recognition_ms: tuple[tuple[float, float | None], ...]

    @property
    def scans_per_min(self) -> float:
        return 60.0 * self.scans / self.uptime_s if self.uptime_s > 0 else 0.0


def bucket_quantile(q: float, buckets: Sequence[tuple[float, float]]) -> float | None:
    """The ``q`` quantile of a histogram given as cumulative ``(upper bound, count)``
    buckets (the last one ``+Inf``), interpolated linearly within the bucket it falls in;
    None when the histogram is empty. A quantile in the ``+Inf`` bucket is the largest
    finite bound (as ``histogram_quantile``)."""
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q must be in [0, 1], got {q}")
    total = buckets[-1][1] if buckets else 0.0
    if total <= 0:
        return None
    rank = q * total
    lower_bound, lower_count = 0.0, 0.0
    for bound, count in buckets:
        if count >= rank:
            if math.isinf(bound):
                return lower_bound
            if count == lower_count:
                return bound
            return lower_bound + (bound - lower_bound) * (rank - lower_count) / (
                count - lower_count
            )
        lower_bound, lower_count = bound, count
    return lower_bound


def _histogram(registry: CollectorRegistry, name: str) -> tuple[list[tuple[float, float]], float]:
    """A histogram's cumulative buckets and its creation time (seconds since the epoch)."""
    buckets: list[tuple[float, float]] = []
    created = math.nan
    for family in registry.collect():
        if family.name != name:
            continue
        for sample in family.samples:
            if sample.name == f"{name}_bucket":
                buckets.append((float(sample.labels["le"]), sample.value))
            elif sample.name == f"{name}_created":
                created = sample.value
    buckets.sort()
    return buckets, created


def health(registry: CollectorRegistry, *, now_s: float | None = None) -> Health:
    """Read the health from a daemon's metrics registry."""
    scan_buckets, created = _histogram(registry, "roomrec_scan_seconds")
    recognition_buckets, _ = _histogram(registry, "roomrec_recognition_seconds")
    now = time.time() if now_s is None else now_s
    uptime = max(0.0, now - created) if math.isfinite(created) else 0.0

    def ms(buckets: list[tuple[float, float]]) -> tuple[tuple[float, float | None], ...]:
        out = []
        for q in QUANTILES:
            v = bucket_quantile(q, buckets)
            out.append((q, None if v is None else 1000.0 * v))
        return tuple(out)

    return Health(
        scans=int(scan_buckets[-1][1]) if scan_buckets else 0,
        uptime_s=uptime,
        latency_ms=ms(scan_buckets),
        recognition_ms=ms(recognition_buckets),
    )
