"""Read the ROS parameter file (config/cob3.yaml) into the core's config objects.

The file is an ordinary ROS 2 parameter file: ``/**`` holds what every node shares (the
base's geometry and limits), ``icm_controller`` and ``fake_base`` their own settings.  The
nodes get the values through ROS parameters; ``cob-icm sim`` reads the same file here.
"""

from __future__ import annotations

from dataclasses import fields
import os
from pathlib import Path
import sys

import yaml

from .base import BaseConfig, ConfigError, _check_range
from .controllers.common import ControllerConfig
from .controllers.gains import SphereGains
from .parameters import bounds
from .plant import PlantConfig
from .potential import PotentialGains

PACKAGE = 'cob_icm_controller'
GAIN_NAMES = ('k_p', 'eta', 'r_0', 'a', 'b', 'k_nu', 'v_max', 'virtual_mass')
#: the sphere controller's tuning, as ROS parameters ``sphere_<field>``
SPHERE_NAMES = tuple(f.name for f in fields(SphereGains))


def config_dir() -> Path:
    """Return the directory holding the shipped parameter files.

    Looks in the ament index (a colcon or pip install), then under ``sys.prefix/share``,
    then beside the source tree (a checkout or an editable install).
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:       # noqa: BLE001 - not installed through ament: try the others
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    candidates.append(Path(__file__).resolve().parents[2] / 'config')
    for path in candidates:
        if (path / 'cob3.yaml').is_file():
            return path
    raise ConfigError(f'cannot find {PACKAGE} config/cob3.yaml (looked in '
                      f'{", ".join(str(c) for c in candidates)})')


def resolve_config(name_or_path: str | os.PathLike | None) -> Path:
    """Return the path of a parameter file given by path or by layout name ('cob3')."""
    if name_or_path is None:
        return config_dir() / 'cob3.yaml'
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists():
        if not path.is_file():
            raise ConfigError(f'config file {path} does not exist')
        return path
    shipped = config_dir() / f'{name_or_path}.yaml'
    if not shipped.is_file():
        names = sorted(p.stem for p in config_dir().glob('*.yaml'))
        raise ConfigError(f'unknown layout {name_or_path!r}; choose from {", ".join(names)} '
                          'or give a .yaml path')
    return shipped


def load_params(path: str | os.PathLike | None, node: str) -> dict:
    """Return the parameters of ``node`` from a ROS parameter file (``/**`` merged first)."""
    path = resolve_config(path)
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f'cannot read {path}: {exc}'.splitlines()[0]) from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path} is not a ROS parameter file (no node sections)')
    params: dict = {}
    for section in ('/**', node, '/' + node):
        block = data.get(section) or {}
        params.update((block.get('ros__parameters') or {}) if isinstance(block, dict) else {})
    return params


def number(params: dict, name: str, default=None) -> float:
    """Return parameter ``name`` as a float; ConfigError naming it if it is not a number."""
    value = params.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'parameter {name} must be a number, got {value!r}')
    return float(value)


def base_config(params: dict) -> BaseConfig:
    """Build the base's geometry and limits from parameters."""
    return BaseConfig.from_dict(params)


def controller_config(params: dict) -> ControllerConfig:
    """Build the controller's gains from parameters (defaults where missing)."""
    gains = PotentialGains(**{k: number(params, k) for k in GAIN_NAMES if k in params})
    sphere = SphereGains(**{k: number(params, f'sphere_{k}') for k in SPHERE_NAMES
                            if f'sphere_{k}' in params})
    extra = {k: number(params, k) for k in ('rho_gain', 'rho_accel_max') if k in params}
    return ControllerConfig(gains=gains, sphere=sphere, **extra)


def plant_config(params: dict) -> PlantConfig:
    """Build the wheel-module plant's settings from fake_base parameters."""
    kwargs = {k: number(params, k) for k in ('delay', 'steer_position_gain', 'command_timeout')
              if k in params}
    if 'rate_hz' in params:
        rate = number(params, 'rate_hz')
        _check_range('rate_hz', rate, *bounds('rate_hz', 'fake_base'))
        kwargs['step'] = 1.0 / rate
    return PlantConfig(**kwargs)


def load_all(path: str | os.PathLike | None = None):
    """Return ``(base, controller, plant, controller_params)`` from one parameter file."""
    ctrl = load_params(path, 'icm_controller')
    fake = load_params(path, 'fake_base')
    return base_config(ctrl), controller_config(ctrl), plant_config(fake), ctrl
