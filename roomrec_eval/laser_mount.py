"""Where the laser sits on the robot: its mounting from a bag's ``/tf_static``, in the plane.

A ROS robot publishes its fixed frames on ``/tf_static`` (``tf2_msgs/msg/TFMessage``): each
``geometry_msgs/msg/TransformStamped`` is ``parent_from_child`` (``header.frame_id`` the
parent, ``child_frame_id`` the child). The laser's frame is its ``LaserScan``'s
``header.frame_id``; the robot's base frame (REP-105: ``base_link`` or ``base_footprint``) is
the frame the odometry poses are of. :func:`mount_of` composes the chain of static transforms
between the two (up or down the tree) into ``base_from_laser`` and reduces it to the plane: a
laser mounted level, upright or upside down, at any height and heading. An upside-down laser
mirrors its scans, which no planar pose can say, so the mounting is a 2x2 linear map and an
offset (:class:`Mount`) rather than a :class:`~roomrec_core.geometry.Pose2`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from roomrec_core.geometry import FloatArray, Pose2

MAX_TILT_RAD = math.radians(5.0)  # a scan plane tilted more than this is refused


class FrameError(ValueError):
    """The static transforms cannot place the laser on the robot; the message says why."""


@dataclass(frozen=True)
class StaticTransform:
    """One ``geometry_msgs/msg/TransformStamped`` of ``/tf_static``: ``parent_from_child``.

    Attributes
    ----------
    parent, child : str
        Frame names (a leading ``/``, as ROS 1 writes them, is dropped).
    translation_m : tuple of 3 floats
        The child's origin in the parent frame, metres.
    rotation_xyzw : tuple of 4 floats
        The child's orientation in the parent frame, a quaternion ``x, y, z, w``.
    """

    parent: str
    child: str
    translation_m: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "parent", frame_name(self.parent))
        object.__setattr__(self, "child", frame_name(self.child))


def frame_name(frame_id: str) -> str:
    """A tf frame name as ROS 2 writes it (ROS 1's leading ``/`` dropped)."""
    return frame_id.lstrip("/")


@dataclass(frozen=True, eq=False)
class Mount:
    """``base_from_laser`` in the plane: a laser point ``p`` is ``linear @ p + offset_m`` on the
    robot (REP-103 frames, metres).

    Attributes
    ----------
    linear : ndarray, shape (2, 2)
        A rotation, or a reflection for an upside-down laser.
    offset_m : ndarray, shape (2,)
        The laser's origin in the base frame, metres.
    """

    linear: FloatArray
    offset_m: FloatArray

    @classmethod
    def identity(cls) -> Mount:
        """A laser at the base frame's origin, looking forward."""
        return cls(np.eye(2), np.zeros(2))

    @classmethod
    def from_pose(cls, base_from_laser: Pose2) -> Mount:
        """An upright laser at ``base_from_laser``."""
        return cls(base_from_laser.rotation(), np.array([base_from_laser.x, base_from_laser.y]))

    def apply(self, points_xy: ArrayLike) -> FloatArray:
        """Laser points of shape (N, 2) in the base frame."""
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        return pts @ self.linear.T + self.offset_m


def _edges(
    transforms: Sequence[StaticTransform],
) -> dict[str, list[tuple[str, Rotation, FloatArray]]]:
    """Each frame's neighbours with ``frame_from_neighbour`` (both directions of every edge)."""
    out: dict[str, list[tuple[str, Rotation, FloatArray]]] = {}
    for tf in transforms:
        rot = Rotation.from_quat(tf.rotation_xyzw)  # scalar-last, as ROS orders it
        t = np.asarray(tf.translation_m, dtype=np.float64)
        out.setdefault(tf.parent, []).append((tf.child, rot, t))
        inv = rot.inv()
        out.setdefault(tf.child, []).append((tf.parent, inv, -inv.apply(t)))
    return out


def chain(
    transforms: Sequence[StaticTransform], parent: str, child: str
) -> tuple[Rotation, FloatArray]:
    """``parent_from_child`` composed along the static transforms (up or down the tree).

    Raises
    ------
    FrameError
        When no chain of transforms joins the two frames; the message lists the frames.
    """
    parent, child = frame_name(parent), frame_name(child)
    edges = _edges(transforms)
    found: dict[str, tuple[Rotation, FloatArray]] = {parent: (Rotation.identity(), np.zeros(3))}
    todo = deque([parent])
    while todo:  # breadth first from the parent; found[f] is parent_from_f
        frame = todo.popleft()
        rot, t = found[frame]
        for nxt, r_step, t_step in edges.get(frame, []):
            if nxt not in found:
                found[nxt] = (rot * r_step, t + rot.apply(t_step))
                todo.append(nxt)
    if child not in found:
        frames = ", ".join(sorted(edges)) or "none"
        raise FrameError(
            f"no chain of /tf_static transforms joins {parent} to {child} (its frames: {frames})"
        )
    return found[child]


def mount_of(
    transforms: Sequence[StaticTransform],
    base_frame: str,
    laser_frame: str,
    *,
    max_tilt_rad: float = MAX_TILT_RAD,
) -> Mount:
    """The laser's mounting in the plane from the static transforms.

    Parameters
    ----------
    transforms : sequence of StaticTransform
        What ``/tf_static`` holds.
    base_frame, laser_frame : str
        The robot's base frame (the odometry's child frame) and the laser's (its scans'
        ``header.frame_id``).
    max_tilt_rad : float
        How far the laser's scan plane may tilt off the base's horizontal plane.

    Returns
    -------
    Mount
        ``base_from_laser`` restricted to the laser's scan plane (its height dropped).

    Raises
    ------
    FrameError
        When no chain joins the frames, or the scan plane is tilted more than ``max_tilt_rad``
        (its points would not lie on the floor plan).
    """
    rot, t = chain(transforms, base_frame, laser_frame)
    matrix = rot.as_matrix()
    tilt = math.acos(min(1.0, abs(float(matrix[2, 2]))))
    if tilt > max_tilt_rad:
        raise FrameError(
            f"the laser {laser_frame} is tilted {math.degrees(tilt):.1f} degrees off the plane "
            f"of {base_frame} (at most {math.degrees(max_tilt_rad):.0f}): a 2-D scan must be "
            "level, upright or upside down"
        )
    return Mount(matrix[:2, :2].copy(), t[:2].copy())
