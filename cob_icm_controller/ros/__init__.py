"""The ROS 2 edge: nodes that turn parameters into core objects and core results into topics.

Everything here imports rclpy; the control core (``cob_icm_controller.core``) never does.
One module per executable (``controller_node``, ``fake_base_node``, ``teleop_keyboard``,
``teleop_joy``, ``scenario_player``, ``live_view``), each with one ``Node`` subclass and
``main(args=None)``;
``demo`` runs the controller, the fake base and the scenario player in one process.
"""

import os as _os
import signal as _signal
import sys as _sys

#: the executables: when one of them runs, the stop signals are noted from the first import
#: on (rclpy and the messages take a moment to import; Python's default SIGINT handler
#: would end the process there with a KeyboardInterrupt traceback, SIGTERM's and SIGHUP's
#: without the node's shutdown)
EXECUTABLES = ('icm_controller', 'fake_base', 'teleop_keyboard', 'teleop_joy',
               'scenario_player', 'foxglove_view')


def stop_signals() -> tuple[int, ...]:
    """Return the signals that ask a process of the package to stop, as Ctrl-C does.

    SIGINT (Ctrl-C), SIGTERM (kill, a service manager, a launch system) and SIGHUP (the
    terminal or ssh session it runs in closed); SIGHUP only when it is not ignored, so
    that a process started under ``nohup`` outlives its terminal as asked.
    """
    signals = [_signal.SIGINT, _signal.SIGTERM]
    if _signal.getsignal(_signal.SIGHUP) is not _signal.SIG_IGN:
        signals.append(_signal.SIGHUP)
    return tuple(signals)


class EarlyStop:
    """A signal handler that only notes the request (run_main looks at it)."""

    requested = False

    def __call__(self, signum, frame) -> None:
        """Note the signal; the node's own shutdown acts on it."""
        EarlyStop.requested = True


EARLY_STOP = EarlyStop()
if _os.path.basename(_sys.argv[0] if _sys.argv else '') in EXECUTABLES:
    try:
        for _sig in stop_signals():
            _signal.signal(_sig, EARLY_STOP)
    except ValueError:          # not the main thread: the caller handles signals
        pass
