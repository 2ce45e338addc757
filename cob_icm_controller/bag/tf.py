"""tf2_msgs/msg/TFMessage for bags, where rclpy lacks the type: the message from transforms.

The PyPI ROS wheels carry no tf2_msgs, so neither its Python class nor its .msg file is
there.  The package's CDR module knows the type (its one-line .msg is embedded there, its
dependencies are installed), so it serializes the message, gives its schema text as for any
other type and computes its RIHS01 hash; this module only turns transforms into the
message's values.

:class:`TfRecorder` turns the run's own topics into transforms as a bag records them:
one ``/tf`` message per nav_msgs/Odometry on ``odom`` (``odom -> base_link`` and the steering
and wheel links at the latest sensor_msgs/JointState; the odometry's rate, not the joint
states' fivefold one, keeps long bags small), the fixed links once on ``/tf_static``.
"""

from __future__ import annotations

from typing import Iterable, Sequence

from .. import cdr
from ..core.base import BaseConfig
from ..core.frames import Transform, fixed_transforms, joint_transforms

TF_TYPE = 'tf2_msgs/msg/TFMessage'


def tf_message_cdr(stamp_ns: int, transforms: Sequence[Transform]) -> bytes:
    """Return the CDR bytes (little endian) of a TFMessage, every transform at ``stamp_ns``."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = {'sec': sec, 'nanosec': nanosec}
    return cdr.encode(TF_TYPE, {'transforms': [
        {'header': {'stamp': stamp, 'frame_id': parent}, 'child_frame_id': child,
         'transform': {'translation': dict(zip('xyz', map(float, xyz))),
                       'rotation': dict(zip('xyzw', map(float, quat)))}}
        for parent, child, xyz, quat in transforms]})


class TfRecorder:
    """Writes /tf and /tf_static into a bag from the Odometry and JointState it records."""

    def __init__(self, bag, base: BaseConfig, qos=None, static_qos=None,
                 odom_topic: str = '/odom', joint_topic: str = '/joint_states') -> None:
        """Add the /tf and /tf_static topics to ``bag`` (a BagWriter)."""
        self.bag = bag
        self.base = base
        self.odom_topic, self.joint_topic = odom_topic, joint_topic
        bag.add_topic('/tf', TF_TYPE, qos)
        bag.add_topic('/tf_static', TF_TYPE, static_qos)
        self.static_written = False
        self.written = 0
        self._links: list | None = None     # the links at the latest full JointState

    def topics(self) -> Iterable[str]:
        """Return the recorded topics this recorder turns into transforms."""
        return (self.odom_topic, self.joint_topic)

    def record(self, topic: str, msg, log_ns: int) -> None:
        """Write the transforms a recorded message implies (any other topic: nothing)."""
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if not self.static_written:
            self.bag.write('/tf_static', tf_message_cdr(stamp_ns, fixed_transforms(self.base)),
                           log_ns)
            self.static_written = True
        if topic == self.joint_topic:
            index = {name: i for i, name in enumerate(msg.name)}
            names = list(self.base.steer_joints) + list(self.base.drive_joints)
            if any(n not in index for n in names) or len(msg.position) < len(msg.name):
                return                  # a partial JointState: the links wait for a full one
            n = self.base.n_wheels
            pos = [msg.position[index[name]] for name in names]
            self._links = joint_transforms(self.base, pos[:n], pos[n:])
        elif topic == self.odom_topic:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            transforms = [(msg.header.frame_id, msg.child_frame_id, (p.x, p.y, p.z),
                           (q.x, q.y, q.z, q.w))] + (self._links or [])
            self.bag.write('/tf', tf_message_cdr(stamp_ns, transforms), log_ns)
            self.written += 1


class LiveTf:
    """The live recorder's ``on_message`` hook: /tf from the odom and joint_states it records.

    Only where tf2_msgs is not importable: with it, the nodes publish /tf themselves and the
    recorder takes that like any other topic.
    """

    def __init__(self, base: BaseConfig) -> None:
        """Keep the base whose links the joint states move."""
        self.base = base
        self.tf: TfRecorder | None = None
        self._classes: dict = {}

    def attach(self, writer, odom_topic: str = '/odom',
               joint_topic: str = '/joint_states') -> bool:
        """Start writing /tf into ``writer`` (a BagWriter); False where tf2_msgs exists."""
        try:
            import tf2_msgs.msg  # noqa: F401
            return False
        except ImportError:
            pass
        from .schema import message_class
        self._classes = {odom_topic: message_class('nav_msgs/msg/Odometry'),
                         joint_topic: message_class('sensor_msgs/msg/JointState')}
        self.tf = TfRecorder(writer, self.base, odom_topic=odom_topic, joint_topic=joint_topic)
        return True

    def __call__(self, topic: str, data: bytes, log_ns: int) -> None:
        """Take one recorded message (CDR bytes)."""
        cls = self._classes.get(topic)
        if cls is None or self.tf is None:
            return
        from rclpy.serialization import deserialize_message
        self.tf.record(topic, deserialize_message(data, cls), log_ns)
