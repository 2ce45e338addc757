"""Helpers for the bag-command tests: synthetic run bags, spin loops, subprocess runs."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable, Sequence

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
SEC = 1_000_000_000


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Spin until condition() holds or the monotonic deadline passes; return condition()."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return condition()
        executor.spin_once(timeout_sec=0.01)
    return True


def run_commands(args: Sequence[str], env: dict[str, str] | None = None,
                 timeout: float = 30.0) -> subprocess.CompletedProcess:
    """Run ``python -m cob_icm_controller.cli ARGS`` and capture its output."""
    return subprocess.run([sys.executable, '-m', 'cob_icm_controller.cli', *args],
                          capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=str(REPO_ROOT))


# --------------------------------------------------------------------------- messages
def time_msg(ns: int) -> Any:
    """Return a builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns) // SEC, nanosec=int(ns) % SEC)


def twist(vx: float, vy: float, w: float) -> Any:
    """Return a geometry_msgs/Twist."""
    from geometry_msgs.msg import Twist
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(w)
    return msg


def vector3(ns: int, xyz: Sequence[float]) -> Any:
    """Return a Vector3Stamped (x = rho, y = phi, z = theta)."""
    from geometry_msgs.msg import Vector3Stamped
    msg = Vector3Stamped()
    msg.header.stamp = time_msg(ns)
    msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in xyz)
    return msg


def trajectory(ns: int, names: Sequence[str], cmd: Any) -> Any:
    """Return the one-point JointTrajectory of a WheelCommand, as wheel_commands carries it."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory()
    msg.header.stamp = time_msg(ns)
    msg.joint_names = list(names)
    point = JointTrajectoryPoint()
    point.positions = np.concatenate([cmd.steer_angle, cmd.drive_angle]).tolist()
    point.velocities = np.concatenate([cmd.steer_rate, cmd.drive_rate]).tolist()
    point.accelerations = np.concatenate([cmd.steer_accel, cmd.drive_accel]).tolist()
    msg.points = [point]
    return msg


def joint_state(ns: int, names: Sequence[str], state: Any) -> Any:
    """Return the JointState of a WheelState."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp = time_msg(ns)
    msg.name = list(names)
    msg.position = np.concatenate([state.steer_angle, state.drive_angle]).tolist()
    msg.velocity = np.concatenate([state.steer_rate, state.drive_rate]).tolist()
    return msg


JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
JOINT_STATE = 'sensor_msgs/msg/JointState'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'


# ----------------------------------------------------------------------- synthetic runs
def write_sim_run(path: Path, duration: float = 4.0) -> Any:
    """Write a bag of a core sim run (fig8): icm_state, icm_target, wheel_commands, ...

    Returns the SimResult.  Controller outputs are stamped at each cycle's time, the
    wheel states one cycle later (when the plant reached them), as a recording would.
    """
    from cob_icm_controller.bag import BagWriter
    from cob_icm_controller.core.base import WheelCommand, WheelState
    from cob_icm_controller.core.config import load_all
    from cob_icm_controller.core.scenarios import make_scenario
    from cob_icm_controller.core.sim import simulate
    base, ctrl_cfg, plant_cfg, params = load_all(None)
    result = simulate(make_scenario('fig8', duration, None), 'paper', base=base,
                      controller_config=ctrl_cfg, plant_config=plant_cfg, rate_hz=20.0)
    log = result.log
    names = list(base.steer_joints) + list(base.drive_joints)
    dt_ns = SEC // 20
    start = 5 * SEC
    with BagWriter(path) as bag:
        bag.add_topic('/icm_state', VECTOR3_STAMPED)
        bag.add_topic('/icm_target', VECTOR3_STAMPED)
        bag.add_topic('/wheel_commands', JOINT_TRAJECTORY)
        bag.add_topic('/joint_states', JOINT_STATE)
        bag.add_topic('/cmd_vel', TWIST)
        n = base.n_wheels
        drive_angle = np.zeros(n)
        for k in range(len(log.t)):
            t = start + k * dt_ns
            cmd = WheelCommand(log.steer_angle_cmd[k], log.steer_rate_cmd[k], np.zeros(n),
                               np.zeros(n), log.drive_rate_cmd[k], np.zeros(n))
            bag.write('/cmd_vel', twist(*_twist(result, k)), t)
            bag.write('/icm_target', vector3(t, log.target_limited[k]), t)
            bag.write('/icm_state', vector3(t, log.icm[k]), t)
            bag.write('/wheel_commands', trajectory(t, names, cmd), t)
            drive_angle = drive_angle + log.drive_rate[k] * 0.05
            state = WheelState(log.steer_angle[k], log.steer_rate[k], drive_angle,
                               log.drive_rate[k])
            bag.write('/joint_states', joint_state(t + dt_ns, names, state), t + dt_ns)
    return result


def _twist(result: Any, k: int) -> np.ndarray:
    """Return the Twist of a sim run's raw target at cycle k."""
    from cob_icm_controller.core.icm import icm_to_twist
    rho, phi, theta = result.log.target[k]
    return icm_to_twist(rho, phi, theta, result.model.d_max)


