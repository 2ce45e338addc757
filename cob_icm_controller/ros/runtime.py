"""What every executable of the package shares: QoS, node construction, the main() frame."""

from __future__ import annotations

import contextlib
import faulthandler
import os
import re
import signal
import sys
import time
from typing import Callable, Iterable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import Executor, SingleThreadedExecutor

try:
    from rclpy.experimental import EventsExecutor
except ImportError:            # an rclpy without it: the SingleThreadedExecutor only
    EventsExecutor = None
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..errors import CobIcmError
from . import EarlyStop, stop_signals

#: reliable, volatile, keep last 10: the package's QoS on every topic (docs/interface.md)
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


#: the environment variable choosing the executor of run_main (see :func:`make_executor`)
EXECUTOR_ENV = 'COB_ICM_EXECUTOR'

#: executor kinds: ``events`` (the default) is rclpy.experimental.EventsExecutor, whose
#: spin_once waits for one event without rebuilding a wait set (the SingleThreadedExecutor
#: rebuilds it on every call: most of a 20 Hz node's CPU time); ``single`` is the
#: SingleThreadedExecutor the nodes used before (the same callbacks in the same order of
#: arrival, only slower)
EXECUTORS = ({'events': EventsExecutor} if EventsExecutor is not None else {})
EXECUTORS['single'] = SingleThreadedExecutor


def executor_kind(kind: str | None = None) -> str:
    """Return the executor kind to use: ``kind``, else $COB_ICM_EXECUTOR, else ``events``.

    (``single`` by default on an rclpy without rclpy.experimental.EventsExecutor.)

    Raises ValueError naming the accepted kinds for any other value.
    """
    if kind is None:
        kind = os.environ.get(EXECUTOR_ENV, '').strip() or next(iter(EXECUTORS))
    if kind not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_ENV}={kind!r}: the executor must be one of '
                         f'{", ".join(EXECUTORS)}')
    return kind


def make_executor(context: Context, kind: str | None = None) -> Executor:
    """Return the executor run_main spins the nodes on (see :func:`executor_kind`)."""
    return EXECUTORS[executor_kind(kind)](context=context)


class LogThrottle:
    """At most one message per ``period`` seconds (steady clock) per call site.

    ``if throttle('site'): logger.warning(...)`` does what rclpy's
    ``logger.warning(..., throttle_duration_sec=period)`` does, but a suppressed message
    costs a dict lookup: rclpy's throttle walks the caller's stack on every call, logged or
    not (~1.7 ms here), which at 20 Hz was a third of icm_controller's CPU while a source
    sent Twists beyond the limits, and would cap a flood of bad messages at ~600 a second.
    """

    def __init__(self, period: float = 1.0) -> None:
        """Keep the period (s)."""
        self.period = period
        self._next: dict[str, float] = {}

    def __call__(self, site: str) -> bool:
        """Return whether a message from ``site`` may be logged now (and note that it was)."""
        now = time.monotonic()
        if now < self._next.get(site, -1.0):
            return False
        self._next[site] = now + self.period
        return True


