"""Between processes: a frozen controller, a second controller, signals, a foreign or
missing /clock, a flood of huge JointStates.  icm_controller and fake_base run from their
console scripts; this test's process drives, watches and misbehaves.  Own ROS_DOMAIN_ID,
discovery on localhost only.
"""

from __future__ import annotations

import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.core.base import BaseConfig
from cob_icm_controller.core.guard import DEFAULT_LAG
from cob_icm_controller.ros import convert
from ros_testlib import CONFIG, domain_tap, output, wait_for

pytestmark = pytest.mark.multiprocess
BASE = BaseConfig()
ERROR = DiagnosticStatus.ERROR
PARAMS = ('--ros-args', '--params-file', str(CONFIG))


@pytest.fixture
def watch(domain):
    """Yield (executor, tap) watching commands, joint states and diagnostics (wall clock)."""
    with domain_tap(domain, {'wheel_commands': JointTrajectory, 'joint_states': JointState,
                             'diagnostics': DiagnosticArray}) as (_, executor, tap):
        yield executor, tap


def spin_for(executor, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def drive_rates(msg: JointTrajectory) -> np.ndarray:
    return np.array(msg.points[0].velocities[4:])


def statuses(tap, name: str):
    """Return (wall ns, level, message, values) of every status called ``name``."""
    out = []
    for t, msg in zip(tap.log_ns['diagnostics'], tap.got['diagnostics']):
        for status in msg.status:
            if status.name == name:
                out.append((t, status.level, status.message,
                            {kv.key: kv.value for kv in status.values}))
    return out


def moving(executor, tap, speed: float = 5.0) -> None:
    """Wait until the base drives faster than ``speed`` and its joint_states reach this
    process (each endpoint is matched on its own: the base's may reach the tap seconds
    after the controller's commands do).
    """
    wait_for(executor, lambda: tap.got['wheel_commands']
             and np.max(np.abs(drive_rates(tap.got['wheel_commands'][-1]))) > speed,
             timeout=30.0, what=f'drive rates above {speed} rad/s')
    if 'joint_states' in tap.got:
        count = len(tap.got['joint_states'])
        wait_for(executor, lambda: len(tap.got['joint_states']) > count + 5, timeout=30.0,
                 what='joint_states reaching this process')


#: ns before a command in which the base's states are its candidates (steps_from_measured)
WINDOW_NS = 250_000_000


def steps_from_measured(executor, tap, start: int, joints: slice, first_state: int = 0,
                        by_stamp: bool = True, keep=None) -> float:
    """Return the largest difference of the commands from ``start`` on from the wheel states.

    The controller held each command against the joint_states it had received when its
    cycle ran.  ``by_stamp``: the base stamps each joint_states when it publishes it and
    the controller stamps each command with its cycle's time, both on the system clock;
    the candidates for a command stamped t are the states stamped within the 250 ms before
    t (five controller periods: under load a state can reach the controller more than
    100 ms after its stamp, and while the base accelerates a command held against it is
    then rad/s from the newer ones).  What these cases catch is several rad/s from every
    state in the window (a belief of 8 rad/s against wheels at rest), so it is not hidden.
    This process's receive times would mislead there: the two streams reach it
    with different delays, joint_states by up to seconds under load, so it first waits
    until the states have caught up with the last command.  A command with no state in
    its 250 ms (the base starved for longer) had no fresh measurement, and the guard held
    it to the previous command instead: it is left out here, and at most a fifth of them
    may be.  Without ``by_stamp`` (the stamps are not comparable: a foreign /clock) the
    candidates are the last five joint_states (50 ms of the base's output) this process
    received before the command.  The closest candidate counts.  Only joint_states from
    ``first_state`` on are candidates (a restarted base's, not the dead one's), and of
    those the ones ``keep(msg)`` is true for (default: all); ``joints`` picks the steering
    or drive rates.
    """
    commands = tap.got['wheel_commands'][start:]

    def kept():
        return [m for m in tap.got['joint_states'][first_state:] if keep is None or keep(m)]
    if by_stamp:
        last = convert.stamp_ns(commands[-1].header.stamp)
        wait_for(executor, lambda: any(convert.stamp_ns(m.header.stamp) >= last
                                       for m in kept()[-20:]),
                 timeout=10.0, what='joint_states up to the last command')
    got = kept()
    if by_stamp:
        js_t = np.array([convert.stamp_ns(m.header.stamp) for m in got])
        cmd_t = [convert.stamp_ns(m.header.stamp) for m in commands]
    else:
        js_t = np.array([t for t, m in zip(tap.log_ns['joint_states'][first_state:],
                                           tap.got['joint_states'][first_state:])
                         if keep is None or keep(m)])
        cmd_t = tap.log_ns['wheel_commands'][start:]
    order = np.argsort(js_t, kind='stable')
    js_t = js_t[order]
    states = [np.array(got[i].velocity)[joints] for i in order]
    worst, unmeasured = 0.0, 0
    for t, msg in zip(cmd_t, commands):
        rates = np.array(msg.points[0].velocities)[joints]
        hi = int(np.searchsorted(js_t, t, 'right'))
        lo = int(np.searchsorted(js_t, t - WINDOW_NS)) if by_stamp else max(0, hi - 5)
        if hi == lo:
            unmeasured += 1
            continue
        worst = max(worst, min(float(np.max(np.abs(rates - states[i]))) for i in range(lo, hi)))
    assert unmeasured <= len(commands) / 5, \
        f'{unmeasured} of {len(commands)} commands without joint_states in the 250 ms before'
    return worst


def first_stamped_after(msgs, t_ns: int) -> int:
    """Return the index of the first message in ``msgs`` stamped after ``t_ns``."""
    return next(i for i, m in enumerate(msgs) if convert.stamp_ns(m.header.stamp) > t_ns)


STEER, DRIVE = slice(0, 4), slice(4, 8)


def test_a_frozen_controller_resumes_from_the_braked_wheels_not_its_belief(watch, processes):
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.6, 0.0, 0.4))   # a turn
    moving(executor, tap)
    spin_for(executor, 0.5)
    os.kill(controller.pid, signal.SIGSTOP)
    spin_for(executor, 1.5)                      # the base's watchdog brakes the wheels
    # at rest before the controller comes back (this process may receive the base's
    # joint_states late under load: wait for the braked ones)
    wait_for(executor, lambda: np.max(np.abs(tap.got['joint_states'][-1].velocity[4:])) < 1e-6,
             timeout=10.0, what='the braked wheels')
    resumed_ns = time.time_ns()
    os.kill(controller.pid, signal.SIGCONT)
    wait_for(executor, lambda: convert.stamp_ns(tap.got['wheel_commands'][-1].header.stamp)
             > resumed_ns, timeout=10.0, what='a command after the resume')
    n = first_stamped_after(tap.got['wheel_commands'], resumed_ns)
    wait_for(executor, lambda: len(tap.got['wheel_commands']) > n + 20, timeout=10.0,
             what='20 commands after the resume')
    # every command after the resume: within the acceleration limits of the measured
    # wheel states
    reach = BASE.max_drive_accel * (0.05 + DEFAULT_LAG) + 0.5
    worst = steps_from_measured(executor, tap, n, DRIVE)
    worst_steer = steps_from_measured(executor, tap, n, STEER)
    assert worst_steer <= BASE.max_steer_accel * (0.05 + DEFAULT_LAG) + 2.5
    first = drive_rates(tap.got['wheel_commands'][n])
    print(f'first command after the resume {np.max(np.abs(first)):.3f} rad/s; largest step '
          f'from the measured drive rates {worst:.3f} rad/s, steering {worst_steer:.3f} rad/s')
    assert np.max(np.abs(first)) <= reach
    assert worst <= reach
    wait_for(executor, lambda: any(int(v['restarts']) >= 1 for *_, v in
                                   statuses(tap, '/icm_controller: ICM control')),
             timeout=5.0, what='a restart counted in the diagnostics')
    assert 'Traceback' not in output(controller)


