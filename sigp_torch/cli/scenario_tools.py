"""``sigp tune`` (a grid over SIGPConfig fields on tuning seeds; the work is
:mod:`sigp_torch.sim.tune`) and ``sigp unwinnable`` (the share of unwinnable
episode layouts of a scenario; :mod:`sigp_torch.sim.unwinnable`)."""
import argparse

from ..cli_types import positive_int

__all__ = ["add_parsers", "cmd_unwinnable"]


def add_parsers(subparsers) -> None:
    """Add ``tune`` and ``unwinnable`` to the ``sigp`` subparsers."""
    _add_tune(subparsers)
    _add_unwinnable(subparsers)


def _add_tune(subparsers) -> None:
    from ..sim import tune
    from ..sim.tune import TUNING_SEED

    p = subparsers.add_parser("tune", help="grid-search SIGPConfig fields on tuning seeds (closed loop)",
                              description=tune.__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="circle_crossing", help="comma-separated scenario names")
    p.add_argument("--grid", action="append", metavar="KEY=V1,V2,...", required=True,
                   help="a SIGPConfig field and its candidate values (repeatable)")
    p.add_argument("--sigp", action="append", metavar="KEY=VALUE", help="fixed SIGPConfig override (repeatable)")
    p.add_argument("--episodes", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=TUNING_SEED, help=f"tuning run seed (default {TUNING_SEED})")
    p.add_argument("--workers", type=positive_int, default=1)
    p.add_argument("--json", default=None, metavar="PATH", help="write every row as JSON")
    p.set_defaults(func=tune.cmd_tune)


def _add_unwinnable(subparsers) -> None:
    ap = subparsers.add_parser("unwinnable", help="share of unwinnable episode layouts of a scenario",
                               description="Share of unwinnable episode layouts of a scenario.")
    ap.add_argument("--scenario", default="corridor")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    ap.add_argument("--data", "--data-dir", dest="data_dir", default=None, help="replay: data directory")
    ap.add_argument("--visible", action=argparse.BooleanOptionalAction, default=None)
    ap.add_argument("--list", action="store_true", help="print the flagged episodes")
    ap.set_defaults(func=cmd_unwinnable)


def cmd_unwinnable(args: argparse.Namespace) -> int:
    from ..cli_types import parse_kv as _parse_kv
    from ..sim.scenarios import load_scenario
    from ..sim.unwinnable import DEFAULT_HORIZON, unwinnable_share

    over = _parse_kv(args.set, "--set")
    if args.data_dir is not None:
        over["data_dir"] = args.data_dir
    scn = load_scenario(args.scenario, over)
    res = unwinnable_share(scn, args.episodes, args.seed, visible=args.visible)
    print(f"{scn.name}: {res['unwinnable']}/{res['episodes']} unwinnable ({100 * res['share']:.1f} %), "
          f"{res['threatened']}/{res['episodes']} with someone reaching the robot's start in the first "
          f"{DEFAULT_HORIZON:g} s ({100 * res['threatened_share']:.1f} %), seed {args.seed}")
    if args.list:
        for i, why in res["flagged"]:
            print(f"  #{i}: {why}")
    return 0
