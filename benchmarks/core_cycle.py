"""Cost of one control cycle of the core, per controller and wheel count.

Run: ./run python benchmarks/core_cycle.py [--controllers a,b] [--wheels 4,8] [--cpu]
[--sphere-points N]
Prints the median and p99 (us) of one controller step, measured on a random-target run of
each controller for N = 4, 8, 16 and 64 wheels (on an ellipse, Care-O-bot 3 modules), and
the plant's integration of one 50 ms cycle, all in one run.  ``--cpu`` times the thread's
CPU time instead of the wall clock: on a shared machine a wall-clock p99 is mostly the
time the process waited for a core.  ``--sphere-points`` sets the sphere controller's
trajectory points per command (its default otherwise).
"""

import argparse
import dataclasses
import math
import time

import numpy as np

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers import CONTROLLERS, ControllerConfig, make_controller
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant
from cob_icm_controller.core.scenarios import make_scenario


def layout(n: int) -> BaseConfig:
    """Return n modules on a 0.235 m x 0.185 m ellipse (n = 4 is Care-O-bot 3's rectangle)."""
    if n == 4:
        return BaseConfig()
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False) + math.pi / n
    return BaseConfig(axes=tuple((0.3 * math.cos(a), 0.24 * math.sin(a)) for a in angles))


def measure(name: str, base: BaseConfig, cycles: int = 1500, clock=time.perf_counter,
            config: ControllerConfig | None = None):
    """Return per-cycle controller and plant times (us) over a random run."""
    model = BaseModel(base)
    ctrl = make_controller(name, model, config or ControllerConfig(), 0.05)
    plant = WheelModulePlant(base, PlantConfig())
    ctrl.reset(plant.state)
    scenario = make_scenario('random', cycles * 0.05, seed=1)
    t_ctrl, t_plant = [], []
    state = plant.state
    step = ctrl.step
    for k in range(cycles):
        target = scenario.target(k * 0.05)
        t0 = clock()
        cmd = step(target, state)
        t1 = clock()
        plant.command(cmd)
        state = plant.advance(0.05)
        t2 = clock()
        t_ctrl.append(t1 - t0)
        t_plant.append(t2 - t1)
    return np.array(t_ctrl) * 1e6, np.array(t_plant) * 1e6


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controllers', default=','.join(sorted(CONTROLLERS)))
    parser.add_argument('--wheels', default='4,8,16,64')
    parser.add_argument('--cpu', action='store_true', help="time the thread's CPU time")
    parser.add_argument('--sphere-points', type=int, default=None,
                        help='trajectory points per sphere command')
    args = parser.parse_args()
    config = ControllerConfig()
    if args.sphere_points is not None:
        config = dataclasses.replace(config, sphere=dataclasses.replace(
            config.sphere, points=args.sphere_points))
    clock = time.thread_time if args.cpu else time.perf_counter
    names = [c for c in args.controllers.split(',') if c]
    wheels = [int(n) for n in args.wheels.split(',') if n]
    print(f'{"controller":<10}{"wheels":>7}{"step median us":>16}{"step p99 us":>13}'
          f'{"plant median us":>17}{"vs paper N=4":>14}')
    reference = None
    for name in names:
        for n in wheels:
            ctrl, plant = measure(name, layout(n), clock=clock, config=config)
            med = float(np.median(ctrl))
            if name == 'paper' and n == 4:
                reference = med
            ratio = f'{med / reference:.2f}x' if reference else '—'
            print(f'{name:<10}{n:>7}{med:>16.0f}{np.percentile(ctrl, 99):>13.0f}'
                  f'{np.median(plant):>17.0f}{ratio:>14}')


if __name__ == '__main__':
    main()