def test_a_second_controller_is_an_error_within_seconds(watch, processes):
    executor, tap = watch
    processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    wait_for(executor, lambda: statuses(tap, '/icm_controller: ICM control'), timeout=30.0,
             what="the first controller's diagnostics")
    second = processes('icm_controller', *PARAMS, '-r', '__node:=icm_controller_b')
    wait_for(executor, lambda: tap.count_publishers('wheel_commands') == 2, timeout=30.0,
             what='two publishers on wheel_commands')
    t0 = time.monotonic_ns()
    wait_for(executor, lambda: any(
        level == ERROR and 'another controller' in message for t, level, message, _ in
        statuses(tap, '/icm_controller: ICM control') if t >= t0 - 1e9), timeout=5.0,
        what='the first controller at ERROR')
    delay = (time.monotonic_ns() - t0) * 1e-9
    print(f'ERROR {delay:.3f} s after the second publisher was on the graph')
    # the controller looks at the graph four times a second; when it learns of the second
    # publisher is up to DDS discovery in its own process, whose announcements, when one is
    # lost on a loaded machine, come again some seconds later (2.6 s seen): usually well
    # under a second, and never the controller waiting for its next cycle or the base's
    assert delay < 3.5
    wait_for(executor, lambda: any(level == ERROR for _, level, _, _ in
                                   statuses(tap, '/icm_controller_b: ICM control')),
             timeout=5.0, what='the second controller at ERROR too')
    assert 'another controller drives this base' in output(second)
    # the base follows one of them and says so, naming both
    base_status = []
    tap.create_subscription(DiagnosticArray, '/fake_base/diagnostics',
                            lambda m: base_status.extend(m.status), 10)
    wait_for(executor, lambda: any(st.level == ERROR for st in base_status), timeout=5.0,
             what='fake_base at ERROR')
    status = next(st for st in base_status if st.level == ERROR)
    values = {kv.key: kv.value for kv in status.values}
    print(f'fake_base: {status.name}: {status.message}')
    assert status.name == '/fake_base: wheel modules'
    assert '/icm_controller@' in status.message and '/icm_controller_b' in status.message
    assert int(values['second_source_refused']) > 0


