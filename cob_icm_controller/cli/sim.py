"""``cob-icm sim`` and ``cob-icm bench``: the closed loop without ROS (controller core + plant)."""

from __future__ import annotations

import sys

from .common import (
    CliError,
    add_run_options,
    count,
    csv_list,
    duration,
    format_metrics,
    natural,
    print_json,
)

ORDER = 10


def cmd_sim(args) -> int:
    """Run the closed loop without ROS and report the section-5 metrics."""
    from ..core.base import ConfigError
    from ..core.config import load_all, number
    from ..core.parameters import default
    from ..core.scenarios import make_scenario
    from ..core.sim import simulate
    try:
        base, ctrl_cfg, plant_cfg, params = load_all(args.config)
        scenario = make_scenario(args.scenario, args.duration, args.seed)
        rate = number(params, 'rate_hz', default('rate_hz'))
        result = simulate(scenario, args.controller, base=base, controller_config=ctrl_cfg,
                          plant_config=plant_cfg, rate_hz=rate, progress=True,
                          guard=args.guard)
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if args.plot:
        from ..plots import plot_sim
        try:
            written = plot_sim(result, args.plot)
        except (OSError, ValueError) as exc:
            raise CliError(f'cannot write figures to {args.plot}: {exc}') from None
        print(f'figures: {", ".join(str(p) for p in written)}', file=sys.stderr)
    if args.json:
        print_json(result.metrics)
    else:
        print(f'{scenario.name} with controller {args.controller}:')
        print(format_metrics(result.metrics))
    return 0


def cmd_bench(args) -> int:
    """Run every controller on every standard scenario and print one table."""
    from ..core.base import ConfigError
    from ..core.bench import format_table, run_bench
    try:
        rows = run_bench(layouts=args.layouts, scenarios=args.scenarios,
                         controllers=args.controllers, random_duration=args.random_duration,
                         seed=args.seed, jobs=args.jobs)
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print_json(rows)
    else:
        print(format_table(rows))
    return 0


def register(sub) -> None:
    """Add ``sim`` and ``bench``."""
    from ..core.bench import DEFAULT_CONTROLLERS
    from ..core.controllers import CONTROLLERS
    from ..core.scenarios import SCENARIOS, STANDARD
    p = sub.add_parser('sim', help='closed loop without ROS: controller core + plant',
                       description='Run a scenario through a controller core and the '
                       'wheel-module plant (no ROS) and print the run\'s metrics.')
    add_run_options(p, SCENARIOS, CONTROLLERS, 'paper')
    p.add_argument('--config', default=None, metavar='FILE',
                   help='parameter file or layout name (default: config/cob3.yaml)')
    p.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    p.add_argument('--plot', metavar='DIR', help='write the paper-style figures into DIR')
    p.add_argument('--guard', action='store_true',
                   help="pass every command through icm_controller's output guard (as "
                        "`demo` does)")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser('bench', help='every controller on every standard scenario, one table',
                       description='Run every controller on every standard scenario (and '
                       'layout) without ROS and print one table of metrics.')
    p.add_argument('--json', action='store_true', help='print one JSON list of metrics')
    p.add_argument('--layouts', type=csv_list(None), default=['cob3'], metavar='LIST',
                   help='comma-separated layouts or .yaml files (default cob3; '
                        'tri3 and hex6 ship too)')
    p.add_argument('--scenarios', type=csv_list(sorted(SCENARIOS)), default=list(STANDARD),
                   metavar='LIST',
                   help=f'comma-separated scenarios (default {",".join(STANDARD)})')
    p.add_argument('--controllers', type=csv_list(sorted(CONTROLLERS)), metavar='LIST',
                   default=list(DEFAULT_CONTROLLERS),
                   help=f'comma-separated controllers (default {",".join(DEFAULT_CONTROLLERS)}; '
                        f'tempo on request)')
    p.add_argument('--random-duration', type=duration, default=7200.0, metavar='S',
                   help="s of the random scenario (default 7200, the paper's 2 h)")
    p.add_argument('--seed', type=natural, default=1, metavar='N',
                   help='seed of the random scenario '
                   '(default 1)')
    p.add_argument('--jobs', type=count, default=None, metavar='N',
                   help='parallel runs (default: cores)')
    p.set_defaults(func=cmd_bench)
