"""Simulated time in lockstep: fake_base steps, every other node reacts before the next step.

How it works.  fake_base (``publish_clock``, ``external_stepping=True``) is the time
master.  :meth:`LockstepDriver.step` calls its ``step()``: the plant advances one step of
1/rate_hz (10 ms by default) and joint_states, odom, wheel_slip and then ``/clock`` are
published for the new time T.  Then each *stage* (an executor and a condition) is spun until
its condition holds for T.  For the controller the condition is "my clock reads T, my
cycle timer is not due, and fake_base holds my last command": with use_sim_time the
controller's 20 Hz timer becomes ready exactly when /clock reaches the next multiple of
50 ms, its callback runs with the joint_states of T already taken, and its wheel_commands
reach the plant at plant time T, before the plant moves on.  Every run is therefore the
same, and it runs as fast as the callbacks go.

In-process messages are delivered synchronously (the subscription's queue holds a message
when ``publish()`` returns), so a stage can rely on what an earlier stage published.  Put
Twist sources (the scenario player) in an earlier stage than the controller: their
publication at T then precedes the controller's cycle at T, as in the core's closed loop.
One stage holding every node also works; sources then reach the controller one cycle
later.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

from rclpy.executors import Executor, TimeoutException

from ..errors import CobIcmError


class LockstepTimeout(CobIcmError, RuntimeError):
    """A node did not react within the wall-clock allowance."""


def spin_until(executor: Executor, condition: Callable[[], bool], timeout: float,
               what: str = 'condition') -> None:
    """Spin ``executor`` until ``condition()`` holds; LockstepTimeout after ``timeout`` s wall."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise LockstepTimeout(f'{what} not reached within {timeout:g} s')
        executor.spin_once(timeout_sec=0.01)


def spin_until_idle(executor: Executor, timeout: float, what: str = 'executor') -> None:
    """Run ready callbacks until a fresh wait finds nothing ready.

    In-process delivery is synchronous, so then every message published so far is taken.
    """
    deadline = time.monotonic() + timeout
    empty = 0
    while empty < 2:              # the first empty pass may only end a previous wait's batch
        if time.monotonic() > deadline:
            raise LockstepTimeout(f'{what} still busy after {timeout:g} s')
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            empty += 1
            continue
        empty = 0
        handler()
        if handler.exception() is not None:
            raise handler.exception()


class LockstepDriver:
    """Drive a fake_base's simulated time step by step, letting the other nodes react."""

    def __init__(self, fake_base, stages: Sequence[tuple[Executor, Callable[[int], bool]]],
                 reaction_timeout: float = 5.0,
                 drain: Sequence[Executor] = ()) -> None:
        """Keep the fake base (external stepping) and the (executor, condition(t_ns)) stages.

        ``drain`` executors (recorders) are spun until idle after the stages, so that they
        take every message of the step with their clock at the step's time.
        """
        self.fake_base = fake_base
        self.stages = list(stages)
        self.drain = list(drain)
        self.reaction_timeout = reaction_timeout
        self.time_ns = fake_base.sim_time_ns

    def step(self) -> int:
        """Advance one fake_base step, spin every stage until it settled; return the time (ns)."""
        t = self.fake_base.step()
        for k, (executor, condition) in enumerate(self.stages):
            spin_until(executor, lambda: condition(t), self.reaction_timeout,
                       f'stage {k} at simulated time {t * 1e-9:.3f} s')
        for executor in self.drain:
            spin_until_idle(executor, self.reaction_timeout,
                            f'recorder at simulated time {t * 1e-9:.3f} s')
        self.time_ns = t
        return t

    def run_until(self, end_ns: int | Callable[[int], bool],
                  progress: Callable[[int], None] | None = None) -> int:
        """Step until simulated time reaches ``end_ns`` (or ``end_ns(t)`` holds)."""
        done = end_ns if callable(end_ns) else (lambda t: t >= end_ns)
        t = self.time_ns
        while True:
            t = self.step()
            if progress is not None:
                progress(t)
            if done(t):
                return t

    def run_for(self, seconds: float) -> int:
        """Step for ``seconds`` of simulated time from now."""
        return self.run_until(self.time_ns + int(round(seconds * 1e9)))


def controller_settled(controller, fake_base) -> Callable[[int], bool]:
    """Return the stage condition for an icm_controller feeding a fake_base."""
    def condition(t_ns: int) -> bool:
        return (controller.settled(t_ns)
                and (controller.last_command_stamp_ns is None
                     or fake_base.last_command_stamp_ns == controller.last_command_stamp_ns))
    return condition
