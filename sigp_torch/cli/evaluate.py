"""``sigp evaluate``: its arguments (the work is :func:`sigp_torch.evaluate.cmd_evaluate`)."""

from .common import add_bag_arguments

__all__ = ["add_parsers"]


def add_parsers(subparsers) -> None:
    """Add ``evaluate`` to the ``sigp`` subparsers."""
    from ..evaluate import cmd_evaluate

    p = subparsers.add_parser(
        "evaluate",
        help="prediction benchmark (ADE/FDE, minADE/minFDE@20, NLL) on ETH/UCY-style data",
        description="Evaluate a learned sIGP checkpoint against constant velocity, the untrained heuristic "
                    "sIGP and the learned sIGP without interaction, on the same focal windows. The focal agent "
                    "is predicted; its nearest complete neighbour plays the ego (robot) with its own goal.",
    )
    p.add_argument("--checkpoint", default=None,
                   help="planner checkpoint: a path or a shipped name (default: the shipped default; 'none': "
                        "the heuristic crowd model "
                        "of the navigation defaults, what sigp simulate uses without --checkpoint)")
    p.add_argument("--data", default=None, metavar="DIR", help="folder (or file) of frame/ped/x/y recordings")
    p.add_argument("--split", default=None, metavar="SCENE",
                   help="evaluate the test part of a leave-one-out fold (eth, hotel, univ, zara1, zara2)")
    p.add_argument("--obs", type=int, default=8, help="observed steps")
    p.add_argument("--pred", type=int, default=12, help="predicted steps (must equal the checkpoint's horizon)")
    p.add_argument("--top", type=int, default=20, help="minADE/minFDE over this many most likely bases")
    p.add_argument("--max-neighbours", type=int, default=12, help="crowd size cap per window (nearest first)")
    p.add_argument("--stride", type=int, default=1, help="use every STRIDE-th start frame")
    p.add_argument("--batch-size", type=int, default=16, help="windows per batch (small batches stay in cache)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: on busy shared cores more threads spin waiting for each "
                        "other; 0: torch's default)")
    p.add_argument("--no-baselines", action="store_true", help="only the learned model")
    p.add_argument("--by-step", action="store_true",
                   help="also each future step's most likely error and the NLL of the true position at that "
                        "step alone (calibration by horizon, e.g. at a planner's safety horizon)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the Markdown table")
    p.add_argument("--plot", default=None, metavar="DIR", help="write pictures of a few windows to DIR")
    p.add_argument("--plot-count", type=int, default=4)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_bag_arguments(p)  # --bag FILE --topic T [--mapping FILE]: windows of a robot recording
    p.set_defaults(func=cmd_evaluate)
