"""The pure-Python fast paths equal the numpy functions and the plain plant integration."""

from collections import deque
import math

from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelCommand, WheelState
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.controllers import ControllerConfig, make_controller
from cob_icm_controller.core.controllers.common import limit_targets
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant
from cob_icm_controller.core.potential import (
    PotentialGains,
    pairwise_sum,
    repulsive_force_scalar,
)
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
import numpy_oracles as oracle

LAYOUTS = {name: load_all(name)[0] for name in ('cob3', 'tri3', 'hex6')}
layouts = st.sampled_from(sorted(LAYOUTS))
angle = st.floats(-math.pi, math.pi)
theta_value = st.floats(-math.pi / 2, math.pi / 2)
rate = st.floats(-5.0, 5.0)
TIGHT = {'rtol': 1e-12, 'atol': 1e-12}
# a closed loop feeds each step's rounding into the next: over 1 200 steps the float path and
# numpy's vector kernels (which differ between CPUs) drift apart by some 1e-12; a wrong
# formula moves a command by far more than this
LOOP = {'rtol': 1e-9, 'atol': 1e-9}


def _same(a, b, tolerance=TIGHT):
    assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), **tolerance)


def _same_command(a: WheelCommand, b: WheelCommand, tolerance=TIGHT):
    for name in ('steer_angle', 'steer_rate', 'steer_accel', 'drive_angle', 'drive_rate',
                 'drive_accel'):
        _same(getattr(a, name), getattr(b, name), tolerance)


# ------------------------------------------------------------------- helpers vs numpy

@given(st.lists(st.floats(-1e6, 1e6), min_size=0, max_size=300))
def test_pairwise_sum_is_numpy_sum_to_the_last_bit(values):
    assert pairwise_sum(values) == np.sum(np.array(values, dtype=float))


@given(angle, theta_value, st.sampled_from([0, 1, 2, 3, 4, 5]), st.floats(0.0, 0.3), layouts)
def test_scalar_repulsion_equals_numpy(phi, theta, point, closeness, layout):
    model = BaseModel(LAYOUTS[layout])
    singular = model.singular_points()
    # also close to (and on) a singular point, where the force is large
    k = point % len(singular)
    x = (1.0 - closeness) * np.array([phi, theta]) + closeness * singular[k] \
        if closeness < 0.25 else singular[k] + closeness * 1e-3
    gains = PotentialGains()
    f = repulsive_force_scalar(float(x[0]), float(x[1]), singular.tolist(), gains)
    _same(f, oracle.repulsive_force(x, singular, gains))


@given(angle, theta_value, rate, rate, layouts)
def test_scalar_steering_equals_numpy(phi, theta, phi_dot, theta_dot, layout):
    model = BaseModel(LAYOUTS[layout])
    xs, ys = model.geometry_lists()
    ux, uy, steer_rate, rho_max = model.icm_steering_lists(phi, theta, phi_dot, theta_dot,
                                                           xs, ys)
    ux_n, uy_n, rate_n, rho_max_n = oracle.icm_steering(model, phi, theta, phi_dot, theta_dot)
    _same(ux, ux_n)
    _same(uy, uy_n)
    finite = np.isfinite(rate_n)
    assert np.array_equal(np.isfinite(steer_rate), finite)
    _same(np.array(steer_rate)[finite], rate_n[finite])
    assert rho_max == pytest.approx(rho_max_n, rel=1e-12)


@given(st.floats(-1.0, 5.0), angle, theta_value, layouts)
def test_scalar_target_limit_equals_numpy(rho, phi, theta, layout):
    model = BaseModel(LAYOUTS[layout])
    ux, uy = model.axis_direction_lists(phi, theta)
    u = model.axis_direction(phi, theta)
    _same(ux, u[..., 0])
    _same(uy, u[..., 1])
    assert model.max_rho_value(phi, theta) == pytest.approx(float(model.max_rho(phi, theta)),
                                                            rel=1e-12)
    ctrl = make_controller('paper', model, ControllerConfig(), 0.05)
    target = [rho, phi, theta]
    _same(ctrl.limited_target(target), limit_targets(model, np.array(target)))


