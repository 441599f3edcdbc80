"""``sigp export``: its arguments (the work is :func:`sigp_torch.export.cmd_export`)."""

__all__ = ["add_parsers"]


def add_parsers(subparsers) -> None:
    """Add ``export`` to the ``sigp`` subparsers."""
    from .. import export
    from ..cli_types import SIGP_HELP
    from ..config import OVERLAP_MODES, POINTWISE_METHODS, SELECTION_MODES

    parser = subparsers.add_parser("export", help="export the planner as TorchScript (or torch.export) for deployment",
                                   description=export.__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default="default",
                        help="crowd model: a checkpoint file, a shipped name ('default', the default; "
                             "'sim_crowdnav_pp', ...) or 'none' "
                             "(heuristic priors)")
    parser.add_argument("--robot", default=None, metavar="PROFILE",
                        help="robot profile: a shipped name (configs/robots: default, differential_drive, "
                             "large_omni) or a YAML file; default: the default robot")
    parser.add_argument("--out", help="output file (.pt for torchscript, .pt2 for export and aoti)")
    parser.add_argument("--format", choices=export.FORMATS, default="torchscript")
    parser.add_argument("--overlap", choices=OVERLAP_MODES, help="override the checkpoint's overlap mode")
    parser.add_argument("--pointwise-method", dest="pointwise_method", choices=POINTWISE_METHODS)
    parser.add_argument("--selection", choices=SELECTION_MODES, help="override the checkpoint's selection mode")
    parser.add_argument("--sigp", action="append", default=[], metavar="KEY=VALUE", help=SIGP_HELP)
    parser.add_argument("--parity", type=int, metavar="N", default=0,
                        help="check the exported module against SIGPPlanner.plan on N random scenes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the parity scenes")
    parser.add_argument("--max-peds", dest="max_peds", type=int, default=40, help="parity scenes: n in [0, max]")
    parser.add_argument("--peds-radius", dest="peds_radius", action="store_true",
                        help="export/aoti: the program takes each person's radius (n,) as a fifth input "
                             "(TorchScript always accepts it); --parity then draws radii too")
    parser.add_argument("--json", action="store_true", help="print the parity result as JSON")
    parser.set_defaults(func=export.cmd_export)
