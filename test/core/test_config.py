"""config/cob3.yaml and the code's defaults say the same thing."""

import pytest
import yaml

from cob_icm_controller.core.base import BaseConfig, ConfigError
from cob_icm_controller.core.config import config_dir, load_all, load_params, resolve_config
from cob_icm_controller.core.controllers import ControllerConfig
from cob_icm_controller.core.plant import PlantConfig


def test_cob3_yaml_matches_code_defaults():
    base, ctrl, plant, params = load_all()
    assert base == BaseConfig()
    assert ctrl == ControllerConfig()
    assert plant == PlantConfig()
    assert params['rate_hz'] == 20.0
    assert params['sources'] == ['cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel']


def test_yaml_is_a_ros_parameter_file():
    data = yaml.safe_load((config_dir() / 'cob3.yaml').read_text())
    for node in ('/**', 'icm_controller', 'fake_base'):
        assert 'ros__parameters' in data[node]


def test_unknown_layout_is_refused():
    with pytest.raises(ConfigError, match='unknown layout'):
        resolve_config('no_such_base')


def test_bad_value_in_file_names_parameter(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    wheel_radius: -1.0\n')
    with pytest.raises(ConfigError, match='wheel_radius'):
        load_all(bad)


def test_not_a_parameter_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('- just\n- a list\n')
    with pytest.raises(ConfigError, match='not a ROS parameter file'):
        load_params(bad, 'icm_controller')
