"""The ``sigp`` command line: ``plan``, ``benchmark`` and, where installed,
``simulate``/``demo`` (navigation) and ``evaluate`` (prediction)."""
import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional

from .cli_types import positive_int
from .config import OVERLAP_MODES, POINTWISE_METHODS, SELECTION_MODES, SIGPConfig


#: What ``score`` is, per selection mode (``sigp plan`` prints it).
OBJECTIVES = {
    "star": "log alpha of the star joint basis: log w_robot + sum_i log w_i + beta sum_i log Lambda(robot, i)",
    "sampled": "log alpha (star objective) of the best of the sampled joint bases",
    "full": "log alpha of the FULL joint objective, which adds the pedestrian-pedestrian terms "
            "beta sum_{i<j} log Lambda(i, j) (not comparable with the star score)",
}


def _planner(args):
    from .planner import SIGPPlanner

    if getattr(args, "checkpoint", None):
        from .checkpoint import load_crowd_model

        # the checkpoint's learned crowd model on the default robot side
        planner = load_crowd_model(args.checkpoint)
    else:
        planner = SIGPPlanner(SIGPConfig())
    changes = {k: getattr(args, k) for k in ("overlap", "selection", "pointwise_method") if getattr(args, k, None)}
    return planner.replace(**changes) if changes else planner


def cmd_plan(args) -> int:
    from .scenes import demo_scene

    planner = _planner(args)
    warm = planner.warmup()  # the one-off first-call cost, so that the time printed is a plan's
    rh, goal, peds, mask = demo_scene(planner.config.torch_dtype)
    out = planner.plan(rh, goal, peds, mask)
    result = {"velocity": out.velocity.tolist(), "robot_basis": int(out.robot_basis),
              "ped_bases": out.ped_bases.tolist(), "score": float(out.score),
              "log_normaliser": float(out.log_normaliser), "method": out.method,
              "robot_mean": out.robot_mean.tolist(), "seconds": out.seconds, "warmup_seconds": warm,
              "objective": OBJECTIVES[planner.config.selection],
              "config": {k: getattr(planner.config, k) for k in ("overlap", "selection", "pointwise_method")}}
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
    from .benchmark import markdown, run_benchmark

    sizes = tuple(int(s) for s in args.sizes.split(","))
    log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if not args.quiet else None
    result = run_benchmark(sizes=sizes, scenes=args.scenes, repeats=args.repeats, threads=args.threads,
                           brute_force_limit=args.brute_force_limit, progress=log, aoti=args.aoti)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(markdown(result))
    return 0


def _training_cli():
    """The Lightning entry point: ``sigp_torch.training`` in an install, the repository's ``training``
    in a source checkout (both are the repository's ``training/`` folder)."""
    try:
        from .training import cli as training_cli
    except ImportError as err:
        if "lightning" in str(err):
            raise ValueError("training needs the train extra: pip install 'sigp-torch[train]'") from None
        try:
            from training import cli as training_cli  # type: ignore[no-redef]
        except ImportError:
            raise ValueError("the training code is not installed (sigp_torch.training is missing)") from None
    return training_cli


def resolve_config_args(argv: List[str]) -> List[str]:
    """``--config NAME`` values that are not files but name a shipped config
    (``train/base.yaml`` or ``configs/train/base.yaml``) become that file's path."""
    from .resources import bundled

    out = list(argv)
    for i, a in enumerate(out):
        value, prefix = None, ""
        if a == "--config" and i + 1 < len(out):
            continue
        if i > 0 and out[i - 1] == "--config":
            value = a
        elif a.startswith("--config="):
            value, prefix = a.split("=", 1)[1], "--config="
        if value is None or Path(value).is_file():
            continue
        rel = value[len("configs/"):] if value.startswith("configs/") else value
        try:
            shipped = bundled("configs") / rel
        except FileNotFoundError:
            continue
        if shipped.is_file():
            out[i] = prefix + str(shipped)
    return out


def cmd_train(args) -> int:
    rest = list(args.lightning_args)
    if rest and rest[0] == "--":
        rest = rest[1:]
    training_cli = _training_cli()
    training_cli.main(resolve_config_args(rest))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sigp", description="Sparse Interacting Gaussian Processes for crowd navigation")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan one step in a small built-in scene")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--overlap", choices=OVERLAP_MODES)
    p.add_argument("--selection", choices=SELECTION_MODES)
    p.add_argument("--pointwise-method", dest="pointwise_method", choices=POINTWISE_METHODS)
    p.add_argument("--checkpoint", help="learned crowd model from a checkpoint (.pt, or 'default' for the "
                   "shipped one) on the default robot side; default: heuristic priors")
    p.set_defaults(func=cmd_plan)

    b = sub.add_parser("benchmark", help="time plan() per selection mode on one thread")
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

    t = sub.add_parser("train", help="fit the crowd model with Lightning (LightningCLI: fit/validate, --config)",
                       description="Runs the LightningCLI of the training code with the remaining arguments, "
                       "e.g. 'sigp train fit --config train/base.yaml --config train/zara1.yaml'. A --config "
                       "that is not a file but names a shipped config (train/..., configs/train/...) is "
                       "read from the installed package.")
    t.add_argument("lightning_args", nargs=argparse.REMAINDER, help="arguments for LightningCLI")
    t.set_defaults(func=cmd_train)

    for module in ("sigp_torch.sim.cli", "sigp_torch.evaluate", "sigp_torch.export", "sigp_torch.convert"):
        try:
            mod = __import__(module, fromlist=["add_subcommands"])
        except ImportError:
            continue
        if hasattr(mod, "add_subcommands"):
            mod.add_subcommands(sub)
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