def test_signals_during_the_ramp_still_end_in_rest(watch, processes):
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    drive = tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.6, 0.0, 0.0))
    moving(executor, tap)
    tap.destroy_timer(drive)
    n = len(tap.got['wheel_commands'])
    controller.send_signal(signal.SIGHUP)         # its terminal closed: stop as on Ctrl-C
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        spin_for(executor, 0.08)
        controller.send_signal(sig)
    wait_for(executor, lambda: controller.poll() is not None, timeout=10.0,
             what='the controller to exit')
    spin_for(executor, 0.2)
    text = output(controller)
    assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text
    assert controller.returncode == 0, text
    ramp = tap.got['wheel_commands'][n:]
    assert len(ramp) > 3                                   # the ramp ran through
    assert list(ramp[-1].points[0].velocities) == [0.0] * 8


def wait_for_rclpy_loaded(proc, timeout: float = 30.0) -> None:
    """Wait until the process has loaded rclpy's extension (after the package's first import).

    Before the package is imported a signal meets the interpreter itself, which no program
    can guard (a KeyboardInterrupt in its own imports); from the package's first import on
    the node notes it, and rclpy is imported after that.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f'/proc/{proc.pid}/maps') as maps:
                if '_rclpy_pybind11' in maps.read():
                    return
        except FileNotFoundError:
            raise AssertionError(f'the process ended first: {output(proc)}') from None
        time.sleep(0.005)
    raise AssertionError('rclpy never loaded')


@pytest.mark.parametrize('after, signum', [(0.0, signal.SIGINT), (0.2, signal.SIGHUP),
                                           (0.5, signal.SIGTERM)])
def test_a_signal_during_start_up_ends_the_node_without_a_traceback(domain, processes,
                                                                    after, signum):
    for exe in ('icm_controller', 'fake_base'):
        proc = processes(exe, *PARAMS)
        wait_for_rclpy_loaded(proc)
        time.sleep(after)          # the moment of the signal is the test's parameter
        proc.send_signal(signum)
        proc.wait(timeout=20.0)
        text = output(proc)
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text
        assert proc.returncode == 0, text


def test_a_foreign_clock_and_a_missing_clock_are_said_within_two_seconds(watch, processes):
    executor, tap = watch
    sim = ('-p', 'use_sim_time:=true')
    controller = processes('icm_controller', *PARAMS, *sim)
    # no /clock at all: the cycle timer never fires, the watch still speaks
    wait_for(executor, lambda: 'controller at' in output(controller), timeout=20.0,
             what='the controller up')
    t0 = time.monotonic()
    wait_for(executor, lambda: 'has not advanced' in output(controller), timeout=5.0,
             what='the missing /clock said')
    print(f'missing /clock said {time.monotonic() - t0:.3f} s after the node was up')
    assert time.monotonic() - t0 < 2.0
    # the diagnostics say it too, once they reach this process at all (discovery of a new
    # process takes seconds on a loaded machine; the time to say it is the log's, above)
    wait_for(executor, lambda: statuses(tap, '/icm_controller: ICM control'), timeout=20.0,
             what='diagnostics from the controller')
    wait_for(executor, lambda: any(level == ERROR and 'not advanced' in message for
                                   _, level, message, _ in
                                   statuses(tap, '/icm_controller: ICM control')),
             timeout=2.0, what='diagnostics about the missing /clock')
    processes('fake_base', *PARAMS, '-p', 'publish_clock:=true')
    wait_for(executor, lambda: 'cleared' in output(controller), timeout=10.0,
             what='the /clock problem cleared')
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.6, 0.0, 0.3))
    moving(executor, tap)
    n = len(tap.got['wheel_commands'])
    foreign = tap.create_publisher(Clock, '/clock', 10)
    # the time to say it is counted from when the controller can hear the foreign clock
    wait_for(executor, lambda: foreign.get_subscription_count() >= 1, timeout=20.0,
             what='the controller subscribed to the foreign /clock')
    t1 = time.monotonic()
    timer = tap.create_timer(0.1, lambda: foreign.publish(Clock()))
    wait_for(executor, lambda: 'publishers on /clock' in output(controller)
             and 'clock went back' in output(controller), timeout=3.0,
             what='the foreign /clock said')
    print(f'foreign /clock said after {time.monotonic() - t1:.3f} s')
    assert time.monotonic() - t1 < 2.0
    spin_for(executor, 2.0)
    tap.destroy_timer(timer)
    spin_for(executor, 0.5)
    # throughout: every command within the drive acceleration of the measured wheel states,
    # paired by this process's receive times (the foreign clock's stamps say nothing), which
    # a loaded machine skews by a cycle or so: 1 rad/s more room (unguarded: 4.9-5.4 rad/s)
    reach = BASE.max_drive_accel * (0.05 + DEFAULT_LAG) + 1.0
    worst = steps_from_measured(executor, tap, n, DRIVE, by_stamp=False)
    print(f'{len(tap.got["wheel_commands"]) - n} commands under the foreign /clock; largest '
          f'step from the measured drive rates {worst:.3f} rad/s')
    assert worst <= reach
    assert 'Traceback' not in output(controller)


def test_huge_joint_states_neither_starve_the_loop_nor_get_read(watch, processes):
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    wait_for(executor, lambda: len(tap.got['wheel_commands']) > 10, timeout=30.0,
             what='the controller running')
    big = JointState(name=[f'joint_{i}' for i in range(100_000)],
                     position=[0.0] * 100_000)
    raw = serialize_message(big)

    def cycles(seconds):
        """The controller's rate and largest gap over `seconds`, by its commands' own stamps
        (this process, busy sending the flood, receives them late and in bursts, so its
        receive count would measure itself).
        """
        n0 = len(tap.got['wheel_commands'])
        spin_for(executor, seconds)
        stamps = [convert.stamp_ns(m.header.stamp) for m in tap.got['wheel_commands'][n0:]]
        return ((len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9),
                max(np.diff(stamps)) * 1e-9)
    # the same controller on the same machine without the flood, just before it: a loaded
    # machine slows both, the flood alone is what the comparison sees
    calm_rate, calm_gap = cycles(2.0)
    # this process neither decodes nor keeps the flood (28 ms and 8 MB of Python objects a
    # message): its load on the two cores would be the test's, not the controller's
    tap.unwatch('joint_states')
    pub = tap.create_publisher(JointState, 'joint_states', 10)
    flood = tap.create_timer(0.1, lambda: pub.publish(raw))
    spin_for(executor, 1.0)
    rate, gap = cycles(3.0)
    tap.destroy_timer(flood)
    print(f'{rate:.2f} commands/s under 100 000-name JointStates at 10 Hz, largest gap '
          f'{gap:.3f} s ({len(raw)} bytes each); before the flood {calm_rate:.2f} commands/s, '
          f'largest gap {calm_gap:.3f} s')
    # no starved loop: unguarded (decoding every message) it ran at 5.2 commands/s with
    # 0.49-0.63 s gaps; guarded, gaps of one missed cycle (0.085 s) with two CPU burners
    # beside it. 24 MB/s of refused messages still pass through DDS in the controller's
    # process, on the same two cores, hence the room
    assert 0.8 * calm_rate <= rate <= 22.0 and rate >= 10.0
    assert gap < max(0.3, calm_gap + 0.2)
    assert 'not read' in output(controller)


def test_a_restarted_base_is_driven_from_its_own_state(watch, processes):
    executor, tap = watch
    # the controller's own measured state of each cycle: it can act on the new base only
    # once it hears it, and its discovery of the new publisher may come after this test's
    tap.watch('cycle_inputs', JointState)
    controller = processes('icm_controller', *PARAMS)
    fake = processes('fake_base', *PARAMS)
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.6, 0.0, 0.4))
    moving(executor, tap)
    fake.kill()                                  # no rest, no goodbye
    fake.wait(timeout=10.0)
    killed_ns = time.time_ns()
    processes('fake_base', *PARAMS)              # a new base, at rest, wheels at zero
    wait_for(executor, lambda: convert.stamp_ns(tap.got['joint_states'][-1].header.stamp)
             > killed_ns, timeout=30.0, what='the new base publishing')
    n_js = first_stamped_after(tap.got['joint_states'], killed_ns)

    def heard(msg) -> bool:
        """The cycle measured the drives at rest: the new base (the old one's last state,
        held until another comes, had them at several rad/s).
        """
        return (convert.stamp_ns(msg.header.stamp) > killed_ns
                and max(abs(v) for v in msg.velocity[4:8]) < 0.5)
    wait_for(executor, lambda: any(heard(m) for m in tap.got['cycle_inputs']), timeout=10.0,
             what='the controller hearing the new base')
    heard_ns = convert.stamp_ns(next(m for m in tap.got['cycle_inputs'] if heard(m)).header.stamp)
    first = convert.stamp_ns(tap.got['joint_states'][n_js].header.stamp)
    # from when both have the new base: the controller, and this process to compare with
    # (each discovers the new publisher on its own, seconds apart at times)
    t_back = max(heard_ns, first)
    wait_for(executor, lambda: convert.stamp_ns(tap.got['wheel_commands'][-1].header.stamp)
             >= t_back, timeout=10.0, what='a command after the controller heard the new base')
    n = next(i for i, m in enumerate(tap.got['wheel_commands'])
             if convert.stamp_ns(m.header.stamp) >= t_back)
    wait_for(executor, lambda: len(tap.got['wheel_commands']) > n + 40, timeout=10.0,
             what='40 commands to the new base')
    worst = steps_from_measured(executor, tap, n, DRIVE, first_state=n_js)
    print(f'largest step from the new base\'s drive rates {worst:.3f} rad/s (the new base '
          f'heard {(heard_ns - killed_ns) * 1e-9:.3f} s after the kill by the controller, '
          f'{(first - killed_ns) * 1e-9:.3f} s by this process)')
    assert worst <= BASE.max_drive_accel * (0.05 + DEFAULT_LAG) + 0.5
    assert 'Traceback' not in output(controller)


def test_use_sim_time_set_at_run_time_without_a_clock_is_said(watch, processes):
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.4, 0.0, 0.0))
    moving(executor, tap, speed=2.0)
    client = AsyncParameterClient(tap, 'icm_controller')
    wait_for(executor, client.services_are_ready, timeout=10.0, what='the parameter services')
    future = client.set_parameters([Parameter('use_sim_time', value=True)])
    wait_for(executor, future.done, timeout=10.0, what='set_parameters')
    t0 = time.monotonic()
    wait_for(executor, lambda: 'now simulated time' in output(controller)
             and 'has not advanced' in output(controller), timeout=3.0,
             what='the clock switch and the missing /clock said')
    print(f'use_sim_time switch and missing /clock said {time.monotonic() - t0:.3f} s after')
    assert time.monotonic() - t0 < 2.0
    t1 = time.monotonic_ns()
    wait_for(executor, lambda: any(level == ERROR and 'not advanced' in message for
                                   t, level, message, _ in
                                   statuses(tap, '/icm_controller: ICM control') if t >= t1),
             timeout=2.0, what='diagnostics about the missing /clock')



def test_a_second_source_of_joint_states_brings_the_base_to_rest_smoothly_and_is_an_error(
        watch, processes):
    """A second publisher of the wheel joints (a joint_state_publisher's zeros at 100 Hz)
    beside the base: the controller takes neither for the measurement, ramps to rest from
    its previous commands (no step from the real wheel states), reports an ERROR naming the
    publishers, and drives again from the base's states once the other one is gone.
    """
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS)
    processes('fake_base', *PARAMS)
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.6, 0.0, 0.4))
    moving(executor, tap)
    other = tap.create_publisher(JointState, 'joint_states', 10)
    zeros = JointState(name=list(BASE.steer_joints) + list(BASE.drive_joints),
                       position=[0.0] * 8)                   # no velocities, as it sends
    started_ns, t1 = time.time_ns(), time.monotonic_ns()
    timer = tap.create_timer(0.01, lambda: other.publish(zeros))
    wait_for(executor, lambda: any(level == ERROR and 'second source' in message
                                   for t, level, message, _ in
                                   statuses(tap, '/icm_controller: ICM control') if t >= t1),
             timeout=5.0, what='the ERROR about a second source')
    wait_for(executor, lambda: np.max(np.abs(drive_rates(tap.got['wheel_commands'][-1])))
             < 0.01, timeout=10.0, what='the base ramped to rest')
    tap.destroy_timer(timer)
    n = first_stamped_after(tap.got['wheel_commands'], started_ns)
    base_only = lambda m: len(m.velocity) > 0                # noqa: E731 - fake_base's
    reach = BASE.max_drive_accel * (0.05 + DEFAULT_LAG) + 0.5
    worst = steps_from_measured(executor, tap, n, DRIVE, keep=base_only)
    print(f'{len(tap.got["wheel_commands"]) - n} commands beside a second joint_states '
          f'source; largest step from the base\'s drive rates {worst:.3f} rad/s')
    assert worst <= reach                    # unguarded against the zeros: 6.96 rad/s
    text = output(controller)
    assert '2 publishers on joint_states: /fake_base, /' in text and 'Traceback' not in text
    refused = [int(v['disagreeing_joint_states'])
               for *_, v in statuses(tap, '/icm_controller: ICM control')]
    assert refused[-1] > 0
    # the other source gone: after its dispute ends the controller drives again
    moving(executor, tap)
    assert 'agree again' in output(controller)


def test_a_controller_stalled_on_fast_simulated_time_sees_one_source_of_joint_states(
        watch, processes):
    """One honest base on simulated time at 3x real time, the controller stalled 5 times.

    The stalls: SIGSTOP 0.05-0.3 s, as a loaded machine or a debugger does.  After a stall
    the base's newest joint_states can be taken before the newest /clock: judged by the
    node clock alone, the wheels seem to have moved the stall's worth of simulated time in
    no time.  Their stamps tell the time between: none is refused, no dispute.  (Judged
    by the node clock alone: 3-7 refusals, and in some runs a dispute ERROR.)
    """
    executor, tap = watch
    controller = processes('icm_controller', *PARAMS, '-p', 'use_sim_time:=true')
    processes('fake_base', *PARAMS, '-p', 'publish_clock:=true',
              '-p', 'real_time_factor:=3.0')
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.8, 0.0, 0.4))
    moving(executor, tap)
    for pause in (0.05, 0.12, 0.2, 0.3, 0.1):
        spin_for(executor, 1.0)
        os.kill(controller.pid, signal.SIGSTOP)
        time.sleep(pause)                       # the controller is stopped: nothing to wait for
        os.kill(controller.pid, signal.SIGCONT)
    spin_for(executor, 1.5)
    found = statuses(tap, '/icm_controller: ICM control')
    assert found and 'Traceback' not in output(controller)
    refused = int(found[-1][3]['disagreeing_joint_states'])
    disputes = [message for _, level, message, _ in found
                if level == ERROR and 'second source' in message]
    print(f'{refused} of the one base\'s joint_states refused; {len(disputes)} dispute '
          f'statuses')
    assert refused == 0 and not disputes