#: (time s, source, (v_x, v_y, omega)) fed to closed_loop_bag by default: nav drives, the
#: joystick takes over and lets go, then a gap longer than the command timeout
DEFAULT_INPUTS = (
    [(0.0 + 0.1 * i, 'cmd_vel', (0.4, 0.1, 0.3)) for i in range(20)]
    + [(0.55 + 0.1 * i, 'cmd_vel/joy', (0.0, 0.5, -0.6)) for i in range(8)]
    + [(2.0 + 0.1 * i, 'cmd_vel', (-0.3, 0.0, 0.0)) for i in range(5)]
    + [(3.6 + 0.1 * i, 'cmd_vel', (0.0, 0.0, 0.8)) for i in range(6)]
)


def closed_loop_bag(path: Path, duration: float = 5.0,
                    inputs: Sequence[tuple[float, str, Sequence[float]]] = DEFAULT_INPUTS,
                    perturb: Callable[[int, Any], None] | None = None) -> int:
    """Write the bag a lockstep run of icm_controller + fake_base would give; return cycles.

    Written independently of bag.check, by the rules of ros.lockstep: the fake base steps
    the plant every 10 ms and publishes joint_states (the first at t = 0, unadvanced); Twist
    commands published at a step are taken before the controller's cycle at that step; the
    controller cycles every 50 ms of simulated time from t = 50 ms, the first one resetting
    the core from the joint states, and its command reaches the plant before the next step.
    A rest command with the last cycle's stamp ends the recording (shutdown).
    ``perturb(k, msg)`` may alter the k-th recorded wheel_commands message.
    """
    from cob_icm_controller.bag import BagWriter
    from cob_icm_controller.core.base import BaseModel, WheelCommand, WheelState
    from cob_icm_controller.core.config import load_all
    from cob_icm_controller.core.controllers import make_controller
    from cob_icm_controller.core.icm import twist_to_icm
    from cob_icm_controller.core.plant import WheelModulePlant
    base, ctrl_cfg, plant_cfg, params = load_all(None)
    model = BaseModel(base)
    names = list(base.steer_joints) + list(base.drive_joints)
    priority = dict(zip(params['sources'], params['priorities']))
    timeout_ns = int(params['command_timeout'] * 1e9)
    ctrl = make_controller('paper', model, ctrl_cfg, 1.0 / params['rate_hz'])
    n = base.n_wheels
    plant = WheelModulePlant(base, plant_cfg, WheelState.zeros(n))
    step_ns = 10_000_000
    by_step: dict[int, list[tuple[str, Sequence[float]]]] = {}
    for t, source, values in inputs:
        by_step.setdefault(int(round(t * 100)), []).append((source, values))
    fresh: dict[str, tuple[int, np.ndarray]] = {}
    target = None
    cycles = 0
    last_cmd = None
    with BagWriter(path) as bag:
        for topic, type_name in (('/joint_states', JOINT_STATE),
                                 ('/wheel_commands', JOINT_TRAJECTORY),
                                 ('/icm_state', VECTOR3_STAMPED),
                                 ('/icm_target', VECTOR3_STAMPED),
                                 ('/cmd_vel', TWIST), ('/cmd_vel/joy', TWIST),
                                 ('/odom_unrelated', TWIST_STAMPED)):
            bag.add_topic(topic, type_name)
        for k in range(int(round(duration * 100)) + 1):
            t = k * step_ns
            if k:
                plant.advance(step_ns * 1e-9)
            state = plant.state
            bag.write('/joint_states', joint_state(t, names, state), t)
            for source, values in by_step.get(k, []):
                bag.write('/' + source, twist(*values), t)
                fresh[source] = (t, np.array(values, dtype=float))
            if k == 0 or k % 5:
                continue
            if target is None:
                ctrl.reset(state)
                target = np.array([0.0, ctrl.phi, ctrl.theta])
            live = [(priority[s], when, v) for s, (when, v) in fresh.items()
                    if 0 <= t - when < timeout_ns]
            if live:
                _, _, values = max(live, key=lambda e: (e[0], e[1]))
                icm = twist_to_icm(values, model.d_max, target[1], target[2])
                target = np.array([float(icm.rho), float(icm.phi), float(icm.theta)])
            else:
                target = np.array([0.0, target[1], target[2]])
            cmd = ctrl.step(target, state)
            plant.command(cmd)
            msg = trajectory(t, names, cmd)
            if perturb is not None:
                perturb(cycles, msg)
            bag.write('/wheel_commands', msg, t)
            bag.write('/icm_state', vector3(t, ctrl.icm), t)
            bag.write('/icm_target', vector3(t, ctrl.limited_target(target)), t)
            cycles += 1
            last_cmd = (t, cmd)
        t, cmd = last_cmd
        bag.write('/wheel_commands',
                  trajectory(t, names, WheelCommand.rest(cmd.steer_angle, cmd.drive_angle)), t)
    return cycles


def child_env(**extra: str) -> dict[str, str]:
    """Return the environment for a child process of the tests."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env.update(extra)
    return env
