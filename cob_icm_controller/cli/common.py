"""What every ``cob-icm`` subcommand module shares: the error type, argument types, output.

Nothing here imports another module of this package but ``errors``: each subcommand module
imports this one and the layers below (core, ros, bag), never another subcommand module.
"""

from __future__ import annotations

import argparse
import json
import math

from ..errors import CliError  # noqa: F401 - the subcommand modules take it from here


def float_arg(text: str) -> float:
    """Return a float (argparse type)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None


def positive(text: str) -> float:
    """Return a positive finite float (argparse type)."""
    value = float_arg(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'must be a positive number, got {text!r}')
    return value


def non_negative(text: str) -> float:
    """Return a finite float >= 0 (argparse type)."""
    value = float_arg(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f'must be a number >= 0, got {text!r}')
    return value


#: the longest run a command accepts (s): 11.6 days of simulated time
MAX_DURATION = 1e6


def duration(text: str) -> float:
    """Return a run length in s, positive and at most MAX_DURATION (argparse type)."""
    value = positive(text)
    if value > MAX_DURATION:
        raise argparse.ArgumentTypeError(f'at most {MAX_DURATION:g} s, got {text!r}')
    return value


def _integer(text: str, low: int) -> int:
    """Return an integer >= ``low`` (the argparse types below)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < low:
        raise argparse.ArgumentTypeError(f'must be >= {low}, got {text!r}')
    return value


def natural(text: str) -> int:
    """Return an integer >= 0 (argparse type)."""
    return _integer(text, 0)


def port(text: str) -> int:
    """Parse a TCP port number (0-65535)."""
    value = natural(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f'a port is at most 65535, got {text!r}')
    return value


def count(text: str) -> int:
    """Return an integer >= 1 (argparse type)."""
    return _integer(text, 1)


def add_run_options(parser: argparse.ArgumentParser, scenarios, controllers,
                    controller_default: str | None = None) -> None:
    """Add the options that choose a run: --scenario, --duration, --seed, --controller.

    ``scenarios`` and ``controllers`` are the names to choose from; a ``controller_default``
    of None leaves the choice to the parameter file.
    """
    parser.add_argument('--scenario', default='fig8', choices=sorted(scenarios),
                        help='scenario (default fig8)')
    parser.add_argument('--duration', type=duration, metavar='S',
                        help='scenario length in s (default: the scenario\'s)')
    parser.add_argument('--seed', type=natural, default=None, metavar='N',
                        help='seed of the random scenarios (default 1)')
    default_text = f' {controller_default}' if controller_default else ": the parameter file's"
    parser.add_argument('--controller', default=controller_default, choices=sorted(controllers),
                        help=f'controller core (default{default_text})')


def _json_default(value):
    if hasattr(value, 'item'):
        return value.item()
    raise TypeError(f'not JSON serialisable: {value!r}')


def json_text(obj, indent: int | None = None) -> str:
    """Return one JSON document (numpy scalars as numbers, NaN and inf as null)."""
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if hasattr(v, 'item'):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v
    return json.dumps(clean(obj), default=_json_default, indent=indent)


def print_json(obj) -> None:
    """Print one JSON document on stdout (NaN and inf become null)."""
    print(json_text(obj), flush=True)


METRIC_ORDER = ('controller', 'scenario', 'seed', 'sim_time', 'wall_time', 'cycles',
                'max_steer_rate', 'p99_steer_rate', 'steer_rate_limit', 'steer_rate_violations',
                'drive_rate_violations', 'min_icm_wheel_distance', 'max_slip', 'rms_slip',
                'mean_settle_time', 'unsettled_targets', 'rms_twist_error')


def format_metrics(metrics: dict) -> str:
    """Return the metrics as aligned 'name  value' lines."""
    lines = []
    keys = [k for k in METRIC_ORDER if k in metrics] + \
        [k for k in metrics if k not in METRIC_ORDER]
    for key in keys:
        value = metrics[key]
        text = f'{value:.4g}' if isinstance(value, float) else str(value)
        lines.append(f'  {key:<24} {text}')
    return '\n'.join(lines)


def csv_list(choices):
    """Return an argparse type: a comma-separated list, each item one of ``choices``."""
    def parse(text: str):
        items = [t for t in text.split(',') if t]
        bad = [t for t in items if choices is not None and t not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f'unknown {", ".join(bad) or "(empty)"}; choose from {", ".join(choices)}')
        return items
    return parse



class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse's hook
        self.exit(2, f'{self.prog}: error: {message}\n')
