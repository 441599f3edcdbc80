"""The ``sigp`` command line, the one place where every command's arguments are
defined (one module per command group; the work lives in the role modules):

- :mod:`.planning`: ``plan``, ``benchmark``;
- :mod:`.train`: ``train`` (LightningCLI of the training code);
- :mod:`.simulate`: ``simulate``, ``demo`` (closed-loop navigation);
- :mod:`.scenario_tools`: ``tune``, ``unwinnable``;
- :mod:`.evaluate`: ``evaluate`` (prediction benchmark);
- :mod:`.export`: ``export`` (TorchScript / torch.export);
- :mod:`.convert`: ``convert`` (robot recordings to ``frame ped x y`` files);
- :mod:`.common`: flags shared by several commands (``--bag`` and its fields).

``sigp`` (the console script), ``python -m sigp_torch``, ``python -m sigp_torch.cli``
and the ``python -m`` entry points of :mod:`sigp_torch.export`, :mod:`sigp_torch.evaluate`,
:mod:`sigp_torch.convert`, :mod:`sigp_torch.sim` and :mod:`sigp_torch.sim.unwinnable`
all run :func:`main`.
"""
import argparse
import sys
from typing import List, Optional

from . import convert, evaluate, export, planning, scenario_tools, simulate, train
from .planning import OBJECTIVES, cmd_benchmark, cmd_plan
from .train import cmd_train, resolve_config_args

__all__ = ["build_parser", "main", "cmd_plan", "cmd_benchmark", "cmd_train", "resolve_config_args", "OBJECTIVES"]

#: The command groups, in the order ``sigp --help`` lists their commands.
GROUPS = (planning, train, simulate, scenario_tools, evaluate, export, convert)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sigp", description="Sparse Interacting Gaussian Processes for crowd navigation")
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.add_parsers(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as err:
        # a user's mistake (bad value, missing or unreadable file): one line, exit code 2
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        print(f"sigp {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
