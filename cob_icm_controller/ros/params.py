"""ROS parameters of the nodes: declared with descriptors and ranges, turned into core configs.

Every parameter's name, default, unit, range and meaning are declared once, in
``core/parameters.py``; here each is declared to rclpy with a :class:`ParameterDescriptor`
carrying its description, unit and accepted range (``FloatingPointRange`` /
``IntegerRange`` for scalars, the constraint in words for arrays).  Values come from
``config/cob3.yaml`` (``--ros-args --params-file``) or ``-p name:=value``.

Start-up: :func:`declare` declares a node's parameters one by one and turns rclpy's
``InvalidParameterValueException`` / ``InvalidParameterTypeException`` and the core's
``ConfigError`` into one :class:`ParameterError` line naming the parameter and its range.

Runtime changes: :class:`ParameterGuard` validates a proposed change by building the node's
complete settings from the current values with the proposal applied; a failure refuses the
whole change with the reason, a success is applied in one piece after rclpy stored it.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core import parameters
from ..core.base import ConfigError
from ..core.parameters import Param
from .runtime import StartupError


class ParameterError(StartupError, ConfigError):
    """A parameter value is unusable; the message is one line naming it and its range."""


#: one parameter's declaration; the table of every node's parameters is core/parameters.py
Spec = Param


def descriptor(spec: Param) -> ParameterDescriptor:
    """Return the rclpy ParameterDescriptor of a parameter: description, range, read-only."""
    description = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    d = ParameterDescriptor(description=description, read_only=spec.read_only)
    if spec.constraint:
        d.additional_constraints = spec.constraint
    if spec.low is not None:
        if isinstance(spec.default, bool):
            pass
        elif isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=int(spec.low),
                                            to_value=int(spec.high), step=0)]
        elif isinstance(spec.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high),
                                                         step=0.0)]
        else:
            d.additional_constraints = f'each element in {spec.range_text()}'
    return d


# ------------------------------------------------------------------------- the specs
#: the base's geometry and limits: the ``/**`` section of config/cob3.yaml, both nodes
BASE = parameters.BASE
#: icm_controller's parameters (the base's and section ``icm_controller``)
CONTROLLER = parameters.CONTROLLER
#: fake_base's parameters (the base's and section ``fake_base``)
FAKE_BASE = parameters.FAKE_BASE
SCENARIO_PLAYER = parameters.SCENARIO_PLAYER
TELEOP_JOY = parameters.TELEOP_JOY
TELEOP_KEYBOARD = parameters.TELEOP_KEYBOARD
FOXGLOVE_VIEW = parameters.FOXGLOVE_VIEW


# ---------------------------------------------------------------------- declaration
_TYPE_WORDS = {
    Parameter.Type.BOOL: 'a boolean', Parameter.Type.INTEGER: 'an integer',
    Parameter.Type.DOUBLE: 'a floating-point number', Parameter.Type.STRING: 'a string',
    Parameter.Type.BYTE_ARRAY: 'a byte array', Parameter.Type.BOOL_ARRAY: 'a boolean array',
    Parameter.Type.INTEGER_ARRAY: 'an integer array',
    Parameter.Type.DOUBLE_ARRAY: 'an array of floating-point numbers',
    Parameter.Type.STRING_ARRAY: 'a string array', Parameter.Type.NOT_SET: 'not set',
}


def _ros_type(value: Any) -> Parameter.Type:
    return Parameter.Type.from_parameter_value(value)


def plain(value: Any) -> Any:
    """Return a parameter value with arrays (list, tuple, array.array) as lists."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return value
    return list(value)


