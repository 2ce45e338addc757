"""foxglove_view: the running system, served live to the Foxglove app (no ROS install needed).

A node that listens to the base's topics and logs what a viewer needs to a Foxglove SDK
WebSocket server (``foxglove-sdk``; 127.0.0.1:8765 by default, parameter ``port``, 0 picks a
free port).  Channels (Foxglove topics):

* ``/tf`` (foxglove.FrameTransforms): ``odom -> base_link`` from ``odom`` and every
  steering and wheel link from ``joint_states``, with each odometry message;
* ``/scene`` (foxglove.SceneUpdate): the chassis, casters and wheels in their links, the
  controlled ICM (a sphere), the singular points and their keep-out regions, with each
  ``icm_state``;
* ``/odom`` (foxglove.Odometry): the controller's odometry;
* ``/icm_state``, ``/icm_target`` and ``/joint_states`` (JSON): the same fields as the ROS
  messages (``vector.x`` = rho, ``.y`` = phi, ``.z`` = theta; ``name``, ``position``,
  ``velocity``), so that one layout (``foxglove/cob3_layout.json``) plots a live run and a
  recorded bag alike;
* ``/metrics`` (JSON) over time: wheel slip, the largest steering rate measured so far, the
  ICM's distance to the nearest steering axis and its closest so far.

Run it beside the nodes (``foxglove_view --ros-args --params-file config/cob3.yaml``), or
let ``cob-icm demo --foxglove`` serve a demo run; connect the Foxglove app to
``ws://127.0.0.1:8765`` and import the layout.
"""

from __future__ import annotations

import math

from foxglove.channels import FrameTransformsChannel, OdometryChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    Odometry as FoxgloveOdometry,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

import foxglove

from ..core.base import BaseModel
from ..core.config import base_config
from ..core.description import BODY_HEIGHT, CASTER_RADIUS, WHEEL_WIDTH
from ..core.frames import (
    BASE_FRAME,
    BODY_LINK,
    fixed_transforms,
    joint_transforms,
    link_name,
    odom_transform,
)
from ..core.icm import icm_to_twist
from ..core.scene import FAR, icm_point, keep_out_outlines
from . import convert
from .params import FOXGLOVE_VIEW, declare
from .runtime import QOS, StartupError, parameter_list, run_main

NODE_NAME = 'foxglove_view'
DEFAULT_PORT = 8765       # the Foxglove app's default; the parameter table holds the same
#: the keep-out ellipse's semi-axes are the controller's a and b


def _stamp(ns: int) -> Timestamp:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0,
          q=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)),
                orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))


def _frame_transforms(transforms, ns: int) -> FrameTransforms:
    stamp = _stamp(ns)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=stamp, parent_frame_id=p, child_frame_id=c,
                       translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                       rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                           w=float(q[3])))
        for p, c, t, q in transforms])


