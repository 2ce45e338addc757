"""The base as a URDF, generated from its configuration (no ROS).

The packaged ``urdf/cob3.urdf`` is this text for config/cob3.yaml (a test keeps them equal).
Links and joints are those of :mod:`.frames`: per module a continuous steering joint (the
config's ``steer_joints`` name, about z) and a continuous wheel joint (``drive_joints``, about
the steering link's y), the chassis a box fixed to ``base_link``.  The chassis spans the
steering axes; the wheels are cylinders of the configured radius, 0.04 m wide.
"""

from __future__ import annotations

from .base import BaseConfig
from .frames import BASE_FRAME, BODY_JOINT, BODY_LINK, link_name

WHEEL_WIDTH = 0.04          # m, drawn wheel width
BODY_HEIGHT = 0.12          # m, drawn chassis height
CASTER_RADIUS = 0.045       # m, drawn steering housing


def _f(value: float) -> str:
    """Format a length to the micrometre (shortest repr of the rounded value)."""
    return repr(round(float(value), 6))


def _xyz(x: float, y: float, z: float) -> str:
    return f'{_f(x)} {_f(y)} {_f(z)}'


def urdf_text(base: BaseConfig, name: str = 'cob3_base') -> str:
    """Return the URDF (XML text) of a base: its chassis, caster modules and wheels."""
    xs = [x for x, _ in base.axes]
    ys = [y for _, y in base.axes]
    length = max(xs) - min(xs) + 2 * CASTER_RADIUS
    width = max(ys) - min(ys) + 2 * CASTER_RADIUS
    centre = (0.5 * (max(xs) + min(xs)), 0.5 * (max(ys) + min(ys)))
    lines = [
        '<?xml version="1.0"?>',
        '<!-- generated from the base configuration by '
        'cob_icm_controller.core.description.urdf_text -->',
        f'<robot name="{name}">',
        '  <material name="body"><color rgba="0.55 0.6 0.65 1"/></material>',
        '  <material name="caster"><color rgba="0.25 0.25 0.25 1"/></material>',
        '  <material name="wheel"><color rgba="0.1 0.1 0.1 1"/></material>',
        f'  <link name="{BASE_FRAME}"/>',
        f'  <link name="{BODY_LINK}">',
        '    <visual>',
        f'      <origin xyz="{_xyz(centre[0], centre[1], BODY_HEIGHT / 2)}" rpy="0 0 0"/>',
        f'      <geometry><box size="{_xyz(length, width, BODY_HEIGHT)}"/></geometry>',
        '      <material name="body"/>',
        '    </visual>',
        '  </link>',
        f'  <joint name="{BODY_JOINT}" type="fixed">',
        f'    <parent link="{BASE_FRAME}"/>',
        f'    <child link="{BODY_LINK}"/>',
        f'    <origin xyz="{_xyz(0.0, 0.0, base.wheel_radius)}" rpy="0 0 0"/>',
        '  </joint>',
    ]
    for (x, y), steer_joint, drive_joint in zip(base.axes, base.steer_joints,
                                                base.drive_joints):
        steer_link, wheel_link = link_name(steer_joint), link_name(drive_joint)
        lines += [
            f'  <link name="{steer_link}">',
            '    <visual>',
            f'      <origin xyz="0.0 0.0 {_f(base.wheel_radius / 2)}" rpy="0 0 0"/>',
            f'      <geometry><cylinder radius="{_f(CASTER_RADIUS)}" '
            f'length="{_f(base.wheel_radius)}"/></geometry>',
            '      <material name="caster"/>',
            '    </visual>',
            '  </link>',
            f'  <joint name="{steer_joint}" type="continuous">',
            f'    <parent link="{BASE_FRAME}"/>',
            f'    <child link="{steer_link}"/>',
            f'    <origin xyz="{_xyz(x, y, base.wheel_radius)}" rpy="0 0 0"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit effort="100.0" velocity="{_f(base.max_steer_rate)}"/>',
            '  </joint>',
            f'  <link name="{wheel_link}">',
            '    <visual>',
            '      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>',
            f'      <geometry><cylinder radius="{_f(base.wheel_radius)}" '
            f'length="{_f(WHEEL_WIDTH)}"/></geometry>',
            '      <material name="wheel"/>',
            '    </visual>',
            '  </link>',
            f'  <joint name="{drive_joint}" type="continuous">',
            f'    <parent link="{steer_link}"/>',
            f'    <child link="{wheel_link}"/>',
            f'    <origin xyz="{_xyz(0.0, base.wheel_offset, 0.0)}" rpy="0 0 0"/>',
            '    <axis xyz="0 1 0"/>',
            f'    <limit effort="100.0" velocity="{_f(base.max_drive_rate)}"/>',
            '  </joint>',
        ]
    lines.append('</robot>')
    return '\n'.join(lines) + '\n'
