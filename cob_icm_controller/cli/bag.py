"""``cob-icm record | replay | plot | info``: the bag subcommands.

:func:`register` adds the four subcommands to ``cob-icm``'s subparsers; each sets
``func(args) -> int`` and reports every user error (unreadable or non-MCAP files, unknown
types, missing topics, unwritable output) as one :class:`~.common.CliError` line.  Input
bags are only ever read.  ROS arguments are only what follows ``--ros-args``: rcl never
sees the subcommand's own arguments (a ``--remap SRC:=DST`` is the player's, not an rcl
remap rule).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Any, Callable

from ..ros import stop_signals
from .common import CliError, non_negative, positive, print_json

__all__ = ['cmd_info', 'cmd_plot', 'cmd_record', 'cmd_replay', 'format_info', 'register']

ORDER = 30


def _cli_error(message: str) -> Exception:
    """Return a CliError of ``message`` squeezed onto one line."""
    return CliError(' '.join(str(message).split()))


@contextlib.contextmanager
def _unless_hung_up():
    """Leave out the rest of a summary when the terminal has hung up (EIO on each write).

    A closed terminal stops record and replay with SIGHUP as Ctrl-C does: the bag is done,
    and the summary has nowhere to go; what is buffered for the terminal is dropped so that
    the exit status stays the command's.
    """
    try:
        yield
    except OSError as err:
        if err.errno != errno.EIO:
            raise
        sys.stdout = open(os.devnull, 'w')      # for the rest of the run, exit included


def _user_errors(func: Callable[[Any], int]) -> Callable[[Any], int]:
    """Turn the package's one-line errors into CliError."""
    def run(args: Any) -> int:
        from ..bag.schema import BagError
        from ..core.base import ConfigError
        try:
            return func(args)
        except (CliError, BrokenPipeError):   # a closed pipe ends quietly, as in cob-icm
            raise
        except (BagError, ConfigError) as err:
            raise _cli_error(str(err)) from None
        except OSError as err:
            name = f" '{err.filename}'" if getattr(err, 'filename', None) else ''
            raise _cli_error(f'{err.strerror or err}{name}') from None
    run.__name__ = func.__name__
    run.__doc__ = func.__doc__
    return run


def _remap(text: str) -> tuple[str, str]:
    """Return (SRC, DST) of SRC:=DST for argparse."""
    from ..bag.player import parse_remap
    from ..bag.schema import BagError
    try:
        return parse_remap(text)
    except BagError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


# ------------------------------------------------------------------------------ ROS glue
class _StopSignals:
    """The stop signals ask the command to stop at its loop's next turn; a second one forces.

    The stop signals are SIGINT, SIGTERM and SIGHUP (a closed terminal; not when ignored,
    as under nohup).  The first signal only sets :attr:`requested`: a KeyboardInterrupt
    raised inside an executor could lose a message already taken from the middleware.
    SIGINT is handled explicitly, as a process started in the background by a shell
    inherits it ignored and ``kill -INT`` must still finish the bag.  Only the main thread
    may set handlers; an embedding caller on another thread keeps its own.
    """

    def __init__(self) -> None:
        """Start with no stop requested."""
        self.requested = False
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> '_StopSignals':
        """Install the handlers."""
        if threading.current_thread() is threading.main_thread():
            self._previous = {sig: signal.signal(sig, self._handler) for sig in stop_signals()}
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Put back the previous handlers."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}


def _add_ros_args(parser, examples: str, node: str) -> None:
    """Add ``--ros-args``: everything after it goes to rcl for the command's node."""
    parser.add_argument('--ros-args', nargs=argparse.REMAINDER, dest='ros_args', default=None,
                        help=f'ROS arguments ({examples}) for the {node} node')


def _ros_context(ros_args: list[str] | None) -> Any:
    """Return an initialised rclpy Context (never reading sys.argv, no rclpy signal handlers)."""
    from rclpy.context import Context

    from ..ros.runtime import init_quietly, ros_argument_error
    context = Context()
    # only what follows --ros-args: never the subcommand's own arguments (or sys.argv)
    args = ['cob-icm', '--ros-args', *ros_args] if ros_args else ['cob-icm']
    try:
        init_quietly(args, context)
    except Exception as err:      # noqa: BLE001 - rcl's argument errors: one line
        raise _cli_error(f'cannot start ROS: {ros_argument_error(err)}') from None
    return context


def _shutdown(context: Any, executor: Any) -> None:
    """Release an executor and its context (the bag is finished: a hang here ends the process)."""
    import rclpy

    from ..ros.runtime import teardown_watchdog
    with teardown_watchdog():
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=0.1)
            except Exception:       # noqa: BLE001
                pass
        rclpy.try_shutdown(context=context)


