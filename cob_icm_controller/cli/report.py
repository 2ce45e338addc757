"""``cob-icm report``: one self-contained HTML page of a bag, a sim run or a scenario."""

from __future__ import annotations

from typing import Any

from ..plots.report import add_parser

ORDER = 40


def register(subparsers: Any) -> None:
    """Add ``report`` to ``cob-icm``'s subcommands."""
    add_parser(subparsers)
