"""icm_controller's settings: its parameter values, validated by the core, in one object.

A parameter change builds new settings the same way (see
:class:`~cob_icm_controller.ros.params.ParameterGuard`); a value the core refuses raises
:class:`~cob_icm_controller.core.base.ConfigError` with the reason, and the change is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from rclpy.validate_topic_name import validate_topic_name

from ..core.base import BaseConfig, BaseModel, ConfigError
from ..core.config import base_config, controller_config
from ..core.controllers import Controller, ControllerConfig, make_controller
from ..core.guard import check_loop_stability


@dataclass(frozen=True)
class ControllerSettings:
    """Everything the node needs from its parameters, validated by the core."""

    base: BaseConfig
    model: BaseModel
    controller_config: ControllerConfig
    controller: str
    rate_hz: float                      # Hz
    command_timeout: float              # s
    feedback_timeout: float             # s
    sources: tuple[str, ...]
    priorities: tuple[int, ...]

    def make_controller(self) -> Controller:
        """Return a fresh controller core for these settings."""
        return make_controller(self.controller, self.model, self.controller_config,
                               1.0 / self.rate_hz)


def build_settings(values: dict) -> ControllerSettings:
    """Build and validate the settings from parameter values (raises ConfigError/ValueError)."""
    base = base_config(values)
    model = BaseModel(base)
    ctrl_cfg = controller_config(values)
    rate = float(values['rate_hz'])
    if not (math.isfinite(rate) and rate > 0.0):
        raise ConfigError(f'parameter rate_hz = {rate!r} must be positive')
    name = str(values['controller'])
    try:
        make_controller(name, model, ctrl_cfg, 1.0 / rate)
    except ValueError as exc:
        raise ConfigError(f'parameter controller: {exc}') from None
    check_loop_stability(name, ctrl_cfg.gains, 1.0 / rate)
    sources = tuple(str(s) for s in values['sources'])
    priorities = tuple(int(p) for p in values['priorities'])
    if not sources:
        raise ConfigError('parameter sources: at least one Twist source is needed')
    if len(sources) != len(priorities):
        raise ConfigError(f'parameters sources and priorities must have the same length '
                          f'({len(sources)} sources, {len(priorities)} priorities)')
    if len(set(sources)) != len(sources):
        raise ConfigError('parameter sources: topic names must be unique')
    for topic in sources:
        try:
            validate_topic_name(topic)
        except Exception as exc:    # noqa: BLE001 - rclpy's InvalidTopicNameException
            raise ConfigError(f'parameter sources: {topic!r} is not a valid topic name '
                              f'({" ".join(str(exc).split())})') from None
    return ControllerSettings(
        base=base, model=model, controller_config=ctrl_cfg, controller=name, rate_hz=rate,
        command_timeout=float(values['command_timeout']),
        feedback_timeout=float(values['feedback_timeout']),
        sources=sources, priorities=priorities)
