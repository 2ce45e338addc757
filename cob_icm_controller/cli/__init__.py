"""``cob-icm``: the user's command line (demo, sim, bench, record, replay, plot, info).

One module per group of subcommands, each with ``register(subparsers)`` adding its
subcommands (each sets ``func(args) -> int``) and an ``ORDER`` placing them in the help.
:func:`build_parser` finds the modules of this package by themselves: adding a subcommand is
adding one module.  The modules import :mod:`.common` and the layers below (core, ros, bag),
never each other.

Every subcommand answers bad arguments and unreadable files with one line on stderr and a
non-zero exit, never a traceback.  No subcommand hands its own arguments to rcl: ROS
arguments are only those after a subcommand's ``--ros-args``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from .common import CliError, Parser

__all__ = ['CliError', 'build_parser', 'main', 'subcommand_modules']


def subcommand_modules() -> list:
    """Return the modules of this package that register subcommands, in help order."""
    modules = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith('_') or info.name == 'common':
            continue
        module = importlib.import_module(f'{__name__}.{info.name}')
        if hasattr(module, 'register'):
            modules.append(module)
    return sorted(modules, key=lambda m: (getattr(m, 'ORDER', 100), m.__name__))


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of ``cob-icm`` and its subcommands."""
    parser = Parser(prog='cob-icm', description='The command line of cob_icm_controller.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=Parser,
                                metavar='COMMAND')
    for module in subcommand_modules():
        module.register(sub)
    # hidden subcommands (help=SUPPRESS) stay out of the list in the usage line
    sub._choices_actions = [a for a in sub._choices_actions if a.help != argparse.SUPPRESS]
    parser.description += ' Commands: ' + ', '.join(
        a.dest for a in sub._choices_actions) + '.'
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``cob-icm``; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f'cob-icm {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'cob-icm {args.command}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
    except Exception as exc:       # noqa: BLE001 - a defect: one line, the trace on request
        if os.environ.get('COB_ICM_TRACEBACK'):
            raise
        text = ' '.join(str(exc).split()) or type(exc).__name__
        print(f'cob-icm {args.command}: internal error: {type(exc).__name__}: {text} '
              '(a bug; COB_ICM_TRACEBACK=1 shows where)', file=sys.stderr)
        return 70
