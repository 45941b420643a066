"""Room locks and optimistic retries: how concurrent writers of one room take turns."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from service.store import VersionConflict

T = TypeVar("T")


class RoomLocks:
    """One re-entrant lock per room, for the writers of this process.

    A thread holds at most one room's lock: asked for another room while it holds one, it
    goes on without (the version-checked write still guards that room), so two threads
    can never wait for each other's room.
    """

    def __init__(self) -> None:
        self._guard = threading.Lock()
        self._locks: dict[int, threading.RLock] = {}
        self._held = threading.local()

    @contextmanager
    def hold(self, room_id: int | None) -> Iterator[None]:
        """Hold room ``room_id``'s lock (nothing when ``None`` or another room's is held)."""
        held: int | None = getattr(self._held, "room_id", None)
        if room_id is None or (held is not None and held != room_id):
            yield
            return
        with self._guard:
            lock = self._locks.setdefault(room_id, threading.RLock())
        with lock:
            self._held.room_id = room_id
            try:
                yield
            finally:
                self._held.room_id = held


def retried(attempt: Callable[[int], T | None], *, times: int, gave_up: str) -> tuple[T, int]:
    """Run ``attempt(1)``, ``attempt(2)``, ... until one returns a result.

    An attempt returns ``None`` when another writer changed the room first (recognition
    must run again on the fresh model). Returns the result and the attempts it took;
    raises ``VersionConflict(gave_up)`` after ``times`` attempts without one.
    """
    for n in range(1, times + 1):
        result = attempt(n)
        if result is not None:
            return result, n
    raise VersionConflict(gave_up)
