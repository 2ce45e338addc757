"""The URDF and the link transforms: the config's joint names and geometry, the shipped file."""

from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig
from cob_icm_controller.core.config import base_config, load_params
from cob_icm_controller.core.description import urdf_text
from cob_icm_controller.core.frames import joint_transforms, link_name, wheel_angles

REPO = Path(__file__).resolve().parents[2]


def cob3() -> BaseConfig:
    return base_config(load_params(REPO / 'config' / 'cob3.yaml', 'icm_controller'))


def test_shipped_urdf_is_the_one_generated_from_the_config() -> None:
    assert (REPO / 'urdf' / 'cob3.urdf').read_text() == urdf_text(cob3())


@pytest.mark.parametrize('config', ['cob3.yaml', 'tri3.yaml', 'hex6.yaml'])
def test_urdf_has_the_config_joints_at_the_config_axes(config) -> None:
    base = base_config(load_params(REPO / 'config' / config, 'icm_controller'))
    robot = ET.fromstring(urdf_text(base))
    joints = {j.get('name'): j for j in robot.iter('joint')}
    links = {link.get('name') for link in robot.iter('link')}
    for (x, y), steer, drive in zip(base.axes, base.steer_joints, base.drive_joints):
        sj, dj = joints[steer], joints[drive]
        assert sj.get('type') == dj.get('type') == 'continuous'
        xyz = [float(v) for v in sj.find('origin').get('xyz').split()]
        np.testing.assert_allclose(xyz, [x, y, base.wheel_radius])
        assert sj.find('axis').get('xyz') == '0 0 1'
        assert dj.find('parent').get('link') == sj.find('child').get('link') == link_name(steer)
        offset = [float(v) for v in dj.find('origin').get('xyz').split()]
        np.testing.assert_allclose(offset, [0.0, base.wheel_offset, 0.0])
        wheel = [link for link in robot.iter('link') if link.get('name') == link_name(drive)][0]
        radius = float(wheel.find('visual/geometry/cylinder').get('radius'))
        assert radius == base.wheel_radius
    # every joint's links exist, and the tree has one root
    children = {j.find('child').get('link') for j in joints.values()}
    parents = {j.find('parent').get('link') for j in joints.values()}
    assert children | parents <= links
    assert links - children == {'base_link'}


def test_link_transforms_match_the_urdf_and_the_angles() -> None:
    base = cob3()
    steer = np.array([0.1, -0.2, 0.3, 1.0])
    drive = np.array([2.0, 1.0, 0.0, -1.0])
    tfs = joint_transforms(base, steer, drive)
    assert len(tfs) == 8
    parent, child, xyz, q = tfs[0]
    assert (parent, child) == ('base_link', 'fl_caster_rotation_link')
    assert xyz == (0.235, 0.185, 0.075)
    np.testing.assert_allclose(2 * np.arctan2(q[2], q[3]), 0.1)
    parent, child, xyz, q = tfs[1]
    assert (parent, child) == ('fl_caster_rotation_link', 'fl_caster_r_wheel_link')
    np.testing.assert_allclose(2 * np.arctan2(q[1], q[3]), 2.0 - 0.5 * 0.1)
    np.testing.assert_allclose(wheel_angles(base, steer, drive), drive - 0.5 * steer)
