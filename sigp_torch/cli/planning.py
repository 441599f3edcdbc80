"""``sigp plan`` and ``sigp benchmark``: their arguments and commands."""
import json
import sys

from ..cli_types import SIGP_HELP, planner_changes, positive_int
from ..config import OVERLAP_MODES, POINTWISE_METHODS, SELECTION_MODES, SIGPConfig

__all__ = ["add_parsers", "cmd_plan", "cmd_benchmark", "OBJECTIVES"]


#: What ``score`` is, per selection mode (``sigp plan`` prints it).
OBJECTIVES = {
    "star": "log alpha of the star joint basis: log w_robot + sum_i log w_i + beta sum_i log Lambda(robot, i)",
    "sampled": "log alpha (star objective) of the best of the sampled joint bases",
    "full": "log alpha of the FULL joint objective, which adds the pedestrian-pedestrian terms "
            "beta sum_{i<j} log Lambda(i, j) (not comparable with the star score)",
}


def _planner(args):
    from ..planner import SIGPPlanner

    if getattr(args, "checkpoint", None):
        from ..checkpoint import load_crowd_model

        # the checkpoint's learned crowd model on the default robot side, with the navigation
        # settings tuned with it (the --sigp items below are applied after them)
        planner = load_crowd_model(args.checkpoint)
    else:
        planner = SIGPPlanner(SIGPConfig())
    changes = planner_changes(args)
    return planner.replace(**changes) if changes else planner


def cmd_plan(args) -> int:
    from ..scenes import demo_scene

    planner = _planner(args)
    warm = planner.warmup()  # the one-off first-call cost, so that the time printed is a plan's
    rh, goal, peds, mask = demo_scene(planner.config.torch_dtype)
    out = planner.plan(rh, goal, peds, mask)
    result = {"velocity": out.velocity.tolist(), "robot_basis": int(out.robot_basis),
              "ped_bases": out.ped_bases.tolist(), "score": float(out.score),
              "log_normaliser": float(out.log_normaliser), "method": out.method,
              "robot_mean": out.robot_mean.tolist(), "seconds": out.seconds, "warmup_seconds": warm,
              "objective": OBJECTIVES[planner.config.selection],
              "config": {k: getattr(planner.config, k) for k in ("overlap", "selection", "pointwise_method",
                                                                  "safety_horizon", "max_collision_prob")}}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        v = result["velocity"]
        print(f"velocity ({v[0]:+.3f}, {v[1]:+.3f}) m/s  robot basis {result['robot_basis']}  "
              f"pedestrian bases {result['ped_bases']}  score {result['score']:.3f}  [{result['method']}] "
              f"in {1e3 * out.seconds:.2f} ms (after a {warm:.2f} s warm-up)")
        print(f"score = {result['objective']}")
    return 0


def cmd_benchmark(args) -> int:
    from ..benchmark import markdown, run_benchmark

    sizes = tuple(int(s) for s in args.sizes.split(","))
    log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if not args.quiet else None
    result = run_benchmark(sizes=sizes, scenes=args.scenes, repeats=args.repeats, threads=args.threads,
                           brute_force_limit=args.brute_force_limit, progress=log, aoti=args.aoti)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(markdown(result))
    return 0


def add_parsers(subparsers) -> None:
    """Add ``plan`` and ``benchmark`` to the ``sigp`` subparsers."""
    p = subparsers.add_parser("plan", help="plan one step in a small built-in scene")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--overlap", choices=OVERLAP_MODES)
    p.add_argument("--selection", choices=SELECTION_MODES)
    p.add_argument("--pointwise-method", dest="pointwise_method", choices=POINTWISE_METHODS)
    p.add_argument("--checkpoint", help="learned crowd model from a checkpoint (.pt, or a shipped name: 'default', "
                   "'sim_crowdnav_pp', ...) on the default robot side; default: heuristic priors")
    p.add_argument("--sigp", action="append", default=[], metavar="KEY=VALUE", help=SIGP_HELP)
    p.set_defaults(func=cmd_plan)

    b = subparsers.add_parser("benchmark", help="time plan() per selection mode on one thread")
    b.add_argument("--json", action="store_true")
    b.add_argument("--sizes", default="1,4,14,32,64,100", help="comma-separated numbers of pedestrians")
    b.add_argument("--scenes", type=positive_int, default=5, help="random scenes per size")
    b.add_argument("--repeats", type=positive_int, default=20, help="timed plans per size and mode")
    b.add_argument("--threads", type=positive_int, default=1)
    b.add_argument("--brute-force-limit", dest="brute_force_limit", type=float, default=5e6,
                   help="enumerate all joint bases when L*K^n is at most this")
    b.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    b.add_argument("--no-aoti", dest="aoti", action="store_false",
                   help="skip the AOTInductor row of the export latency (its compile takes 1-2 min)")
    b.set_defaults(func=cmd_benchmark)