# -------------------------------------------------------------------------------- record
@_user_errors
def cmd_record(args: Any) -> int:
    """Record live topics into a new bag until Ctrl-C, SIGTERM, SIGHUP or --duration."""
    from ..bag.recorder import Recorder
    if not args.topics and not args.all:
        raise _cli_error('name the topics to record, or give --all')
    if args.topics and args.all:
        raise _cli_error('give topics or --all, not both')
    output = Path(args.output)
    if output.exists() or output.is_symlink():
        raise _cli_error(f"output path '{output}' already exists; choose a new name")
    stop = _StopSignals()
    executor = None
    recorder = None
    started = time.monotonic()
    interrupted = False
    with stop:
        context = _ros_context(args.ros_args)
        try:
            from rclpy.executors import SingleThreadedExecutor

            from ..bag.tf import LiveTf

            # /tf and /tf_static from the recorded odom and joint_states (no tf2_msgs here)
            from ..core.base import BaseConfig
            live_tf = LiveTf(BaseConfig())
            recorder = Recorder(context, output, None if args.all else args.topics,
                                compression=args.compression, use_sim_time=args.use_sim_time,
                                on_message=live_tf)
            live_tf.attach(recorder._writer, recorder.node.resolve_topic_name('odom'),
                           recorder.node.resolve_topic_name('joint_states'))
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(recorder.node)
            recorder.start()
            wanted = 'all topics' if args.all else ', '.join(args.topics)
            print(f'recording {wanted} to {recorder.path} (Ctrl-C to stop)', file=sys.stderr,
                  flush=True)
            deadline = None if args.duration is None else started + args.duration
            warned = False
            while context.ok() and not stop.requested:
                if deadline is not None and time.monotonic() >= deadline:
                    break
                executor.spin_once(timeout_sec=0.1)
                if recorder.error is not None:
                    break
                if not warned and recorder.missing and time.monotonic() - started > 5.0:
                    warned = True
                    print(f"waiting for {', '.join(recorder.missing)} to be published",
                          file=sys.stderr, flush=True)
            interrupted = stop.requested
            _drain(executor, recorder)
        except KeyboardInterrupt:           # a second signal: close what there is, now
            interrupted = True
        finally:
            try:
                if recorder is not None:
                    recorder.close()
            finally:
                _shutdown(context, executor)
    elapsed = time.monotonic() - started
    if recorder is None:
        return 130 if interrupted else 1
    if recorder.error is not None:
        raise _cli_error(f'recording stopped: {recorder.error} (kept what was written)')
    counts = recorder.counts
    types = recorder.topics
    with _unless_hung_up():
        print(f'recorded {sum(counts.values())} messages on {len(counts)} topics in '
              f'{elapsed:.1f} s to {recorder.path}')
        width = max([len(t) for t in counts] + [len(t) for t in recorder.missing] + [5])
        for topic in sorted(counts):
            print(f'  {topic:<{width}}  {counts[topic]:>8}  {types[topic]}')
        for topic in recorder.missing:
            print(f'  {topic:<{width}}  {"-":>8}  (never published)')
        for topic in recorder.unrecordable:
            print(f'  {topic:<{width}}  {"-":>8}  (type not available here)')
    return 0


def _drain(executor: Any, recorder: Any, limit_s: float = 1.0) -> None:
    """Take the messages already delivered before the bag is closed (bounded)."""
    deadline = time.monotonic() + limit_s
    try:
        while time.monotonic() < deadline:
            before = recorder.message_count
            executor.spin_once(timeout_sec=0.02)
            if recorder.message_count == before:
                executor.spin_once(timeout_sec=0.02)
                if recorder.message_count == before:
                    return
    except KeyboardInterrupt:       # a second Ctrl-C: close now
        return
    except Exception:               # noqa: BLE001 - a context already shut down
        return