@given(angle, theta_value, st.lists(st.floats(-20.0, 20.0), min_size=6, max_size=6), layouts)
def test_scalar_steer_angles_equal_numpy(phi, theta, current, layout):
    model = BaseModel(LAYOUTS[layout])
    u = model.axis_direction(phi, theta)
    current = np.array(current[:model.n])
    angle_s, sign_s = model.steer_angles_lists(u[:, 0].tolist(), u[:, 1].tolist(),
                                               current.tolist())
    angle_n, sign_n = oracle.steer_angles(model, u, current)
    _same(angle_s, angle_n)
    _same(sign_s, sign_n)


# ------------------------------------------------------------- the paper step

def _random_controllers(layout, phi, theta, phi_dot, theta_dot, rho, last):
    """Return two paper controllers in the same (random) state."""
    model = BaseModel(LAYOUTS[layout])
    n = model.n
    pair = []
    for _ in range(2):
        ctrl = make_controller('paper', model, ControllerConfig(), 0.05)
        ctrl.phi, ctrl.theta, ctrl.phi_dot, ctrl.theta_dot = phi, theta, phi_dot, theta_dot
        ctrl.rho_control.rho = rho
        ctrl.last = WheelCommand(*[np.array(v[:n], dtype=float) for v in last])
        pair.append(ctrl)
    return pair


state_values = st.tuples(layouts, angle, st.floats(-1.5, 1.5), rate, rate, st.floats(0.0, 1.0),
                         st.lists(st.lists(st.floats(-10.0, 10.0), min_size=6, max_size=6),
                                  min_size=6, max_size=6))
targets = st.tuples(st.floats(0.0, 2.0), angle, theta_value)