def _given(node: Node, name: str):
    """Return the override given for ``name`` (params file or -p), or None."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    given = overrides.get(name)
    return None if given is None else given.value


def _type_error(spec: Spec, given: Any) -> ParameterError:
    want = _TYPE_WORDS.get(_ros_type(spec.default), 'another type')
    got = (f'{_TYPE_WORDS.get(_ros_type(given), "another type")} {given!r}'
           if given is not None else 'another type')
    hint = ''
    if isinstance(spec.default, float) and isinstance(given, int) and not isinstance(given, bool):
        hint = f' (write {float(given)!r})'
    elif (isinstance(spec.default, list) and spec.default
          and isinstance(spec.default[0], float) and isinstance(given, list)):
        hint = ' (write every element with a decimal point)'
    return ParameterError(f'parameter {spec.name} must be {want}{hint}, got {got}'
                          f'; accepted: {spec.range_text() or want}')


def _range_error(spec: Spec, value: Any) -> ParameterError:
    return ParameterError(f'parameter {spec.name} = {value!r} is out of range '
                          f'{spec.range_text()}')


def check_value(spec: Spec, value: Any) -> None:
    """Raise ParameterError when an array element is outside the spec's range."""
    if spec.low is None or not isinstance(value, (list, tuple)):
        return
    for element in value:
        if not (isinstance(element, (int, float)) and math.isfinite(element)
                and spec.low <= element <= spec.high):
            raise ParameterError(f'parameter {spec.name}: element {element!r} is out of range '
                                 f'{spec.range_text()}')


def declare(node: Node, specs: Sequence[Spec]) -> dict:
    """Declare every spec on ``node`` and return {name: value}.

    Raises :class:`ParameterError` (one line: the parameter and its accepted range) for the
    first value rclpy refuses (out of range, wrong type).
    """
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except InvalidParameterTypeException:
            raise _type_error(spec, _given(node, spec.name)) from None
        except InvalidParameterValueException as exc:
            given = _given(node, spec.name)
            if given is None:
                match = re.search(r'Invalid parameter value \((.*)\) for parameter', str(exc))
                given = match.group(1) if match else '?'
            raise _range_error(spec, given) from None
        value = plain(param.value)
        check_value(spec, value)
        values[spec.name] = value
    return values


def current_values(node: Node, specs: Sequence[Spec]) -> dict:
    """Return {name: value} of the declared specs as the node holds them now."""
    out = {}
    for spec in specs:
        out[spec.name] = plain(node.get_parameter(spec.name).value)
    return out


def build_or_raise(build: Callable[[dict], Any], values: dict) -> Any:
    """Call ``build(values)``; turn the core's ConfigError / ValueError into ParameterError."""
    try:
        return build(values)
    except ParameterError:
        raise
    except (ConfigError, ValueError, TypeError) as exc:
        raise ParameterError(' '.join(str(exc).split())) from None


def declared_settings(node: Node, specs: Sequence[Spec],
                      build: Callable[[dict], Any]) -> tuple[dict, Any]:
    """Declare the node's parameters; return their values and the settings built from them.

    See :func:`build_or_raise` for the error.
    """
    values = declare(node, specs)
    return values, build_or_raise(build, values)


class ParameterGuard:
    """Validate runtime changes by building the complete settings; apply them in one piece.

    ``build(values) -> settings`` must raise ConfigError/ValueError for an unusable set of
    values; ``apply(settings)`` swaps them in.  A refused change is reported through
    SetParametersResult's reason and nothing of it is applied.
    """

    def __init__(self, node: Node, specs: Sequence[Spec], build: Callable[[dict], Any],
                 apply: Callable[[Any], None]) -> None:
        """Register the on-set (validate) and post-set (apply) callbacks on ``node``."""
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._apply = apply
        self._pending = None
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._commit)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        ours = [p for p in params if p.name in self._specs]
        if not ours:
            return SetParametersResult(successful=True)
        values = current_values(self._node, self._specs.values())
        for p in ours:
            values[p.name] = plain(p.value)
        try:
            for p in ours:
                check_value(self._specs[p.name], values[p.name])
            settings = build_or_raise(self._build, values)
        except ParameterError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = settings
        return SetParametersResult(successful=True)

    def _commit(self, params: list[Parameter]) -> None:
        if self._pending is not None and any(p.name in self._specs for p in params):
            settings, self._pending = self._pending, None
            self._apply(settings)
