"""Controllers: one small interface, several implementations."""

from __future__ import annotations

from .common import Controller, ControllerConfig, RhoControl
from .direct import DirectController
from .gains import SphereGains
from .paper import PaperController
from .sphere import SphereController
from .tempo import TempoController

CONTROLLERS = {
    'paper': PaperController,
    'direct': DirectController,
    'sphere': SphereController,
    'tempo': TempoController,
}


def make_controller(name: str, model, config: ControllerConfig | None = None,
                    dt: float = 0.05) -> Controller:
    """Build the controller called ``name`` ('paper', 'direct', ...)."""
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f'unknown controller {name!r}; choose from '
                         f'{", ".join(sorted(CONTROLLERS))}') from None
    return cls(model, config or ControllerConfig(), dt)


__all__ = ['CONTROLLERS', 'Controller', 'ControllerConfig', 'DirectController',
           'PaperController', 'RhoControl', 'SphereController', 'SphereGains', 'TempoController',
           'make_controller']