# -------------------------------------------------------------------------------- replay
@_user_errors
def cmd_replay(args: Any) -> int:
    """Republish a bag with its recorded timing, or --check it against the controller core."""
    if args.check:
        return _replay_check(args)
    from ..bag.player import Player
    from ..bag.reader import BagReader
    # a bad file fails before ROS starts; what it has to say the player's reader says
    BagReader(args.bag, log_warnings=False, log_problems=False)
    stop = _StopSignals()
    executor = None
    player = None
    interrupted = False
    with stop:
        context = _ros_context(args.ros_args)
        try:
            from rclpy.executors import SingleThreadedExecutor
            player = Player(context, args.bag, rate=args.rate, loop=args.loop,
                            remaps=args.remap or [], topics=args.topics,
                            twist_topics=args.twist or [], start_delay=args.delay)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(player.node)
            if player.unplayable:
                print(f"  left out (message type not installed here): "
                      f"{', '.join(player.unplayable)}", file=sys.stderr)
            for source, (destination, type_name) in sorted(player.routes.items()):
                if destination != source:
                    print(f'  {source} -> {destination} ({type_name})', file=sys.stderr)
            print(f"replaying {args.bag} at rate {args.rate:g}"
                  f"{' in a loop' if args.loop else ''} (Ctrl-C to stop)", file=sys.stderr,
                  flush=True)
            if args.wait_for_subscribers:
                if not player.wait_for_subscribers(executor, args.wait_for_subscribers):
                    print('not every topic has a subscriber yet; playing anyway',
                          file=sys.stderr, flush=True)
            if not stop.requested:
                player.play(executor, should_stop=lambda: stop.requested or not context.ok())
            if not stop.requested:
                player.wait_for_acks(1.0)       # let the last messages reach reliable readers
            interrupted = stop.requested
        except KeyboardInterrupt:
            interrupted = True
        finally:
            try:
                if player is not None:
                    player.close()
            finally:
                _shutdown(context, executor)
    if player is None:
        return 130 if interrupted else 1
    counts = player.counts
    with _unless_hung_up():
        print(f'published {player.message_count} messages on {len(counts)} topics'
              f"{' (interrupted)' if interrupted else ''}")
    return 0


def _replay_check(args: Any) -> int:
    """Run replay --check and print its report; exit 1 over the tolerance."""
    from ..bag.check import check_run
    if args.remap or args.topics or args.loop or args.twist:
        raise _cli_error('--check takes no --remap, --topics, --twist or --loop')
    report = check_run(args.bag, config=args.config, controller=args.controller,
                       tolerance=args.tolerance, namespace=args.namespace)
    if args.json:
        print_json(report.as_dict())
    else:
        print('\n'.join(report.lines()))
    if report.cycles == 0:
        raise _cli_error('no controller cycle to compare')
    if not report.ok:
        raise _cli_error(f'recomputed wheel_commands differ from the recorded ones by '
                         f'{report.max_difference:.3e} (tolerance {report.tolerance:g})')
    return 0


# ---------------------------------------------------------------------------------- plot
@_user_errors
def cmd_plot(args: Any) -> int:
    """Write the paper's figures of a recorded run."""
    from ..plots.bag import plot_bag
    bag = Path(args.bag)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise _cli_error(f"output path '{out}' exists and is not a directory")
    if bag.is_dir() and out.exists() and out.resolve() == bag.resolve():
        raise _cli_error('the output directory must not be the bag directory')
    existing = out
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not os.access(existing, os.W_OK | os.X_OK):
        raise _cli_error(f"cannot write to '{out}': permission denied")
    # the run is read before anything is written: a bad bag leaves no output behind
    written = plot_bag(bag, out, config=args.config, namespace=args.namespace,
                       measured=args.measured)
    for path in written:
        print(path)
    return 0


# ---------------------------------------------------------------------------------- info
def _size(n: int) -> str:
    """Return a file size as rosbag2 prints it (B, KiB, MiB, ...)."""
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    size = float(n)
    index = 0
    while size >= 1024 and index < len(units) - 1:
        size /= 1024
        index += 1
    return f'{size:.0f} {units[index]}' if index == 0 else f'{size:.1f} {units[index]}'


def _time(ns: int) -> str:
    """Return a time point as rosbag2 prints it: local date, time and seconds since epoch."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    try:
        text = time.strftime('%b %e %Y %H:%M:%S', time.localtime(sec))
    except (OverflowError, OSError, ValueError):
        text = '?'
    return f'{text}.{nsec:09d} ({sec}.{nsec:09d})'


def format_info(data: dict[str, Any]) -> str:
    """Return bag.reader.info()'s dict as ``ros2 bag info`` prints a bag."""
    pad = ' ' * 19
    files = [Path(f).name for f in data['files']]
    duration_s, duration_ns = divmod(int(data['duration_ns']), 1_000_000_000)
    lines = [
        'Files:             ' + f'\n{pad}'.join(files),
        f"Bag size:          {_size(data['size'])}",
        f"Storage id:        {data['storage_identifier']}",
        f"ROS Distro:        {data['ros_distro'] or 'unknown'}",
        f'Duration:          {duration_s}.{duration_ns:09d}s',
        f"Start:             {_time(data['start_ns'])}",
        f"End:               {_time(data['end_ns'])}",
        f"Messages:          {data['message_count']}",
    ]
    topics = data['topics']
    if topics:
        rows = [f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
                f"Serialization Format: {t['serialization_format']}" for t in topics]
        lines.append('Topic information: ' + f'\n{pad}'.join(rows))
    else:
        lines.append('Topic information: ')
    lines.append('Service:           0')
    lines.append('Service information: ')
    if data.get('compression', 'none') != 'none':
        lines.append(f"Compression:       {data['compression']} (chunks)")
    for problem in data.get('problems', []):
        lines.append(f'Warning:           {problem} (read up to the damage)')
    for warning in data.get('warnings', []):
        lines.append(f'Warning:           {warning}')
    return '\n'.join(lines)


