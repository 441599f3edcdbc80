"""``sigp convert``: people tracks of a ROS 2 bag / MCAP file as a ``frame ped x y`` file.

The tracks are read by :mod:`sigp_torch.data.bags` (the same rows ``sigp evaluate
--bag`` and ``sigp simulate --bag`` use) and resampled to the planner's 0.4 s step:
frame ``10 * k`` is ``k * 0.4`` s after the first message with a person, so the
file loads with the default ``frame_step`` 10 and 0.4 s per step everywhere.
"""
import argparse
import sys

from .common import add_bag_arguments

__all__ = ["add_parsers", "cmd_convert"]


def add_parsers(subparsers) -> None:
    """Add ``convert`` to the ``sigp`` subparsers."""
    p = subparsers.add_parser(
        "convert",
        help="people tracks of a ROS 2 bag or MCAP file -> a 'frame ped x y' file (0.4 s steps)",
        description="Read the people on one topic of a ROS 2 bag (sqlite3 or mcap storage) or a plain MCAP "
                    "file and write them as 'frame ped x y' rows, each track linearly resampled to 0.4 s "
                    "steps (frame 10*k at k*0.4 s after the first message with a person).",
    )
    add_bag_arguments(p, required=True)
    p.add_argument("--out", required=True, metavar="FILE", help="output file ('-': stdout)")
    p.set_defaults(func=cmd_convert)


def cmd_convert(args: argparse.Namespace) -> int:
    from ..data.bags import bag_source_from_args, write_rows

    try:
        rec = bag_source_from_args(args).load()
    except ValueError as err:
        print(f"sigp convert: error: {err}", file=sys.stderr)
        return 2
    rows = write_rows(rec, args.out)
    lo, hi = rec.frame_range
    print(f"sigp convert: {rows} rows, {rec.num_peds} people, frames {lo}..{hi} (0.4 s per 10 frames) "
          f"-> {args.out}", file=sys.stderr)
    return 0