@given(state_values, st.lists(targets, min_size=1, max_size=6))
@settings(max_examples=150, deadline=None)
def test_paper_step_equals_the_numpy_composition(state, sequence):
    """The float step equals the array composition, over random states and layouts.

    The composition: attractive_force, repulsive_force, icm_steering, steer_angles,
    icm_drive_rates and Controller._command.
    """
    fast, reference = _random_controllers(*state)
    for target in sequence:
        target = np.array(target)
        a = fast.step(target)
        b = oracle.paper_step(reference, target)
        _same_command(a, b)
        _same_command(fast.last, reference.last)
        for name in ('error', 'force', 'velocity'):
            _same(fast.debug[name], reference.debug[name])
        _same(fast.icm, reference.icm)
        assert fast.phi_dot == pytest.approx(reference.phi_dot, rel=1e-12, abs=1e-12)
        assert fast.theta_dot == pytest.approx(reference.theta_dot, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize('controller', ['paper', 'direct'])
@pytest.mark.parametrize('layout', sorted(LAYOUTS))
def test_closed_loop_equals_the_numpy_step(controller, layout):
    base = LAYOUTS[layout]
    model = BaseModel(base)
    scenario = make_scenario('random', 60.0, seed=4)
    runs = []
    for step in (lambda ctrl, target, state: ctrl.step(target, state),
                 lambda ctrl, target, state: oracle.STEPS[controller](ctrl, target)):
        ctrl = make_controller(controller, model, ControllerConfig(), 0.05)
        plant = WheelModulePlant(base, PlantConfig())
        ctrl.reset(plant.state)
        state, commands = plant.state, []
        for k in range(1200):
            cmd = step(ctrl, scenario.target(k * 0.05), state)
            plant.command(cmd)
            state = plant.advance(0.05)
            commands.append(cmd)
        runs.append(commands)
    for a, b in zip(*runs):
        _same_command(a, b, LOOP)


def test_lazy_last_and_debug_behave_like_attributes():
    model = BaseModel(LAYOUTS['cob3'])
    ctrl = make_controller('paper', model, ControllerConfig(), 0.05)
    values = ctrl.step_lists([0.5, 0.3, 0.2])
    last = ctrl.last
    assert last is ctrl.last                         # built once
    for v, name in zip(values, ('steer_angle', 'steer_rate', 'steer_accel', 'drive_angle',
                                'drive_rate', 'drive_accel')):
        assert getattr(last, name).tolist() == v
    assert list(ctrl.debug_values()) == np.concatenate(
        [ctrl.debug['error'], ctrl.debug['force'], ctrl.debug['velocity']]).tolist()
    # assigning a command (as reset and a controller hand-over do) is what the next step uses
    held = WheelCommand.rest(np.full(4, 0.7), np.full(4, 2.0))
    ctrl.last = held
    assert ctrl.last is held
    assert ctrl.last_values()[0] == [0.7] * 4
    ctrl.reset(WheelState(np.full(4, 0.1), np.zeros(4), np.zeros(4), np.zeros(4)))
    assert ctrl.last.steer_angle.tolist() == [0.1] * 4


# ----------------------------------------------------------------------- the plant

class ReferencePlant:
    """The plant integrated the plain way: one step at a time, every motor in turn."""

    def __init__(self, base: BaseConfig, config: PlantConfig) -> None:
        """Start at rest with the plant's own initial state."""
        n = base.n_wheels
        self.n, self.base, self.config = n, base, config
        self.position = [0.0] * (2 * n)
        self.rate = [0.0] * (2 * n)
        self.rate_max = [base.max_steer_rate] * n + [base.max_drive_rate] * n
        self.accel_max = [base.max_steer_accel] * n + [base.max_drive_accel] * n
        self.time, self.pending, self.active = 0.0, deque(), None
        self.active_since, self.last_command = 0.0, -math.inf
        self.steps = self.clipped_steps = 0

    def command(self, cmd: WheelCommand) -> None:
        segment = tuple(np.concatenate([a, b]).tolist() for a, b in (
            (cmd.steer_angle, cmd.drive_angle), (cmd.steer_rate, cmd.drive_rate),
            (cmd.steer_accel, cmd.drive_accel)))
        self.pending.append((self.time + self.config.delay, segment))
        self.last_command = self.time

    def advance(self, duration: float) -> None:
        end = self.time + duration
        while self.time < end - 1e-12:
            while self.pending and self.pending[0][0] <= self.time + 1e-12:
                _, self.active = self.pending.popleft()
                self.active_since = self.time
            t_next = min(end, self.time + self.config.step)
            if self.pending and self.pending[0][0] < t_next - 1e-12:
                t_next = self.pending[0][0]
            self.integrate(t_next - self.time)
            self.time = t_next

    def integrate(self, h: float) -> None:
        if h <= 0.0:
            return
        n = self.n
        stopped = (self.active is None
                   or self.time - self.last_command > self.config.command_timeout)
        tau0 = self.time - self.active_since
        clipped = False
        for i in range(2 * n):
            if stopped:
                demand = 0.0
            else:
                angle, rates, accel = self.active
                demand = rates[i] + accel[i] * (tau0 + h)
                if i < n:
                    ref = angle[i] + (rates[i] + 0.5 * accel[i] * tau0) * tau0
                    demand += self.config.steer_position_gain * (ref - self.position[i])
            limit = self.rate_max[i]
            if abs(demand) > limit:
                demand, clipped = math.copysign(limit, demand), True
            reach = self.accel_max[i] * h
            change = demand - self.rate[i]
            if abs(change) > reach:
                clipped = clipped or abs(change) > reach * (1.0 + 1e-9)
                change = math.copysign(reach, change)
            r1 = self.rate[i] + change
            self.position[i] += 0.5 * (self.rate[i] + r1) * h
            self.rate[i] = r1
        self.steps += 1
        self.clipped_steps += clipped


wild = st.floats(-300.0, 300.0)
plant_events = st.lists(
    st.tuples(st.booleans(),                                       # command or not
              st.lists(wild, min_size=36, max_size=36),            # 6 x up to 6 wheels
              st.sampled_from([0.05, 0.01, 0.0037, 0.2, 0.7])),     # then advance
    min_size=1, max_size=25)


@given(layouts, plant_events, st.sampled_from([0.0, 0.01, 0.013]),
       st.sampled_from([0.002, 0.007, 0.01, 0.025]), st.sampled_from([0.5, 0.05, 0.12]),
       st.sampled_from([1.0, 1e-3]))
@settings(max_examples=120, deadline=None)
def test_plant_equals_the_plain_step_by_step_integration(layout, events, delay, step,
                                                         timeout, scale):
    """Random commands (beyond the limits: clipping), pauses beyond the timeout (braking)."""
    base = LAYOUTS[layout]
    config = PlantConfig(delay=delay, step=step, command_timeout=timeout)
    plant, reference = WheelModulePlant(base, config), ReferencePlant(base, config)
    n = base.n_wheels
    for give, values, duration in events:
        if give:
            v = np.array(values).reshape(6, 6)[:, :n] * scale
            cmd = WheelCommand(*v)
            plant.command(cmd)
            reference.command(cmd)
        state = plant.advance(duration)
        reference.advance(duration)
        _same(np.concatenate([state.steer_angle, state.drive_angle]), reference.position)
        _same(np.concatenate([state.steer_rate, state.drive_rate]), reference.rate)
        assert plant.time == reference.time
        assert plant.steps == reference.steps
        assert plant.clipped_steps == reference.clipped_steps


def test_plant_list_interface_matches_the_arrays():
    base = LAYOUTS['tri3']
    a, b = WheelModulePlant(base), WheelModulePlant(base)
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = rng.uniform(-5.0, 5.0, (6, 3))
        a.command(WheelCommand(*v))
        b.command_values(*v.tolist())
        state = a.advance(0.05)
        values = b.advance_values(0.05)
        for got, want in zip(values, (state.steer_angle, state.steer_rate, state.drive_angle,
                                      state.drive_rate)):
            assert got == want.tolist()
    with pytest.raises(ValueError):
        b.command_values([math.nan, 0.0, 0.0], *[[0.0] * 3] * 5)


# ------------------------------------------------------------------------- the sim

@pytest.mark.parametrize('controller', ['paper', 'direct'])
def test_sim_fast_loop_logs_what_the_public_interface_gives(controller):
    """Simulate's list loop against ctrl.step / plant.command / plant.advance row by row."""
    scenario = make_scenario('random', 30.0, seed=2)
    log = simulate(scenario, controller).log
    base = BaseConfig()
    model = BaseModel(base)
    ctrl = make_controller(controller, model, ControllerConfig(), 0.05)
    plant = WheelModulePlant(base, PlantConfig())
    ctrl.reset(plant.state)
    state = plant.state
    for k in range(len(log.t)):
        cmd = ctrl.step(log.target[k], state)
        plant.command(cmd)
        state = plant.advance(0.05)
        for got, want in ((log.steer_angle_cmd, cmd.steer_angle),
                          (log.steer_rate_cmd, cmd.steer_rate),
                          (log.drive_rate_cmd, cmd.drive_rate),
                          (log.steer_angle, state.steer_angle),
                          (log.steer_rate, state.steer_rate),
                          (log.drive_rate, state.drive_rate), (log.icm, ctrl.icm),
                          (log.error, ctrl.debug['error']), (log.force, ctrl.debug['force']),
                          (log.velocity, ctrl.debug['velocity'])):
            assert got[k].tolist() == np.asarray(want, dtype=float).tolist()
