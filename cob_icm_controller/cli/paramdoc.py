"""``cob-icm parameters-doc``: docs/parameters.md from the parameter table (not in the help).

``cob-icm parameters-doc`` prints the page; ``--write FILE`` writes it; ``--check FILE``
exits 1 when FILE differs from what the table gives.  The page is generated from
``core/parameters.py`` only, so it cannot drift from what the nodes declare.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from .common import CliError

ORDER = 90


def cmd_parameters_doc(args) -> int:
    """Print, write or check the generated parameter reference."""
    from ..core.parameters import markdown
    text = markdown()
    if args.check:
        try:
            current = Path(args.check).read_text(encoding='utf-8')
        except OSError as exc:
            raise CliError(f'cannot read {args.check}: {exc.strerror or exc}') from None
        if current != text:
            raise CliError(f'{args.check} differs from the parameter table; regenerate it '
                           f'with cob-icm parameters-doc --write {args.check}')
        return 0
    if args.write:
        try:
            Path(args.write).write_text(text, encoding='utf-8')
        except OSError as exc:
            raise CliError(f'cannot write {args.write}: {exc.strerror or exc}') from None
        print(f'wrote {args.write}', file=sys.stderr)
        return 0
    sys.stdout.write(text)
    return 0


def register(sub) -> None:
    """Add the hidden ``parameters-doc``."""
    p = sub.add_parser('parameters-doc', help=argparse.SUPPRESS,
                       description='Print the parameter reference (docs/parameters.md) '
                       'generated from the parameter table.')
    group = p.add_mutually_exclusive_group()
    group.add_argument('--write', metavar='FILE', help='write it to FILE')
    group.add_argument('--check', metavar='FILE', help='exit 1 when FILE differs from it')
    p.set_defaults(func=cmd_parameters_doc)
