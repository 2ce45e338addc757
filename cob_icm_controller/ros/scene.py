"""What RViz and Foxglove draw: the robot description and the ICM markers.

* std_msgs/String on ``robot_description`` (transient local, as robot_state_publisher
  offers it): the base's URDF, generated from the node's configuration
  (:func:`~cob_icm_controller.core.description.urdf_text`; ``urdf/cob3.urdf`` is that text
  for config/cob3.yaml);
* visualization_msgs/MarkerArray on ``icm_markers`` once per cycle while something
  subscribes, in ``base_link``: the controlled ICM (a sphere; removed while the base
  translates and the ICM is beyond 20 m), each wheel's contact-point velocity for the
  commanded twist (arrows) and the commanded twist (an arrow from the centre, its rotation
  as a text); the singular points (spheres on the steering axes) and their keep-out regions
  (line strips) never move, so they come with every :data:`STATIC_EVERY`-th array only
  (markers stay until replaced): a tenth of the bytes in a recorded run.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Point
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ..core.base import BaseConfig, BaseModel
from ..core.description import urdf_text
from ..core.frames import BASE_FRAME
from ..core.icm import icm_to_twist
from ..core.scene import FAR, contact_points, contact_velocities, icm_point, keep_out_outlines
from . import convert

DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
ARROW_SCALE = 0.5        # s: a velocity arrow is as long as the way it covers in this time
MARKER_Z = 0.01          # m, just above the ground
STATIC_EVERY = 20        # cycles: the fixed markers once a second at 20 Hz


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _point(x: float, y: float, z: float = MARKER_Z) -> Point:
    return Point(x=float(x), y=float(y), z=float(z))


class SceneOutput:
    """Publishes robot_description once and the markers each cycle."""

    def __init__(self, node, base: BaseConfig, model: BaseModel, qos, a: float, b: float,
                 frame: str = BASE_FRAME) -> None:
        """Create the publishers and publish the robot description."""
        self.node, self.base, self.model, self.frame = node, base, model, frame
        self.description = urdf_text(base)
        self.description_pub = node.create_publisher(String, 'robot_description',
                                                     DESCRIPTION_QOS)
        self.description_pub.publish(String(data=self.description))
        self.pub = node.create_publisher(MarkerArray, 'icm_markers', qos)
        self._static = self._keep_out_markers(a, b)
        self.published = 0

    def _marker(self, ns: str, mid: int, kind: int, color: ColorRGBA) -> Marker:
        m = Marker()
        m.header.frame_id = self.frame
        m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        m.color = color
        return m

    def _keep_out_markers(self, a: float, b: float) -> list:
        out = []
        for k, outline in enumerate(keep_out_outlines(self.model, a, b)):
            m = self._marker('keep_out', k, Marker.LINE_STRIP, _color(1.0, 0.3, 0.1, 0.8))
            m.scale.x = 0.01
            m.points = [_point(x, y) for x, y in outline]
            out.append(m)
        for k, (x, y) in enumerate(zip(self.model.x, self.model.y)):
            m = self._marker('singular_points', k, Marker.SPHERE, _color(1.0, 0.0, 0.0, 0.9))
            m.pose.position = _point(x, y)
            m.scale.x = m.scale.y = m.scale.z = 0.04
            out.append(m)
        return out

    def markers(self, icm, steer_angle, stamp_ns: int, fixed: bool = True) -> MarkerArray:
        """Return the markers for the controlled ICM (rho, phi, theta) and steering angles.

        ``fixed``: with the singular points and keep-out regions.
        """
        rho, phi, theta = (float(v) for v in icm)
        twist = icm_to_twist(rho, phi, theta, self.model.d_max)
        stamp = convert.time_msg(stamp_ns)
        out = list(self._static) if fixed else []
        centre = self._marker('icm', 0, Marker.SPHERE, _color(0.1, 0.5, 1.0))
        x, y = icm_point(phi, theta, self.model.d_max)
        if rho > 1e-6 and math.hypot(x, y) <= FAR:
            centre.pose.position = _point(x, y)
            centre.scale.x = centre.scale.y = centre.scale.z = 0.06
        else:
            centre.action = Marker.DELETE
        out.append(centre)
        velocities = contact_velocities(self.model, twist, steer_angle)
        for k, ((cx, cy), (vx, vy)) in enumerate(zip(contact_points(self.model, steer_angle),
                                                     velocities)):
            m = self._marker('contact_velocity', k, Marker.ARROW, _color(0.1, 0.8, 0.2))
            m.points = [_point(cx, cy), _point(cx + ARROW_SCALE * vx, cy + ARROW_SCALE * vy)]
            m.scale.x, m.scale.y, m.scale.z = 0.015, 0.03, 0.04
            out.append(m)
        m = self._marker('command', 0, Marker.ARROW, _color(1.0, 0.8, 0.0))
        m.points = [_point(0.0, 0.0, 0.2),
                    _point(ARROW_SCALE * twist[0], ARROW_SCALE * twist[1], 0.2)]
        m.scale.x, m.scale.y, m.scale.z = 0.025, 0.05, 0.06
        out.append(m)
        text = self._marker('command', 1, Marker.TEXT_VIEW_FACING, _color(1.0, 1.0, 1.0))
        text.pose.position = _point(0.0, 0.0, 0.45)
        text.scale.z = 0.08
        text.text = (f'v ({twist[0]:.2f}, {twist[1]:.2f}) m/s  omega {twist[2]:.2f} rad/s')
        out.append(text)
        for m in out:
            m.header.stamp = stamp
        return MarkerArray(markers=out)

    def publish(self, icm, steer_angle, stamp_ns: int) -> None:
        """Publish the markers (only while something subscribes)."""
        if self.pub.get_subscription_count():
            fixed = self.published % STATIC_EVERY == 0
            self.pub.publish(self.markers(icm, steer_angle, stamp_ns, fixed))
            self.published += 1
