"""The words of the domain that every layer shares: scan modes, the hint, the access roles.

One spelling each, from the request to the database and back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Mode = Literal["localize", "query", "new_room", "extend_room"]
FeatureKind = Literal["points", "segments"]
HintKind = Literal["absent", "lost", "room"]
# What an API key may do: ``robot`` sends scans and reads the world model, ``viewer`` reads
# everything (the dashboard, the docs, the statistics), ``admin`` does everything.
Role = Literal["robot", "viewer", "admin"]
ROLES: tuple[Role, ...] = ("robot", "viewer", "admin")


@dataclass(frozen=True)
class Hint:
    """Where the robot says to search: its last room and the neighbours (``absent``), every
    room (``lost``, sent as ``hint: null``), or room ``room_id`` and its neighbours."""

    kind: HintKind = "absent"
    room_id: int | None = None

    def __post_init__(self) -> None:
        if (self.kind == "room") != (self.room_id is not None):
            raise ValueError(f"a {self.kind!r} hint takes no room id, a 'room' hint needs one")

    @classmethod
    def room(cls, room_id: int) -> Hint:
        return cls("room", room_id)

    @property
    def text(self) -> str:
        """The hint as stored and shown: ``"absent"``, ``"null"`` or the room id."""
        if self.kind == "room":
            return str(self.room_id)
        return "null" if self.kind == "lost" else "absent"

    @classmethod
    def from_text(cls, text: str) -> Hint:
        """The hint of its :attr:`text`."""
        if text == "absent":
            return cls("absent")
        if text == "null":
            return cls("lost")
        return cls.room(int(text))


ABSENT = Hint("absent")
LOST = Hint("lost")
