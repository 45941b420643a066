"""Decoded room models kept by version, so an unchanged model is neither read nor decoded
again."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence

from roomrec_core import RoomModel
from service.store.records import ModelKey

# Models kept decoded by the store: the hinted search reads a handful of rooms per scan;
# lost mode over more rooms than this reads the rest from the database, as without a cache.
MODEL_CACHE_ROOMS = 256


class ModelCache:
    """Decoded room models by :class:`ModelKey`, least recently used dropped first.

    A key names one immutable stored state (a write raises the version), so a hit is the
    model the database holds at that version; models are read-only arrays. Thread-safe.
    """

    def __init__(self, size: int = MODEL_CACHE_ROOMS) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._models: OrderedDict[ModelKey, RoomModel] = OrderedDict()

    def get(self, key: ModelKey) -> RoomModel | None:
        with self._lock:
            model = self._models.get(key)
            if model is not None:
                self._models.move_to_end(key)
            return model

    def put(self, key: ModelKey, model: RoomModel) -> None:
        with self._lock:
            self._models[key] = model
            self._models.move_to_end(key)
            while len(self._models) > self.size:
                self._models.popitem(last=False)

    def drop(self, room_ids: Sequence[int]) -> None:
        """Forget every state of these rooms (deleted rooms)."""
        gone = set(room_ids)
        with self._lock:
            for key in [k for k in self._models if k.room_id in gone]:
                del self._models[key]
