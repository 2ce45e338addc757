"""The base's links and the transforms between them (no ROS): what /tf and the URDF share.

Frames.  ``base_link`` lies on the ground under the base centre, x forward, z up.  Each
wheel module ``i`` has a steering link at its steering axis, at wheel-centre height
(``wheel_radius`` above the ground), turned by the steering angle about z; its wheel link
sits ``wheel_offset`` along the steering link's y (the off-centred wheel) and turns about
that y axis with the wheel's own angle (the drive-motor angle minus the steer/drive
coupling's share: ``drive_angle - coupling * steer_angle``).

A transform is ``(parent, child, (x, y, z), (qx, qy, qz, qw))``.
"""

from __future__ import annotations

import math

import numpy as np

from .base import BaseConfig

Transform = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]

BASE_FRAME = 'base_link'
ODOM_FRAME = 'odom'


def link_name(joint: str) -> str:
    """Return the child link of a joint: ``fl_caster_rotation_joint`` -> ``..._link``."""
    return (joint[:-len('_joint')] if joint.endswith('_joint') else joint) + '_link'


def z_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Return the quaternion (x, y, z, w) of a rotation by ``angle`` rad about z."""
    return 0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle)


def y_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Return the quaternion (x, y, z, w) of a rotation by ``angle`` rad about y."""
    return 0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle)


def wheel_angles(base: BaseConfig, steer_angle, drive_angle) -> np.ndarray:
    """Return the wheels' own angles (rad): drive-motor angle minus the coupling's share."""
    return (np.asarray(drive_angle, dtype=float)
            - base.steer_drive_coupling * np.asarray(steer_angle, dtype=float))


def odom_transform(pose, odom_frame: str = ODOM_FRAME,
                   base_frame: str = BASE_FRAME) -> Transform:
    """Return odom -> base_link for a planar pose (x, y, yaw)."""
    x, y, yaw = (float(v) for v in pose)
    return odom_frame, base_frame, (x, y, 0.0), z_quaternion(yaw)


def joint_transforms(base: BaseConfig, steer_angle, drive_angle,
                     base_frame: str = BASE_FRAME) -> list[Transform]:
    """Return base_link -> steering link and steering link -> wheel link of every module."""
    wheel = wheel_angles(base, steer_angle, drive_angle)
    out: list[Transform] = []
    for (x, y), steer_joint, drive_joint, psi, turn in zip(
            base.axes, base.steer_joints, base.drive_joints,
            np.asarray(steer_angle, dtype=float), wheel):
        steer_link = link_name(steer_joint)
        out.append((base_frame, steer_link, (x, y, base.wheel_radius), z_quaternion(psi)))
        out.append((steer_link, link_name(drive_joint), (0.0, base.wheel_offset, 0.0),
                    y_quaternion(float(turn))))
    return out


#: the chassis: a fixed link on base_link (a box at wheel-centre height), on /tf_static
BODY_JOINT = 'base_body_joint'
BODY_LINK = 'base_body_link'


def fixed_transforms(base: BaseConfig, base_frame: str = BASE_FRAME) -> list[Transform]:
    """Return the links that never move relative to base_link (the chassis)."""
    return [(base_frame, BODY_LINK, (0.0, 0.0, base.wheel_radius), (0.0, 0.0, 0.0, 1.0))]
