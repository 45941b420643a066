"""The recognition worker pool: CPU-heavy core calls run here, never on the event loop."""

from __future__ import annotations

import multiprocessing
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from typing import Any, Literal

import numpy as np

import roomrec_core
from roomrec_core import Decision, Match, RecognitionConfig, RoomModel, kernels, tracking
from roomrec_core.look_alikes import map_frames, overrule_same_place
from roomrec_core.same_place import LookAlike
from roomrec_core.stereo import Camera, StereoView


class Workers:
    """A thread or process pool running ``decide``, ``match`` and stereo extraction.

    Parameters
    ----------
    count : int
        Number of workers.
    kind : {"thread", "process"}
        Threads share memory (no copies); processes sidestep the GIL for Python-heavy
        parts of the core at the cost of pickling the models.
    """

    def __init__(self, *, count: int, kind: Literal["thread", "process"] = "thread") -> None:
        self._pool: Executor = (
            # spawn, not fork: the daemon is multi-threaded when the pool starts
            ProcessPoolExecutor(
                max_workers=count,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=kernels.warm_up,
            )
            if kind == "process"
            else ThreadPoolExecutor(max_workers=count, thread_name_prefix="roomrec-recognize")
        )
        # Load the compiled kernels now (seconds on a new machine), not on the first scan: one
        # call serves every thread; each process also loads them in its initializer.
        self._warm_ups: list[Future[None]] = [
            self._pool.submit(kernels.warm_up) for _ in range(count if kind == "process" else 1)
        ]

    @property
    def ready(self) -> bool:
        """Every kernel is compiled or loaded (the warm-up finished without an error)."""
        return all(f.done() and f.exception() is None for f in self._warm_ups)

    def wait_ready(self, timeout_s: float | None = None) -> bool:
        """Wait for the warm-up; :attr:`ready` afterwards."""
        wait(self._warm_ups, timeout=timeout_s)
        return self.ready

    def decide(
        self,
        models: Mapping[int, RoomModel],
        points_xy: np.ndarray,
        config: RecognitionConfig,
        look_alikes: Mapping[int, Sequence[LookAlike]] | None = None,
        edges: Sequence[tracking.EdgeTransform] = (),
    ) -> Decision:
        """``roomrec_core.decide`` among ``models`` with every knob of ``config`` and, in lost
        mode, the rooms' known look-alikes; the map's edge transforms ``edges`` overrule its
        same-place test (``roomrec_core.look_alikes.overrule_same_place``)."""
        alikes = None if not look_alikes else {r: tuple(a) for r, a in look_alikes.items()}
        decision = self._pool.submit(
            roomrec_core.decide, dict(models), points_xy, config=config, look_alikes=alikes
        ).result()
        if edges and decision.same_place:
            frames, map_of = map_frames(edges)
            decision = overrule_same_place(decision, points_xy, models, frames, map_of, config)
        return decision

    def track(self, *args: Any) -> tracking.TrackResult | None:
        """``roomrec_core.tracking.step(hypotheses, motion, points, models, edges,
        global_decision, serial, config)`` in the pool."""
        hyps, motion, points, models, edges, decision, serial, config = args
        return self._pool.submit(
            tracking.step,
            hyps,
            motion,
            points,
            models,
            edges,
            global_decision=decision,
            serial=serial,
            config=config,
        ).result()

    def match(self, model: RoomModel, points_xy: np.ndarray, *, radius_m: float) -> Match | None:
        """``roomrec_core.match`` of ``model`` to the data at match radius ``radius_m``."""
        return self._pool.submit(roomrec_core.match, model, points_xy, radius_m=radius_m).result()

    def extract_segments(
        self, views: list[StereoView], camera: Camera, *, max_edges: int | None = None
    ) -> np.ndarray:
        """Every fitted segment, unfiltered: the stored scan keeps them all so that a later,
        better filter can be re-run; the pipeline applies the memo's filter when projecting.
        ``ValueError`` for an image with more than ``max_edges`` edge pixels."""
        from roomrec_core import stereo

        unfiltered = stereo.StereoConfig(limits=None, max_edges=max_edges)
        return self._pool.submit(stereo.extract_segments, views, camera, config=unfiltered).result()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
