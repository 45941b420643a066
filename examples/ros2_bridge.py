"""A ROS 2 node that sends a robot's laser to roomrec and publishes where it is.

UNTESTED HERE: no ROS 2 runtime can be installed on the machines this project is built on, so
this node has never run. Its pure-Python parts are tested: the station cut
(``roomrec_core.stations``, ``tests/core/test_stations.py``), the message conversions
(``roomrec_eval.bag_reader``, ``tests/eval/test_bag.py``) and the client (``tests/client``).

It subscribes to a ``sensor_msgs/msg/LaserScan`` and a ``nav_msgs/msg/Odometry`` topic, puts
the scans into the robot's ``base_frame`` through ``/tf_static`` (as ``roomrec import bag``
does; scans the static transforms cannot place yet are dropped, with a warning), keeps
the scans of the last few metres with their odometry poses, and every ``spacing_m`` of travel
cuts one station view (the same cut as ``roomrec import bag``), sends it with the odometry
since the previous view, and publishes a recognized pose as
``geometry_msgs/msg/PoseWithCovarianceStamped`` in the frame ``room_<id>``::

    python examples/ros2_bridge.py --ros-args -p url:=http://127.0.0.1:8080 -p robot_id:=r1
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from roomrec_client import ApiError, Client
from roomrec_core.geometry import Pose2
from roomrec_core.stations import LaserScan2D, interpolate_poses, station_views, travelled_m
from roomrec_eval.bag import in_base_frame
from roomrec_eval.bag_reader import pose_of, scan_of, static_transforms_of
from roomrec_eval.laser_mount import FrameError, Mount, StaticTransform, frame_name, mount_of

try:  # rclpy and the message packages come with a ROS 2 installation, not with pip
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import LaserScan
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - no ROS 2 here
    rclpy = None
    Node = object


def _t(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def laser_on_robot(transforms: list[StaticTransform], base_frame: str, laser_frame: str) -> Mount:
    """``base_from_laser`` of scans in ``laser_frame``: none to apply when the scans are in the
    base frame already, else composed from ``/tf_static`` (:func:`mount_of`; raises
    :class:`FrameError` while the static transforms cannot place the laser)."""
    if frame_name(laser_frame) in ("", frame_name(base_frame)):
        return Mount.identity()
    return mount_of(transforms, base_frame, laser_frame)


class RoomrecBridge(Node):
    """Laser and odometry in, station views to roomrec, recognized poses out."""

    def __init__(self) -> None:
        super().__init__("roomrec_bridge")
        url = self.declare_parameter("url", "http://127.0.0.1:8080").value
        key = self.declare_parameter("api_key", "").value or None
        self.robot_id = self.declare_parameter("robot_id", "r1").value
        self.spacing_m = float(self.declare_parameter("spacing_m", 2.0).value)
        self.window_m = float(self.declare_parameter("window_m", 3.0).value)
        self.base_frame = str(self.declare_parameter("base_frame", "base_link").value)
        self.static: list[StaticTransform] = []
        self.mounts: dict[str, Mount] = {}
        self.client = Client(url, api_key=key)
        self.scans: list[LaserScan2D] = []
        self.odom_t: list[float] = []
        self.odom: list[Pose2] = []
        self.last_station: Pose2 | None = None
        self.pub = self.create_publisher(PoseWithCovarianceStamped, "roomrec/pose", 10)
        self.create_subscription(Odometry, "odom", self.on_odom, 50)
        self.create_subscription(LaserScan, "scan", self.on_scan, 10)
        latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(TFMessage, "/tf_static", self.on_tf_static, latched)

    def on_tf_static(self, msg: Any) -> None:
        self.static.extend(static_transforms_of(msg))
        self.mounts.clear()  # placed again with what is known now

    def mount(self, laser_frame: str) -> Mount | None:
        if laser_frame not in self.mounts:
            try:
                self.mounts[laser_frame] = laser_on_robot(self.static, self.base_frame, laser_frame)
            except FrameError as exc:
                self.get_logger().warning(f"scan dropped: {exc}", throttle_duration_sec=10.0)
                return None
        return self.mounts[laser_frame]

    def on_odom(self, msg: Any) -> None:
        self.odom_t.append(_t(msg.header.stamp))
        self.odom.append(pose_of(msg))

    def on_scan(self, msg: Any) -> None:
        mount = self.mount(msg.header.frame_id)
        if mount is None:
            return
        self.scans.append(in_base_frame(scan_of(msg, _t(msg.header.stamp)), mount))
        if len(self.odom) < 2 or self.scans[-1].t_s > self.odom_t[-1]:
            return  # wait for odometry past this scan
        scans = [s for s in self.scans if s.t_s >= self.odom_t[0]]
        poses = interpolate_poses([s.t_s for s in scans], self.odom_t, self.odom)
        arc = travelled_m(poses)
        # a station window_m of travel ago: its view has the scans before and after it
        due = np.flatnonzero(arc <= arc[-1] - self.window_m)
        if len(due) == 0:
            return
        i = int(due[-1])
        if self.last_station is not None:
            step = self.last_station.inverse() @ poses[i]
            if math.hypot(step.x, step.y) < self.spacing_m:
                return
        near = np.flatnonzero(np.abs(arc - arc[i]) <= self.window_m)
        # the cut of roomrec import bag over the scans around i, its second station at i
        offset = float(arc[i] - arc[near[0]])
        views = station_views(
            [scans[j] for j in near],
            [poses[j] for j in near],
            spacing_m=offset if offset > 0 else 1e9,
            window_m=self.window_m,
        )
        view = views[1] if offset > 0 and len(views) > 1 else views[0]
        self.send(view.points_xy, view.world_from_scan)
        self.scans = scans[int(near[0]) :]

    def send(self, points: np.ndarray, here: Pose2) -> None:
        odometry = None if self.last_station is None else self.last_station.inverse() @ here
        self.last_station = here
        try:
            ans = self.client.send_scan(self.robot_id, points=points, odometry=odometry)
        except ApiError as exc:
            self.get_logger().warning(f"roomrec refused the view: {exc}")
            return
        if ans.outcome == "recognized" and ans.pose is not None:
            out = PoseWithCovarianceStamped()
            out.header.stamp = self.get_clock().now().to_msg()
            out.header.frame_id = f"room_{ans.room_id}"
            out.pose.pose.position.x, out.pose.pose.position.y = ans.pose.x, ans.pose.y
            out.pose.pose.orientation.z = math.sin(ans.pose.theta / 2)
            out.pose.pose.orientation.w = math.cos(ans.pose.theta / 2)
            self.pub.publish(out)


def main() -> None:
    if rclpy is None:
        raise SystemExit("this node needs ROS 2 (rclpy); see the module docstring")
    rclpy.init()
    node = RoomrecBridge()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