class LiveViewNode(Node):
    """Listens to the base's topics and serves them to Foxglove."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace=None,
                 overrides: dict | None = None, server: bool = True, **node_options) -> None:
        """Declare the base's parameters and ``port``; start the server (``server``)."""
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        values = declare(self, FOXGLOVE_VIEW)
        port = int(values['port'])
        self.base = base_config(values)
        self.model = BaseModel(self.base)
        self.fox = foxglove.Context()
        self.tf_channel = FrameTransformsChannel('/tf', context=self.fox)
        self.scene_channel = SceneUpdateChannel('/scene', context=self.fox)
        self.odom_channel = OdometryChannel('/odom', context=self.fox)
        self.json = {name: foxglove.Channel(name, message_encoding='json', context=self.fox)
                     for name in ('/icm_state', '/icm_target', '/joint_states', '/metrics')}
        self._keep_out = [
            LinePrimitive(thickness=0.01, color=Color(r=1.0, g=0.3, b=0.1, a=0.8),
                          points=[Point3(x=float(x), y=float(y), z=0.01) for x, y in line])
            for line in keep_out_outlines(self.model, float(values['a']), float(values['b']))]
        self._singular = [
            SpherePrimitive(pose=_pose(x, y, 0.01), size=Vector3(x=0.04, y=0.04, z=0.04),
                            color=Color(r=1.0, g=0.0, b=0.0, a=0.9))
            for x, y in zip(self.model.x, self.model.y)]
        self.joints: tuple | None = None            # (steer angle, drive angle), latest
        self.max_steer_rate = 0.0
        self.min_axis_distance = math.inf
        self.slip = 0.0
        self.logged = 0
        self.server = None
        if server:
            try:
                self.server = foxglove.start_server(name='cob_icm_controller',
                                                    host='127.0.0.1', port=port,
                                                    context=self.fox)
            except Exception as exc:   # noqa: BLE001 - the SDK's bind error
                raise StartupError(f'cannot serve on 127.0.0.1:{port} '
                                   f'({" ".join(str(exc).split())})') from None
            self.get_logger().info(f'serving Foxglove on ws://127.0.0.1:{self.server.port}')
        self._subs = [
            self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS),
            self.create_subscription(Odometry, 'odom', self._on_odom, QOS),
            self.create_subscription(Vector3Stamped, 'icm_state', self._on_icm_state, QOS),
            self.create_subscription(Vector3Stamped, 'icm_target',
                                     lambda m: self._log_vector('/icm_target', m), QOS),
            self.create_subscription(Float64, 'wheel_slip', self._on_slip, QOS)]

    @property
    def port(self) -> int | None:
        """Return the port the server listens on (None without a server)."""
        return None if self.server is None else self.server.port

    # ------------------------------------------------------------------ callbacks
    def _on_joint_states(self, msg: JointState) -> None:
        try:
            state = convert.wheel_state(msg, self.base.steer_joints, self.base.drive_joints)
        except convert.MessageError:
            return                                  # a partial one: wait for a full one
        self.joints = (state.steer_angle, state.drive_angle)
        self.max_steer_rate = max(self.max_steer_rate,
                                  float(np.max(np.abs(state.steer_rate), initial=0.0)))
        self.json['/joint_states'].log({
            'header': {'stamp': _ros_stamp(msg.header.stamp)}, 'name': list(msg.name),
            'position': list(msg.position), 'velocity': list(msg.velocity)})

    def _on_odom(self, msg: Odometry) -> None:
        ns = convert.stamp_ns(msg.header.stamp)
        pose = convert.odometry_pose(msg)
        transforms = [odom_transform(pose, msg.header.frame_id, msg.child_frame_id)]
        transforms += fixed_transforms(self.base)
        if self.joints is not None:
            transforms += joint_transforms(self.base, *self.joints)
        self.tf_channel.log(_frame_transforms(transforms, ns))
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        self.odom_channel.log(FoxgloveOdometry(
            timestamp=_stamp(ns), frame_id=msg.header.frame_id,
            body_frame_id=msg.child_frame_id, pose=_pose(p.x, p.y, p.z, (q.x, q.y, q.z, q.w)),
            linear_velocity=Vector3(x=v.x, y=v.y, z=v.z),
            angular_velocity=Vector3(x=w.x, y=w.y, z=w.z)))
        self.logged += 1

    def _on_slip(self, msg: Float64) -> None:
        self.slip = float(msg.data)

    def _log_vector(self, topic: str, msg: Vector3Stamped) -> None:
        v = msg.vector
        self.json[topic].log({'header': {'stamp': _ros_stamp(msg.header.stamp)},
                              'vector': {'x': v.x, 'y': v.y, 'z': v.z}})

    def _on_icm_state(self, msg: Vector3Stamped) -> None:
        self._log_vector('/icm_state', msg)
        ns = convert.stamp_ns(msg.header.stamp)
        rho, phi, theta = msg.vector.x, msg.vector.y, msg.vector.z
        twist = icm_to_twist(rho, phi, theta, self.model.d_max)
        distance = float(np.min(self.model.icm_axis_distance(twist))) if rho > 1e-6 \
            else math.inf
        if rho > 0.01 * self.base.max_wheel_speed:
            self.min_axis_distance = min(self.min_axis_distance, distance)
        self.json['/metrics'].log({
            'header': {'stamp': _ros_stamp(msg.header.stamp)},
            'wheel_slip': self.slip, 'max_steer_rate': self.max_steer_rate,
            'icm_axis_distance': distance if math.isfinite(distance) else None,
            'min_icm_axis_distance': (self.min_axis_distance
                                      if math.isfinite(self.min_axis_distance) else None)})
        self.scene_channel.log(self.scene(phi, theta, rho, ns))

    def scene(self, phi: float, theta: float, rho: float, ns: int) -> SceneUpdate:
        """Return the scene: the base's parts in their links, the ICM, the keep-out regions."""
        stamp = _stamp(ns)
        base = self.base
        xs, ys = self.model.x, self.model.y
        body = SceneEntity(
            timestamp=stamp, frame_id=BODY_LINK, id='body', frame_locked=True,
            cubes=[CubePrimitive(
                pose=_pose(0.5 * (xs.max() + xs.min()), 0.5 * (ys.max() + ys.min()),
                           BODY_HEIGHT / 2),
                size=Vector3(x=float(np.ptp(xs)) + 2 * CASTER_RADIUS,
                             y=float(np.ptp(ys)) + 2 * CASTER_RADIUS, z=BODY_HEIGHT),
                color=Color(r=0.55, g=0.6, b=0.65, a=0.6))])
        entities = [body]
        for steer_joint, drive_joint in zip(base.steer_joints, base.drive_joints):
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=link_name(steer_joint), id=steer_joint,
                frame_locked=True, cylinders=[CylinderPrimitive(
                    pose=_pose(0.0, 0.0, base.wheel_radius / 2),
                    size=Vector3(x=2 * CASTER_RADIUS, y=2 * CASTER_RADIUS,
                                 z=base.wheel_radius),
                    bottom_scale=1.0, top_scale=1.0,
                    color=Color(r=0.25, g=0.25, b=0.25, a=1.0))]))
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=link_name(drive_joint), id=drive_joint,
                frame_locked=True, cylinders=[CylinderPrimitive(
                    pose=_pose(q=(math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))),  # axis along y
                    size=Vector3(x=2 * base.wheel_radius, y=2 * base.wheel_radius,
                                 z=WHEEL_WIDTH),
                    bottom_scale=1.0, top_scale=1.0,
                    color=Color(r=0.1, g=0.1, b=0.1, a=1.0))]))
        x, y = icm_point(phi, theta, self.model.d_max)
        spheres = list(self._singular)
        if rho > 1e-6 and math.hypot(x, y) <= FAR:
            spheres.append(SpherePrimitive(pose=_pose(x, y, 0.01),
                                           size=Vector3(x=0.06, y=0.06, z=0.06),
                                           color=Color(r=0.1, g=0.5, b=1.0, a=1.0)))
        entities.append(SceneEntity(timestamp=stamp, frame_id=BASE_FRAME, id='icm',
                                    frame_locked=True, spheres=spheres, lines=self._keep_out))
        return SceneUpdate(entities=entities)

    def close(self) -> None:
        """Stop the server."""
        if self.server is not None:
            self.server.stop()
            self.server = None


def _ros_stamp(stamp) -> dict:
    return {'sec': int(stamp.sec), 'nanosec': int(stamp.nanosec)}


def main(args=None) -> int:
    """Run foxglove_view (``foxglove_view --ros-args --params-file config/cob3.yaml``)."""
    return run_main(NODE_NAME, args, lambda context: [LiveViewNode(context=context)])


if __name__ == '__main__':
    raise SystemExit(main())