class TimerKeeper:
    """Run a timer the executor has left overdue (the EventsExecutor under a message flood).

    The EventsExecutor runs callbacks in the order their events arrived: under a flood of
    messages faster than their callbacks go, a due timer waits behind every message queued
    before it (the SingleThreadedExecutor looks at timers first, and the middleware's
    history bounds the messages).  Called between two ``spin_once``, this looks at most once
    a millisecond at the nodes' timers; one overdue by a quarter of its period or more is
    called here, as an executor calls it (``call_timer`` then the callback).  Where the
    executor had already queued its own call of that timer, the queued call still comes
    (rclpy's EventsExecutor does not look at readiness again when it dispatches): the
    timer's callback then runs a second time, late, and the schedule moves on by two
    periods.  icm_controller therefore refuses a cycle that comes less than half a period
    after its last one (``early_cycles`` in its diagnostics): under a flood a cycle can be
    lost that way, never run twice.  A timer the executor keeps up with is never touched;
    timers of period 0 are left alone.
    """

    CHECK_NS = 1_000_000

    def __init__(self, nodes: Sequence[Node]) -> None:
        """Watch the timers of ``nodes`` (looked up each time: timers come and go)."""
        self.nodes = nodes
        self.next_check_ns = 0
        self.rescued = 0

    def __call__(self) -> None:
        """Call each timer that is a quarter period or more overdue (looked at every CHECK_NS)."""
        now = time.monotonic_ns()
        if now < self.next_check_ns:
            return
        self.next_check_ns = now + self.CHECK_NS
        for node in self.nodes:
            for timer in list(node.timers):
                try:
                    period = timer.timer_period_ns
                    remaining = timer.time_until_next_call()
                    if period <= 0 or remaining is None or remaining > -(period // 4):
                        continue
                    with timer.handle:
                        timer.handle.call_timer()
                except InvalidHandle:        # destroyed meanwhile
                    continue
                self.rescued += 1
                timer.callback()


#: s the middleware's teardown may take once the nodes have done their own closing (the rest
#: command is out, the bag is finished); past it the process ends, status 1, the threads'
#: stacks on stderr, rather than hang: Fast DDS can deadlock destroying a participant while
#: another one leaves (two nodes stopped by one Ctrl-C; the main thread then spins at a
#: whole core for ever, and no signal but SIGKILL ends it)
TEARDOWN_S = 5.0


@contextlib.contextmanager
def teardown_watchdog(seconds: float | None = None):
    """End the process if the block takes longer than ``seconds`` (:data:`TEARDOWN_S`).

    faulthandler's watchdog is a thread of its own, in C: it runs while the main thread is
    stuck in the middleware holding the GIL, where no Python thread or signal handler could.
    The stacks go to stderr, or to the process's own where stderr is replaced by an object
    without a file descriptor (a caller capturing it); with neither the block runs unwatched.
    """
    out = None
    for stream in (sys.stderr, sys.__stderr__):
        try:
            fd = stream.fileno()
        except (AttributeError, OSError, ValueError):
            continue
        if isinstance(fd, int) and fd >= 0:
            out = fd
            break
    if out is None:
        yield
        return
    faulthandler.dump_traceback_later(TEARDOWN_S if seconds is None else seconds, exit=True,
                                      file=out)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


class StartupError(CobIcmError):
    """A node cannot start (bad parameter, bad argument): printed as one line, exit 1."""


def one_line(exc: BaseException) -> str:
    """Return an exception's message squeezed onto one line."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def command_line_parameters(argv: Sequence[str]) -> dict:
    """Return the ``-p name:=value`` (``--param``) values of a command line, as rcl reads them.

    Only when the command line also has a ``--params-file`` (only then can a file's entry
    shadow a ``-p``) and only unscoped rules (``-p node:name:=value`` is left to rcl).  rcl
    itself reads the values: the ``-p`` arguments alone initialise a throw-away context
    whose node declares what they set, so a value means here what it means to rcl (``1e3``
    a double, ``y`` true, ``~`` a string).  Anything rcl refuses gives {} (rclpy.init has
    reported it already).
    """
    rules, names, has_file, in_ros = [], [], False, False
    for k, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            has_file = True
        elif in_ros and arg in ('-p', '--param') and k + 1 < len(argv):
            name, sep, _ = argv[k + 1].partition(':=')
            if sep and name and ':' not in name:
                rules += ['-p', argv[k + 1]]
                names.append(name)
    if not (names and has_file):
        return {}
    context = Context()
    try:
        rclpy.init(args=['command_line', '--ros-args', *rules], context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('cob_icm_command_line', context=context,
                                 start_parameter_services=False, enable_rosout=False,
                                 automatically_declare_parameters_from_overrides=True)
        try:
            return {param.name: param.value for param in
                    node.get_parameters([name for name in dict.fromkeys(names)
                                         if node.has_parameter(name)])}
        finally:
            node.destroy_node()
    except Exception:             # noqa: BLE001 - rcl's own refusal, reported by rclpy.init
        return {}
    finally:
        rclpy.try_shutdown(context=context)


HELP_FLAGS = ('-h', '--help')


def _own_arguments(argv: Sequence[str]) -> list[str]:
    """Return the arguments outside ``--ros-args ... [--]`` (the program name left out)."""
    own, in_ros = [], False
    for k, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif in_ros and arg == '--':
            in_ros = False
        elif not in_ros and not (k == 0 and not arg.startswith('-')):
            own.append(arg)
    return own


def check_arguments(prog: str, argv: Sequence[str]) -> int | None:
    """Answer ``-h``/``--help`` (usage on stdout, 0) and refuse arguments of our own (2).

    A node executable takes no arguments besides rcl's (after ``--ros-args``): ``--help``
    prints what the node does, its topics and parameters without starting ROS; anything
    else outside ``--ros-args`` gets one line.  Returns the exit status, or None to go on.
    """
    own = _own_arguments(argv)
    if any(arg in HELP_FLAGS for arg in own):
        from .usage import help_text
        sys.stdout.write(help_text(prog))
        sys.stdout.flush()
        return 0
    if own:
        print(f'{prog}: error: unknown argument {own[0]!r}; ROS arguments go after --ros-args '
              f'(see {prog} --help)', file=sys.stderr)
        return 2
    return None


def ros_argument_error(exc: BaseException) -> str:
    """Return rcl's refusal of a command line as one plain sentence."""
    names = re.findall(r"'([^']*)'", str(exc)) if type(exc).__name__ == 'UnknownROSArgsError' \
        else []
    if names:
        return (f'unknown ROS argument{"s" if len(names) > 1 else ""} '
                f'{" ".join(names)} after --ros-args')
    text = one_line(exc)
    text = re.sub(r'^failed to initialize rcl: ', '', text)
    text = re.sub(r',? at /\S+:\d+', '', text)
    return f'bad ROS arguments: {text.rstrip(".,")}'


def init_quietly(argv: Sequence[str], context: Context) -> None:
    """Call ``rclpy.init`` without rclpy's signal handlers, holding back rcl's error log.

    rcl logs its refusal of a bad argument before the exception comes; the caller reports
    the exception as one line instead.
    """
    from rclpy.logging import LoggingSeverity, get_logger_level, set_logger_level
    try:
        previous = get_logger_level('rcl')
        set_logger_level('rcl', LoggingSeverity.FATAL)
    except Exception:             # noqa: BLE001 - logging not ready: leave it as it is
        previous = None
    try:
        rclpy.init(args=list(argv), context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
    finally:
        # a --log-level rcl:=LEVEL has set what the user asked for; else rcl as it was
        named = any(a == '--log-level' and b.startswith('rcl:=') for a, b in zip(argv, argv[1:]))
        if previous is not None and not named:
            set_logger_level('rcl', previous)


def _given_names(argv: Sequence[str], node: Node) -> set[str]:
    """Return the parameter names this command line gives ``node`` by name.

    Those are the ``-p`` rules (unscoped or scoped to the node) and the entries of the
    parameter-file sections naming the node (not ``/**``).
    """
    names, in_ros, files = set(), False, []
    for k, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg in ('-p', '--param') and k + 1 < len(argv):
            name = argv[k + 1].partition(':=')[0]
            scope, _, bare = name.rpartition(':')
            if not scope or scope.rstrip('/').split('/')[-1] == node.get_name():
                names.add(bare)
        elif in_ros and arg == '--params-file' and k + 1 < len(argv):
            files.append(argv[k + 1])
    for path in files:
        try:
            import yaml
            with open(path, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except Exception:         # noqa: BLE001 - rcl has read (or refused) the file
            continue
        for section, block in (data.items() if isinstance(data, dict) else ()):
            if (isinstance(section, str) and section.rstrip('/').split('/')[-1]
                    == node.get_name() and isinstance(block, dict)):
                params = block.get('ros__parameters')
                if isinstance(params, dict):
                    names.update(_flat_names(params))
    return names


def _flat_names(params: dict, prefix: str = '') -> list[str]:
    """Return the dotted names of a parameter file's nested ``ros__parameters``."""
    out = []
    for key, value in params.items():
        if isinstance(value, dict):
            out += _flat_names(value, f'{prefix}{key}.')
        else:
            out.append(f'{prefix}{key}')
    return out


def undeclared_overrides(node: Node, argv: Sequence[str] = ()) -> list[tuple[str, str | None]]:
    """Return (name, nearest declared name or None) per value given for an undeclared name.

    A ``/**`` entry of a parameter file is for every node: one that another node of the
    package declares (the base geometry, for a scenario_player started with the shared
    file) is not reported; one given to this node by name (``-p``, its own section) is.
    """
    import difflib

    from ..core.parameters import NODES
    overrides = getattr(node, '_parameter_overrides', None) or {}
    declared = list(getattr(node, '_parameters', {}) or {})
    package = {p.name for params in NODES.values() for p in params}
    given = None
    out = []
    for name in overrides:
        if name in declared or name.startswith('qos_overrides.'):
            continue
        if name in package:
            given = _given_names(argv, node) if given is None else given
            if name not in given:
                continue
        near = difflib.get_close_matches(name, declared, n=1, cutoff=0.6)
        out.append((name, near[0] if near else None))
    return out


def warn_undeclared(node: Node, argv: Sequence[str] = ()) -> int:
    """Log one warning per parameter given for ``node`` that it does not declare."""
    found = undeclared_overrides(node, argv)
    for name, near in found:
        hint = f"; did you mean '{near}'?" if near else ''
        node.get_logger().warning(f"parameter '{name}' is not a parameter of "
                                  f'{node.get_name()}, ignored{hint}')
    return len(found)


class RunContext(Context):
    """The Context :func:`run_main` makes: it remembers the command line's ``-p`` values.

    rcl gives a parameter file's entries for a node by name precedence over the
    ``-p name:=value`` of the same command line (those apply to every node, ``/**``), so
    ``--params-file config/cob3.yaml -p controller:=sphere`` would run the file's
    controller.  The nodes pass these values on as their constructor overrides instead
    (:func:`parameter_list`): on the command line an unscoped ``-p`` wins over any
    parameter file.
    """

    def __init__(self) -> None:
        """Start with no command-line values (run_main sets them after rclpy.init)."""
        super().__init__()
        self.command_line_parameters: dict = {}


def parameter_list(overrides: dict | None, context: Context | None = None
                   ) -> list[Parameter] | None:
    """Return rclpy Parameters for a {name: value} dict (None stays None).

    A :class:`RunContext`'s command-line ``-p`` values come first; ``overrides`` win.
    """
    command_line = getattr(context, 'command_line_parameters', None)
    if command_line:
        overrides = {**command_line, **(overrides or {})}
    if overrides is None:
        return None
    return [Parameter(name, value=value) for name, value in overrides.items()]


class _Stop:
    """The stop signals (Ctrl-C, SIGTERM, SIGHUP) as a flag the spin loop checks.

    Raising KeyboardInterrupt from the handler (Python's default for SIGINT) can land
    inside rclpy's C++ message take, where pybind11 turns it into a RuntimeError and the
    node dies with a traceback instead of shutting down; a flag is looked at between two
    spins (at most 0.1 s later).
    """

    def __init__(self) -> None:
        self._requested = False

    @property
    def requested(self) -> bool:
        """Return whether a stop was asked for (also before run_main, see ros/__init__)."""
        return self._requested or EarlyStop.requested

    def __call__(self, signum, frame) -> None:
        self._requested = True


def run_main(prog: str, args: Sequence[str] | None,
             make_nodes: Callable[[Context], Iterable[Node]],
             *, done: Callable[[], bool] | None = None,
             poll: Callable[[], None] | None = None) -> int:
    """Run nodes on one executor until a stop signal (Ctrl-C, SIGTERM, SIGHUP) or ``done()``.

    The executor is rclpy's EventsExecutor unless $COB_ICM_EXECUTOR says ``single``
    (SingleThreadedExecutor); see :func:`make_executor`.  Either is spun one event at a
    time (``spin_once`` with a timeout) so that the stop flag, ``done()`` and ``poll()``
    are looked at between two callbacks; on the EventsExecutor a :class:`TimerKeeper`
    keeps the timers ahead of a message flood.

    ``args`` are the process arguments (``sys.argv`` when None, as console scripts are
    called); rclpy's own signal handlers are not installed, so that a node's ``close()``
    (publish rest / a zero Twist) still has a live context when the process is asked to
    stop.  A :class:`StartupError` while building the nodes is printed as one line on
    stderr and ends the process with status 1, never a traceback.  ``poll()`` (keyboard
    input, say) is called between executor passes.

    Before anything starts, ``-h``/``--help`` prints the usage and returns 0, and rcl's
    refusal of a bad ``--ros-args`` is one line and status 2 (:func:`check_arguments`,
    :func:`ros_argument_error`); each node made gets a warning for every parameter given
    for it that it does not declare, naming the nearest declared one
    (:func:`warn_undeclared`).
    """
    argv = list(sys.argv if args is None else args)
    answered = check_arguments(prog, argv)
    if answered is not None:
        return answered
    try:
        kind = executor_kind()
    except ValueError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    for flag, value in zip(argv, argv[1:]):
        if flag == '--params-file' and not os.access(value, os.R_OK):
            print(f'{prog}: error: cannot read parameter file {value!r}', file=sys.stderr)
            return 2
    context = RunContext()
    try:
        init_quietly(argv, context)
    except Exception as exc:      # noqa: BLE001 - rcl's argument errors: one line
        print(f'{prog}: error: {ros_argument_error(exc)} (see {prog} --help)',
              file=sys.stderr)
        return 2
    context.command_line_parameters = command_line_parameters(argv)
    nodes: list[Node] = []
    executor = None
    stop = _Stop()
    previous = {sig: signal.signal(sig, stop) for sig in stop_signals()}
    status = 0
    try:
        try:
            for node in make_nodes(context):
                nodes.append(node)
                warn_undeclared(node, argv)
        except StartupError as exc:
            print(f'{prog}: error: {exc}', file=sys.stderr)
            return 1
        except ParameterException as exc:   # rclpy's own, e.g. use_sim_time:=1 (not a bool)
            text = one_line(exc)
            named = re.search(r"parameter '([^']+)'", text)
            prefix = f'parameter {named.group(1)}: ' if named else ''
            print(f'{prog}: error: {prefix}{text}', file=sys.stderr)
            return 1
        executor = make_executor(context, kind)
        for node in nodes:
            executor.add_node(node)
        timeout = 0.1 if poll is None else 0.02
        spin_once = executor.spin_once
        keep = TimerKeeper(nodes) if kind == 'events' else (lambda: None)
        if poll is None and done is None:
            while not stop.requested and context.ok():
                spin_once(timeout_sec=timeout)
                keep()
        else:
            while context.ok() and not stop.requested and not (done is not None and done()):
                spin_once(timeout_sec=timeout)
                keep()
                if poll is not None:
                    poll()
    except KeyboardInterrupt:
        status = 0
    finally:
        # the stop flag stays the handler until everything is shut down: a further stop
        # signal during close() (the ramp to rest) is noted, never a KeyboardInterrupt
        # in the middle of it; then the handlers of before come back
        try:
            for node in reversed(nodes):
                close = getattr(node, 'close', None)
                try:
                    if close is not None and context.ok():
                        close()
                except Exception as exc:      # noqa: BLE001 - report, keep shutting down
                    print(f'{prog}: warning: {one_line(exc)}', file=sys.stderr)
            with teardown_watchdog():
                if executor is not None:
                    executor.shutdown(timeout_sec=0.1)
                for node in nodes:
                    node.destroy_node()
                rclpy.try_shutdown(context=context)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return status
