"""``sigp simulate`` and ``sigp demo`` under their old import path: the
arguments and commands are defined in :mod:`sigp_torch.cli.simulate` (the one
command line, :mod:`sigp_torch.cli`); this module re-exports them.
"""

from __future__ import annotations

from typing import Optional, Sequence

from ..cli import main as _sigp_main
from ..cli import scenario_tools as _scenario_tools
from ..cli.simulate import (  # noqa: F401 (re-exported)
    ProgressBar,
    _parse_kv,
    _run,
    add_parsers,
    cmd_demo,
    cmd_simulate,
    format_table,
    results_json,
    run_with_bag,
)

__all__ = ["add_subcommands", "main", "cmd_simulate", "cmd_demo", "run_with_bag", "format_table", "results_json",
           "ProgressBar"]


def add_subcommands(subparsers) -> None:
    """Add ``simulate``, ``demo``, ``tune`` and ``unwinnable`` to an argparse subparsers object."""
    add_parsers(subparsers)
    _scenario_tools.add_parsers(subparsers)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``sigp`` itself (:func:`sigp_torch.cli.main`)."""
    return _sigp_main(None if argv is None else list(argv))
