"""Parameters: declared with descriptors and ranges, read from cob3.yaml, validated at start
and at runtime, refused with one line naming the parameter.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest
from rclpy.parameter import Parameter

from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.controllers.direct import DirectController
from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.fake_base_node import FakeBaseNode
from cob_icm_controller.ros.params import CONTROLLER, ParameterError
from ros_testlib import CONFIG, cob3

BIN = Path(sys.executable).parent


def test_every_parameter_has_a_descriptor_with_description_and_range(context):
    node = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    for spec in CONTROLLER:
        d = node.describe_parameter(spec.name)
        assert d.description.startswith(spec.description), spec.name
        if isinstance(spec.default, float) and spec.low is not None:
            r = d.floating_point_range[0]
            assert (r.from_value, r.to_value) == (spec.low, spec.high), spec.name
        elif isinstance(spec.default, list) or isinstance(spec.default, str):
            assert d.additional_constraints or spec.name in ('controller',), spec.name
    fake = FakeBaseNode(context=context, overrides=cob3('fake_base'))
    assert fake.describe_parameter('delay').floating_point_range[0].to_value == 10.0
    assert fake.describe_parameter('rate_hz').read_only


def test_values_from_cob3_yaml_build_the_same_core_configs_as_the_core_loader(context):
    base, ctrl_cfg, plant_cfg, params = load_all(CONFIG)
    node = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    assert node.settings.base == base
    assert node.settings.controller_config == ctrl_cfg
    assert node.settings.rate_hz == params['rate_hz'] == 20.0
    assert node.settings.sources == ('cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel')
    assert node.settings.priorities == (100, 50, 10, 0)
    fake = FakeBaseNode(context=context, overrides=cob3('fake_base'))
    assert fake.settings.plant == plant_cfg
    assert fake.settings.base == base


@pytest.mark.parametrize('overrides, message', [
    ({'rate_hz': -5.0}, r'^parameter rate_hz = -5\.0 is out of range \[0\.1, 1000\.0\] Hz$'),
    ({'d_max': -1.0}, r'^parameter d_max = -1\.0 is out of range \(0\.0, 100\.0\] m$'),
    ({'wheel_radius': 0.0}, r'^parameter wheel_radius = 0\.0 is out of range \(0\.0, 10\.0\]$'),
    ({'rate_hz': 20}, r'^parameter rate_hz must be a floating-point number \(write 20\.0\)'),
    ({'axes_x': [0.2, -0.2]}, r'^parameters axes_x and axes_y must have the same length$'),
    ({'axes_x': [0.2, -0.2, -0.2, 500.0]}, r'^parameter axes_x: element 500\.0 is out of range'),
    ({'controller': 'pid'}, r"^parameter controller: unknown controller 'pid'; choose from"),
    ({'priorities': [1, 2]}, r'^parameters sources and priorities must have the same length'),
    ({'sources': ['cmd_vel', 'bad topic'], 'priorities': [1, 0]},
     r"^parameter sources: 'bad topic' is not a valid topic name"),
])
def test_bad_value_stops_the_node_with_one_line_naming_the_parameter(context, overrides,
                                                                     message):
    with pytest.raises(ParameterError, match=message) as info:
        IcmControllerNode(context=context, overrides={**cob3('icm_controller'), **overrides})
    assert '\n' not in str(info.value)


def test_runtime_change_is_validated_by_building_the_core_and_applied_in_one_piece(context):
    node = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    before = node.controller
    before.phi, before.theta = 0.4, -0.2             # state must survive a rebuild
    result = node.set_parameters_atomically([Parameter('k_p', value=3.0),
                                             Parameter('rho_accel_max', value=0.5)])
    assert result.successful, result.reason
    assert node.controller is not before
    assert node.controller.config.gains.k_p == 3.0
    assert node.controller.rho_control.accel_max == 0.5
    assert (node.controller.phi, node.controller.theta) == (0.4, -0.2)

    # one bad value in the set: nothing of it is applied
    current = node.controller
    result = node.set_parameters_atomically([Parameter('k_p', value=4.5),
                                             Parameter('wheel_radius', value=0.0)])
    assert not result.successful
    assert 'wheel_radius' in result.reason and '(0.0, 10.0]' in result.reason
    assert node.get_parameter('k_p').value == 3.0
    assert node.controller is current and node.controller.config.gains.k_p == 3.0

    # out of the descriptor's range, read-only, unknown controller: refused with a reason
    assert not node.set_parameters([Parameter('d_max', value=-1.0)])[0].successful
    sources = node.set_parameters([Parameter('sources', value=['a'])])[0]
    assert not sources.successful and 'read-only' in sources.reason
    bad = node.set_parameters([Parameter('controller', value='pid')])[0]
    assert not bad.successful and 'pid' in bad.reason

    assert node.set_parameters([Parameter('controller', value='direct')])[0].successful
    assert isinstance(node.controller, DirectController)


def _run(exe: str, *ros_args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF')
    return subprocess.run([str(BIN / exe), '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=30)


@pytest.mark.parametrize('exe, ros_args, name, accepted', [
    ('icm_controller', ['-p', 'wheel_radius:=-0.5'], 'wheel_radius', '(0.0, 10.0] m'),
    ('icm_controller', ['--params-file', str(CONFIG), '-p', 'max_steer_rate:=0.0'],
     'max_steer_rate', '(0.0, 10000.0]'),
    ('fake_base', ['-p', 'delay:=-0.01'], 'delay', '[0.0, 10.0]'),
    ('scenario_player', ['-p', 'scenario:=nope'], 'scenario', 'fig8'),
    ('icm_controller', ['-p', 'use_sim_time:=1'], 'use_sim_time', 'BOOL'),   # rclpy's own
    ('teleop_joy', ['-p', 'use_sim_time:=1'], 'use_sim_time', 'BOOL'),
])
def test_executable_refuses_bad_parameter_with_one_stderr_line(exe, ros_args, name, accepted):
    proc = _run(exe, *ros_args)
    assert proc.returncode != 0
    assert 'Traceback' not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{exe}: error: parameter {name}')
    assert accepted in lines[0]


@pytest.mark.parametrize('node_class, name', [(IcmControllerNode, 'icm_controller'),
                                              (FakeBaseNode, 'fake_base')])
def test_the_declared_descriptors_are_the_parameter_table_s(context, node_class, name):
    from cob_icm_controller.core.parameters import NODES
    node = node_class(context=context)
    try:
        for p in NODES[name]:
            d = node.describe_parameter(p.name)
            assert d.description.startswith(p.description), p.name
            assert d.read_only == p.read_only, p.name
            if p.low is not None and isinstance(p.default, float):
                r = d.floating_point_range[0]
                assert (r.from_value, r.to_value) == (p.low, p.high), p.name
            elif p.low is not None and isinstance(p.default, int) \
                    and not isinstance(p.default, bool):
                r = d.integer_range[0]
                assert (r.from_value, r.to_value) == (p.low, p.high), p.name
    finally:
        node.destroy_node()