@_user_errors
def cmd_info(args: Any) -> int:
    """Print a bag's files, size, duration, topics, types and counts."""
    from ..bag.reader import info
    data = info(args.bag)
    if args.json:
        print_json(data)
    else:
        print(format_info(data))
    return 0


# -------------------------------------------------------------------------------- parsers
def register(subparsers: Any) -> None:
    """Add record, replay, plot and info to ``cob-icm``'s subparsers."""
    p = subparsers.add_parser('record', help='record live topics into a rosbag2 bag',
                              description='Record live topics into a new rosbag2 (MCAP) bag '
                              'directory until Ctrl-C, SIGTERM, SIGHUP or --duration.')
    p.add_argument('topics', nargs='*', metavar='TOPIC', help='topics to record')
    p.add_argument('-o', '--output', required=True, metavar='BAG',
                   help='bag directory to create (must not exist)')
    p.add_argument('-a', '--all', action='store_true', help='record every topic, also later ones')
    p.add_argument('--compression', default='none', choices=('none', 'zstd', 'lz4'),
                   help='MCAP chunk compression (default none)')
    p.add_argument('--duration', type=positive, metavar='S', help='stop after S seconds')
    p.add_argument('--use-sim-time', action='store_true',
                   help='log times from /clock (simulated time)')
    _add_ros_args(p, 'remaps, namespace, ...', 'recorder')
    p.set_defaults(func=cmd_record)

    p = subparsers.add_parser('replay', help='republish a bag with its recorded timing',
                              description='Republish a bag with its recorded timing; '
                              'TwistStamped topics remapped onto the controller inputs are '
                              'published as Twist. With --check: recompute the recorded '
                              "run's wheel_commands with the controller core and the plant.")
    p.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--rate', type=positive, default=1.0, metavar='X',
                   help='playback speed (default 1)')
    p.add_argument('--loop', action='store_true', help='start over at the end, until Ctrl-C')
    p.add_argument('--remap', type=_remap, action='append', metavar='SRC:=DST',
                   help='publish recorded topic SRC under DST (repeatable)')
    p.add_argument('--topics', nargs='+', metavar='T',
                   help='play only these recorded topics (default: all but /clock)')
    p.add_argument('--twist', action='append', metavar='DST',
                   help='also publish TwistStamped as Twist on DST (besides cmd_vel*)')
    p.add_argument('--delay', type=non_negative, default=0.5, metavar='S',
                   help='wait S seconds before the first message, for subscribers to '
                   'connect (default 0.5)')
    p.add_argument('--wait-for-subscribers', type=non_negative, default=0.0, metavar='S',
                   help='before playing, wait up to S seconds until every topic has a '
                   'subscriber (default 0: do not wait)')
    p.add_argument('--check', action='store_true',
                   help="don't publish: feed the recorded commands through the controller "
                   'core and plant and compare the wheel_commands')
    p.add_argument('--tolerance', type=non_negative, default=1e-6, metavar='X',
                   help='--check: largest accepted difference (default 1e-6)')
    p.add_argument('--config', default=None, metavar='FILE',
                   help='--check: parameter file or layout name (default: config/cob3.yaml)')
    p.add_argument('--controller', default=None, metavar='NAME',
                   help="--check: controller core (default: the parameter file's)")
    p.add_argument('--namespace', default=None, metavar='NS',
                   help='--check: namespace of the recorded run')
    p.add_argument('--json', action='store_true', help='--check: print the report as JSON')
    _add_ros_args(p, 'namespace, ...', 'player')
    p.set_defaults(func=cmd_replay)

    p = subparsers.add_parser('plot', help="the paper's figures from a recorded run",
                              description="Write the paper's figures (ICM path, set points "
                              'against controlled values, steering-rate histogram) of a '
                              'recorded run as PNG files.')
    p.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('-o', '--output', required=True, metavar='DIR', help='output directory')
    p.add_argument('--config', default=None, metavar='FILE',
                   help='parameter file or layout name (default: config/cob3.yaml)')
    p.add_argument('--namespace', default=None, metavar='NS', help='namespace of the recorded run')
    p.add_argument('--measured', action='store_true',
                   help='also draw the measured ICM from joint_states (default: the '
                   "controller's only)")
    p.set_defaults(func=cmd_plot)

    p = subparsers.add_parser('info', help='topics, types, counts and duration of a bag',
                              description='Print what a bag holds, like ros2 bag info.')
    p.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_info)

