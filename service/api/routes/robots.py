"""Robots: where each one was last recognized."""

from __future__ import annotations

from fastapi import APIRouter

from service.api import convert
from service.api import schemas as s
from service.api.auth import READER
from service.api.deps import StoreDep
from service.api.errors import ERRORS

router = APIRouter(prefix="/v1/robots", tags=["robots"], responses=ERRORS)


@router.get("/{robot_id}", dependencies=[READER])
def get_robot(robot_id: str, store: StoreDep) -> s.RobotOut:
    """The robot's current room and pose in it, and its last scan."""
    r = store.get_robot(robot_id)
    return s.RobotOut(
        robot_id=r.robot_id,
        room_id=r.room_id,
        pose=convert.pose(r.pose),
        last_scan_id=r.last_scan_id,
        updated_at=r.updated_at,
        hypotheses=[convert.hypothesis(h) for h in r.hypotheses],
    )
