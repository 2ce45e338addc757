"""One declaration per parameter: the core configs, shipped files and docs agree with it."""

from __future__ import annotations

import ast
from dataclasses import fields
import math
from pathlib import Path

import pytest
import yaml

from cob_icm_controller.core import parameters as P
from cob_icm_controller.core.base import BaseConfig, ConfigError
from cob_icm_controller.core.controllers import CONTROLLERS, ControllerConfig, SphereGains
from cob_icm_controller.core.plant import PlantConfig
from cob_icm_controller.core.potential import PotentialGains
from cob_icm_controller.core.scenarios import SCENARIOS

REPO = Path(__file__).resolve().parents[2]

#: (config class, field, parameter name, node): every core field that is a node parameter
CORE_FIELDS = (
    [(BaseConfig, f, f, 'icm_controller') for f in (
        'wheel_radius', 'wheel_offset', 'steer_drive_coupling', 'd_max', 'max_steer_rate',
        'max_steer_accel', 'max_drive_rate', 'max_drive_accel')]
    + [(PotentialGains, f.name, f.name, 'icm_controller') for f in fields(PotentialGains)]
    + [(SphereGains, f.name, f'sphere_{f.name}', 'icm_controller') for f in fields(SphereGains)]
    + [(ControllerConfig, f, f, 'icm_controller') for f in ('rho_gain', 'rho_accel_max')]
    + [(PlantConfig, f, f, 'fake_base') for f in ('delay', 'steer_position_gain',
                                                 'command_timeout')])


@pytest.mark.parametrize('cls, name, param, node', CORE_FIELDS,
                         ids=[f'{c.__name__}.{n}' for c, n, _, _ in CORE_FIELDS])
def test_the_core_configs_take_default_and_range_from_the_table(cls, name, param, node):
    spec = P.spec(param, node)
    assert getattr(cls(), name) == spec.default
    low, high, low_open = P.bounds(param, node)
    extra = {}
    if cls is SphereGains and name == 'influence':
        low = SphereGains().clearance            # also beyond the keep-out radius
    if cls is SphereGains and name == 'clearance':
        extra = {'influence': P.spec('sphere_influence').high}

    def make(value):
        return cls(**{name: value}, **extra)
    make(high)
    with pytest.raises(ConfigError, match=param):
        make(math.nextafter(high, math.inf))
    if low_open:
        make(math.nextafter(low, math.inf))
        with pytest.raises(ConfigError, match=param):
            make(low)
    else:
        make(low)
        with pytest.raises(ConfigError, match=param):
            make(math.nextafter(low, -math.inf))


def test_the_base_layout_defaults_are_the_table_s():
    base = BaseConfig()
    assert [x for x, _ in base.axes] == list(P.default('axes_x'))
    assert [y for _, y in base.axes] == list(P.default('axes_y'))
    assert base.steer_joints == P.default('steer_joints')
    assert base.drive_joints == P.default('drive_joints')
    assert PlantConfig().step == 1.0 / P.default('rate_hz', 'fake_base')


def test_the_word_lists_are_the_registries():
    assert P.spec('controller').constraint == ' | '.join(sorted(CONTROLLERS))
    assert P.spec('scenario', 'scenario_player').constraint == ' | '.join(sorted(SCENARIOS))


def test_every_parameter_is_declared_once_per_node_with_a_description_and_a_valid_default():
    for node, params in P.NODES.items():
        names = [p.name for p in params]
        assert len(names) == len(set(names)), node
        for p in params:
            assert p.description, p.name
            values = p.default if isinstance(p.default, list) else [p.default]
            if p.low is not None:
                for v in values:
                    assert (v > p.low if p.low_open else v >= p.low) and v <= p.high, p.name


def _sections(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    return {key: block['ros__parameters'] for key, block in data.items()}


def _accepted(p: P.Param, value) -> bool:
    if isinstance(p.default, list):
        if not isinstance(value, list):
            return False
        kinds = {type(v) for v in p.default} or {float}
        return all(type(v) in kinds and (p.low is None or p.low <= v <= p.high)
                   for v in value)
    if type(value) is not type(p.default):
        return False
    if p.low is None:
        return True
    return (value > p.low if p.low_open else value >= p.low) and value <= p.high


SHIPPED = sorted((REPO / 'config').glob('*.yaml'))


@pytest.mark.parametrize('path', SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_parameter_file_names_declared_parameters_with_accepted_values(path):
    for section, values in _sections(path).items():
        if section == '/**':
            params = {p.name: p for p in P.BASE}
        else:
            params = {p.name: p for p in P.node_params(section.strip('/'))}
        for name, value in values.items():
            assert name in params, f'{path.name}: {section} has no parameter {name}'
            assert _accepted(params[name], value), f'{path.name}: {name} = {value!r}'


def test_cob3_yaml_holds_the_table_s_defaults():
    sections = _sections(REPO / 'config' / 'cob3.yaml')
    for section, values in sections.items():
        node = 'icm_controller' if section == '/**' else section
        for name, value in values.items():
            assert value == P.spec(name, node).default, f'cob3.yaml: {name} = {value!r}'
    # the shared section holds the base, the controller's every one of its own parameters
    assert set(sections['/**']) == set(P.SHARED)
    own = {p.name for p in P.CONTROLLER} - set(P.SHARED)
    assert set(sections['icm_controller']) == own


def test_docs_parameters_md_is_the_generated_page():
    page = (REPO / 'docs' / 'parameters.md').read_text()
    assert page == P.markdown()
    for params in P.NODES.values():
        for p in params:
            assert f'| `{p.name}` |' in page


def test_the_table_imports_nothing_of_the_package_and_no_rclpy():
    tree = ast.parse(Path(P.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add('.' * node.level + (node.module or ''))
    assert imported <= {'__future__', 'dataclasses', 'math', 'typing'}, imported


def test_the_parameter_file_loader_checks_fake_base_s_rate_against_the_table():
    from cob_icm_controller.core.config import plant_config
    low, high, _ = P.bounds('rate_hz', 'fake_base')
    assert plant_config({'rate_hz': low}).step == 1.0 / low
    assert plant_config({'rate_hz': high}).step == 1.0 / high
    for bad in (math.nextafter(low, 0.0), math.nextafter(high, math.inf)):
        with pytest.raises(ConfigError, match='rate_hz'):
            plant_config({'rate_hz': bad})
