"""The recognition worker pool: CPU-heavy core calls run here, never on the event loop.

The recognition kernels are compiled at start-up (seconds; over 30 s on a loaded machine with
an empty numba cache). With no cached version of them, the compile runs in a child process
that fills the disk cache, so that a stop during it kills the child instead of waiting for it;
the pool then only loads the cached kernels (a fraction of a second), and the daemon is ready
once they are loaded. A loaded cache (the usual start) needs no child.
"""

from __future__ import annotations

import logging
import multiprocessing
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from typing import Any, Literal

import numpy as np
from numba.core.dispatcher import Dispatcher

import roomrec_core
from roomrec_core import (
    Decision,
    Match,
    RecognitionConfig,
    RoomModel,
    index_kernels,
    kernels,
    tracking,
)
from roomrec_core.look_alikes import map_frames
from roomrec_core.same_place import LookAlike, RoomMap
from roomrec_core.stereo import Camera, StereoView

log = logging.getLogger("roomrec.workers")

# The child that compiles every kernel into the disk cache (NUMBA_CACHE_DIR, inherited).
COMPILE_CHILD = (sys.executable, "-c", "from roomrec_core import kernels; kernels.warm_up()")


def _kernels() -> list[Dispatcher]:
    """The public kernels of :mod:`roomrec_core.kernels` and :mod:`roomrec_core.index_kernels`
    (the private ones are helpers compiled into the kernels that call them)."""
    return [
        v
        for module in (kernels, index_kernels)
        for k, v in vars(module).items()
        if isinstance(v, Dispatcher) and not k.startswith("_")
    ]


def compiled_in_this_process() -> bool:
    """Every kernel has a compiled version in this process (an earlier warm-up here)."""
    found = _kernels()
    return bool(found) and all(d.signatures for d in found)


def cached_on_disk() -> bool:
    """Every kernel has a version in numba's disk cache for its current source: the pool then
    loads them in a fraction of a second, no compile child needed. Reads numba's cache index
    through its private API; False (a child compiles) whenever that fails."""
    try:
        found = _kernels()
        caches: list[Any] = [getattr(d, "_cache") for d in found]  # noqa: B009
        return bool(caches) and all(c._cache_file._load_index() for c in caches)
    except Exception:  # another numba version: take the safe path
        return False


def _decide_on_map(
    models: dict[int, RoomModel],
    points_xy: np.ndarray,
    config: RecognitionConfig,
    look_alikes: Mapping[int, Sequence[LookAlike]] | None,
    edges: tuple[tracking.EdgeTransform, ...],
) -> Decision:
    """``decide`` knowing the map the ``edges`` make: it says which fits of two rooms it
    relates are one place and which places look alike (so ``overrule_same_place``, for a
    decision made without the map, has nothing left to overrule)."""
    room_map = RoomMap(*map_frames(edges)) if edges else None
    return roomrec_core.decide(
        models, points_xy, config=config, look_alikes=look_alikes, room_map=room_map
    )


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
        # Load the compiled kernels now, not on the first scan: one load serves every thread;
        # each process loads them in its initializer.
        self._loads = count if kind == "process" else 1
        self._warm_ups: list[Future[None]] = []
        self._child: subprocess.Popen[bytes] | None = None
        self._stopping = False
        self._lock = threading.Lock()
        self._warmed = threading.Event()
        # A daemon thread: nothing joins it for long (see shutdown).
        self._warming = threading.Thread(target=self._warm_up, name="roomrec-warm-up", daemon=True)
        self._warming.start()

    def _warm_up(self) -> None:
        """Compile in a child (unless this process or the disk cache has the kernels already),
        then load the kernels into the pool; each step is skipped once :meth:`shutdown` began."""
        if not (compiled_in_this_process() or cached_on_disk()):
            self._compile_in_a_child()
        with self._lock:
            if self._stopping:
                return
            self._warm_ups = [self._pool.submit(kernels.warm_up) for _ in range(self._loads)]
        wait(self._warm_ups)
        for f in self._warm_ups:
            if not f.cancelled() and f.exception() is not None:
                log.error("the recognition kernels failed to load", exc_info=f.exception())
        self._warmed.set()

    def _compile_in_a_child(self) -> None:
        t0 = time.monotonic()
        with self._lock:
            if self._stopping:
                return
            try:
                self._child = subprocess.Popen(
                    COMPILE_CHILD,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
            except OSError as exc:
                log.warning("the kernel compile could not start a child (%s): in the pool", exc)
                return
            child = self._child
        _, err = child.communicate()
        if child.returncode == 0:
            log.info(
                "recognition kernels compiled or loaded by a child in %.1f s", time.monotonic() - t0
            )
        elif not self._stopping:  # a failure: the pool's load compiles them, or says why
            tail = err.decode(errors="replace").strip().splitlines()[-3:]
            log.warning("the kernel compile child exited with %s: %s", child.returncode, tail)

    @property
    def ready(self) -> bool:
        """Every kernel is compiled or loaded (the warm-up finished without an error)."""
        return self._warmed.is_set() and all(
            not f.cancelled() and f.exception() is None for f in self._warm_ups
        )

    def wait_ready(self, timeout_s: float | None = None) -> bool:
        """Wait for the warm-up; :attr:`ready` afterwards."""
        self._warmed.wait(timeout_s)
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
        mode, the rooms' known look-alikes and the map the edge transforms ``edges`` make
        (which fits are one place, which places look alike)."""
        return self._pool.submit(
            _decide_on_map, dict(models), points_xy, config, look_alikes or None, tuple(edges)
        ).result()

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
        """Stop: a compile still running in the child is abandoned (the child killed), the
        pool's calls running finish and those waiting are cancelled."""
        with self._lock:
            self._stopping = True
            child = self._child
        if child is not None and child.poll() is None:
            child.kill()
        self._warming.join(timeout=5.0)
        self._pool.shutdown(wait=True, cancel_futures=True)
