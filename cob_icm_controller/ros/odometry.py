"""Odometry from the measured wheel states: ``odom``, and ``/tf`` where tf2_msgs exists.

nav_msgs/Odometry on ``odom``; where tf2_msgs is importable, the transforms on ``/tf`` and
``/tf_static``.

:class:`OdometryOutput` takes each joint_states message the node has merged (its header
stamp read from the serialized bytes: the node's subscription is raw), integrates it with
:class:`~cob_icm_controller.core.odometry.WheelOdometry` and publishes once per control
cycle: the pose, the body twist and their covariances, stamped with the last measurement.
``/tf`` carries ``odom -> base_link`` and every steering and wheel link of
:mod:`~cob_icm_controller.core.frames`, ``/tf_static`` (transient local) the fixed links.
Without tf2_msgs (the PyPI wheels) nothing goes to /tf; the bag recorders write the same
transforms from ``odom`` and ``joint_states`` (:mod:`cob_icm_controller.bag.tf`).
"""

from __future__ import annotations

from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .. import cdr
from ..core.base import BaseConfig, BaseModel
from ..core.frames import (
    BASE_FRAME,
    ODOM_FRAME,
    fixed_transforms,
    joint_transforms,
    odom_transform,
)
from ..core.odometry import WheelOdometry
from . import convert

try:                                     # a Jazzy install; not in the PyPI wheels
    from tf2_msgs.msg import TFMessage
except ImportError:                      # pragma: no cover - depends on the install
    TFMessage = None

#: /tf_static as tf2_ros's static broadcaster offers it
STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def header_stamp_ns(raw: bytes) -> int | None:
    """Return the header stamp (ns) of a serialized stamped message, None if unreadable/zero."""
    ns = cdr.read_stamp(raw)
    return ns if ns is not None and ns > 0 else None


def transform_msgs(transforms, stamp_ns: int) -> list:
    """Return geometry_msgs/TransformStamped messages for core transforms."""
    out = []
    stamp = convert.time_msg(stamp_ns)
    for parent, child, xyz, quat in transforms:
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id, t.child_frame_id = parent, child
        v, q = t.transform.translation, t.transform.rotation
        v.x, v.y, v.z = (float(c) for c in xyz)
        q.x, q.y, q.z, q.w = (float(c) for c in quat)
        out.append(t)
    return out


class OdometryOutput:
    """Integrates merged joint_states and publishes odom (and /tf where it can)."""

    def __init__(self, node, base: BaseConfig, model: BaseModel, qos,
                 odom_frame: str = ODOM_FRAME, base_frame: str = BASE_FRAME) -> None:
        """Create the publishers; /tf and /tf_static only when tf2_msgs is importable."""
        self.node = node
        self.base = base
        self.odometry = WheelOdometry(model)
        self.odom_frame, self.base_frame = odom_frame, base_frame
        self.pub = node.create_publisher(Odometry, 'odom', qos)
        self.msg = Odometry()
        self.msg.header.frame_id, self.msg.child_frame_id = odom_frame, base_frame
        self.state = None       # (steer angles, drive angles) of the latest measurement
        self.tf_pub = self.tf_static_pub = None
        if TFMessage is not None:
            self.tf_pub = node.create_publisher(TFMessage, '/tf', qos)
            self.tf_static_pub = node.create_publisher(TFMessage, '/tf_static', STATIC_QOS)
            self.tf_static_pub.publish(TFMessage(transforms=transform_msgs(
                fixed_transforms(base, base_frame), 0)))

    def measure(self, stamp: int | None, feedback, now_ns: int) -> None:
        """Integrate the wheel states after a joint_states message.

        ``stamp``: its header stamp (:func:`header_stamp_ns`; None: none, ``now_ns`` counts).
        """
        if not feedback.complete:
            return
        # the feedback's own lists (positions, velocities: steer joints, then drive joints):
        # no arrays built at the joint_states rate
        n = len(feedback.names) // 2
        position, velocity = feedback._position, feedback._velocity
        if self.odometry.update(position[:n], velocity[:n], velocity[n:],
                                now_ns if stamp is None else stamp):
            self.state = (position[:n], position[n:])

    def publish(self) -> None:
        """Publish odom (and /tf) for the latest measurement, if there is one."""
        odo = self.odometry
        if odo.last_ns is None:
            return
        if self.pub.get_subscription_count():
            msg = self.msg
            msg.header.stamp = convert.time_msg(odo.last_ns)
            position = msg.pose.pose.position
            position.x, position.y = float(odo.pose[0]), float(odo.pose[1])
            q = msg.pose.pose.orientation
            q.x, q.y, q.z, q.w = convert.yaw_quaternion(float(odo.pose[2]))
            msg.pose.covariance = odo.pose_covariance()
            body = msg.twist.twist
            body.linear.x, body.linear.y = float(odo.twist[0]), float(odo.twist[1])
            body.angular.z = float(odo.twist[2])
            msg.twist.covariance = odo.twist_covariance()
            self.pub.publish(msg)
        if self.tf_pub is not None and self.state is not None:
            transforms = [odom_transform(odo.pose, self.odom_frame, self.base_frame)]
            transforms += joint_transforms(self.base, *self.state, self.base_frame)
            self.tf_pub.publish(TFMessage(transforms=transform_msgs(transforms, odo.last_ns)))
