"""Robots: where each one was last recognized."""

from __future__ import annotations

from fastapi import APIRouter

from service.api import convert
from service.api import listings as ls
from service.api import schemas as s
from service.api.auth import READER
from service.api.deps import Cursor, Limit, StoreDep
from service.api.errors import ERRORS

router = APIRouter(prefix="/v1/robots", tags=["robots"], responses=ERRORS)


@router.get("", dependencies=[READER])
def list_robots(store: StoreDep, limit: Limit = 50, cursor: Cursor = None) -> ls.RobotPage:
    """Every robot that has sent a scan, by robot id, a page at a time."""
    page = store.list_robots(limit, cursor)
    return ls.RobotPage(
        data=[convert.robot(r) for r in page.items], count=page.count, next_cursor=page.next_cursor
    )


@router.get("/{robot_id}", dependencies=[READER])
def get_robot(robot_id: str, store: StoreDep) -> s.RobotOut:
    """The robot's current room and pose in it, and its last scan."""
    return convert.robot(store.get_robot(robot_id))
