"""``sigp simulate`` and ``sigp demo``: their arguments and the glue that runs
them (the closed-loop harness is :mod:`sigp_torch.sim.harness`, the table and
JSON :mod:`sigp_torch.sim.report`). :mod:`sigp_torch.sim.cli` re-exports the
names here; ``python -m sigp_torch.sim`` runs ``sigp``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Optional, Sequence

from ..cli_types import config_overrides, parse_kv as _parse_kv, positive_int
from ..sim.report import format_table, results_json
from .common import add_bag_arguments

__all__ = ["add_parsers", "cmd_simulate", "cmd_demo", "run_with_bag", "format_table", "results_json", "ProgressBar"]


class ProgressBar:
    """A plain progress bar on stderr (``\\r`` redraws on a terminal, a line
    every 10 % otherwise)."""

    def __init__(self, label: str = "episodes", stream=None, enabled: bool = True, width: int = 30):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.width = width
        self.t0 = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = done / total
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / done * (total - done) if done else math.nan
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        eta_s = f"eta {eta:5.0f}s" if math.isfinite(eta) else "eta     ?"
        text = f"[{bar}] {done}/{total} {self.label} {elapsed:5.0f}s {eta_s}"
        if self.tty:
            self.stream.write("\r" + text + ("\n" if done == total else ""))
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self._last_decile or done == total:
                self._last_decile = decile
                self.stream.write(text + "\n")
                self.stream.flush()


# ----------------------------------------------------------------------------
# Arguments
# ----------------------------------------------------------------------------


def _add_run_args(p: argparse.ArgumentParser, *, demo: bool) -> None:
    p.add_argument("--seed", type=int, default=0, help="run seed (episode i uses a seed derived from it)")
    p.add_argument("--workers", type=positive_int, default=(min(2, os.cpu_count() or 1) if demo else 1),
                   help="episodes in parallel processes")
    p.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH",
                   help="machine-readable results (stdout when no PATH is given)")
    p.add_argument("--checkpoint", default=None,
                   help="learned crowd model for sigp/sigp-paper: a checkpoint path or a shipped name ('default', "
                        "'sim_crowdnav_pp', the folds 'eth' ... 'zara2'); "
                        "default: heuristic priors")
    p.add_argument("--sigp", action="append", metavar="KEY=VALUE",
                   help="SIGPConfig override (YAML value), repeatable, e.g. --sigp num_samples=500")
    p.add_argument("--uniform-radius", action="store_true",
                   help="sIGP planners assume every person has the scenario's human radius "
                        "(default: each person's own radius, as observed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_parsers(subparsers) -> None:
    """Add ``simulate`` and ``demo`` to the ``sigp`` subparsers."""
    from ..sim.controllers import planner_names
    from ..sim.scenarios import scenario_names

    sim = subparsers.add_parser(
        "simulate",
        help="closed-loop navigation benchmark in a simulated crowd",
        description="Run planners on the same seeded episodes of a scenario and print a metrics table.",
    )
    sim.add_argument("--scenario", default="circle_crossing",
                     help=f"name ({', '.join(scenario_names())}) or a YAML path; social_force_*: "
                     "social force people (a visible robot repels them), crowdnav_pp: CrowdNav++'s "
                     "20 goal-changing humans seen within 5 m")
    sim.add_argument("--planner", default="sigp",
                     help=f"comma-separated planners ({', '.join(planner_names())})")
    sim.add_argument("--episodes", type=positive_int, default=10)
    sim.add_argument("--visible", action=argparse.BooleanOptionalAction, default=None,
                     help="the humans see the robot and avoid it (ORCA crowds: as one of their agents; "
                     "social-force crowds: it repels them; default: the scenario's setting)")
    sim.add_argument("--plot", default=None, metavar="DIR", help="write trajectories.png and metrics.png")
    sim.add_argument("--plot-episodes", type=int, default=3, help="episodes per planner in the trajectory plot")
    sim.add_argument("--log", default=None, metavar="DIR",
                     help="one MCAP file per episode, DIR/<planner>_<index>.mcap (Foxglove schemas, JSON): robot, "
                     "people, goal, the chosen GP mean and 1-sigma tube per step; --json's episodes name them")
    sim.add_argument("--tracks", default=None, metavar="DIR",
                     help="the simulated people's true tracks, one 'frame ped x y' file per episode, "
                     "DIR/<scenario>_seed<seed>_<planner>_<index>.txt, resampled at 0.4 s like ETH/UCY (for "
                     "sigp evaluate --data DIR or training)")
    sim.add_argument("--animate", nargs="?", const="", default=None, metavar="DIR",
                     help="a GIF (and MP4 with ffmpeg) of each plotted episode (--plot-episodes per planner), "
                     "one frame per state (steps + 1), into DIR/<planner>_<index>.gif (default DIR: --plot's)")
    sim.add_argument("--max-steps", type=int, default=None, help="cap on simulation steps per episode")
    sim.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="scenario override (dotted keys, YAML values), e.g. --set num_humans=10 "
                     "--set observation.noise_std=0.05")
    sim.add_argument("--robot", default=None, metavar="PROFILE",
                     help="robot profile (configs/robots: default, differential_drive, large_omni, or a YAML "
                     "file): the simulated robot's radius, speed, acceleration and kinematics, and the "
                     "planner's safety margin (--set robot.* still wins)")
    sim.add_argument("--data", "--data-dir", dest="data_dir", default=None, metavar="DIR",
                     help="replay: any directory of whitespace-separated 'frame ped x y' files")
    add_bag_arguments(sim)  # replay: --bag FILE --topic T [--mapping FILE] instead of --data
    _add_run_args(sim, demo=False)
    sim.set_defaults(func=cmd_simulate)

    demo = subparsers.add_parser(
        "demo",
        help="circle_crossing: sigp vs predict-then-act vs orca, table and pictures",
        description="A short comparison on circle_crossing (writes pictures to --out).",
    )
    demo.add_argument("--episodes", type=positive_int, default=20)
    demo.add_argument("--out", default="out/demo", help="directory for the pictures and results.json")
    demo.add_argument("--planner", default="sigp,predict-then-act,orca", help=argparse.SUPPRESS)
    demo.add_argument("--max-steps", type=int, default=None, help=argparse.SUPPRESS)
    _add_run_args(demo, demo=True)
    demo.set_defaults(func=cmd_demo)


# ----------------------------------------------------------------------------
# Commands
# ----------------------------------------------------------------------------


def _run(
    *,
    scenario_name: str,
    planners_arg: str,
    episodes: int,
    seed: int,
    visible: Optional[bool],
    workers: int,
    json_path: Optional[str],
    plot_dir: Optional[str],
    plot_episodes: int,
    checkpoint: Optional[str],
    sigp_items: Optional[Sequence[str]],
    set_items: Optional[Sequence[str]],
    data_dir: Optional[str],
    max_steps: Optional[int],
    progress: bool,
    log_dir: Optional[str] = None,
    animate_dir: Optional[str] = None,
    tracks_dir: Optional[str] = None,
    stop: Any = None,
    uniform_radius: bool = False,
) -> int:
    from ..sim.controllers import planner_names
    from ..sim.harness import run_benchmark, summarise
    from ..sim.scenarios import load_scenario

    err = sys.stderr
    planners = [p.strip() for p in planners_arg.split(",") if p.strip()]
    valid = planner_names()
    bad = [p for p in planners if p not in valid]
    if not planners or bad:
        print(f"sigp: unknown planner {', '.join(map(repr, bad)) or '(none)'}; valid: {', '.join(valid)}", file=err)
        return 2
    if episodes < 1:
        print("sigp: --episodes must be >= 1", file=err)
        return 2
    try:
        overrides = _parse_kv(set_items, "--set")
        scenario = load_scenario(scenario_name, overrides)
        if data_dir is not None:
            if not hasattr(scenario, "data_dir"):
                raise ValueError(f"--data: scenario {scenario.name!r} ({scenario.kind}) replays no recordings")
            if not Path(data_dir).is_dir():
                raise ValueError(f"--data: not a directory: {data_dir}")
            scenario = load_scenario(scenario_name, {**overrides, "data_dir": data_dir})
        sigp_overrides = config_overrides(sigp_items)
    except (ValueError, FileNotFoundError) as exc:
        print(f"sigp: {exc}", file=err)
        return 2
    options: dict[str, Any] = {}
    if sigp_overrides:
        options["sigp_overrides"] = sigp_overrides
    if checkpoint:
        options["checkpoint"] = checkpoint
    if uniform_radius:
        options["peds_radius"] = False
    from ..output_paths import OutputPathError, check_output_dir, check_output_file
    from ..sim.harness import BenchmarkInterrupted
    from ..sim.interrupt import paired_results, partial_fields, partial_note, unpaired_indices

    try:  # before any episode: an output that cannot be written fails now, not after the run
        if json_path not in (None, "-"):
            check_output_file(json_path, "--json")
        for flag, folder in (("--plot", plot_dir), ("--log", log_dir), ("--animate", animate_dir),
                             ("--tracks", tracks_dir)):
            if folder is not None:
                check_output_dir(folder, flag)
    except OutputPathError as exc:
        print(f"sigp: {exc}", file=err)
        return 2
    bar = ProgressBar(enabled=progress)
    t0 = time.perf_counter()
    stopped: Optional[BenchmarkInterrupted] = None
    try:
        results = run_benchmark(
            scenario, planners, episodes, seed, visible=visible, max_steps=max_steps,
            workers=max(1, workers), planner_options=options, progress=bar,
        )
    except BenchmarkInterrupted as exc:  # SIGINT / SIGTERM: the finished episodes, written marked partial
        results, stopped = exc.results, exc
        if exc.done == exc.total:  # the signal came after the last episode: the results are complete
            stopped = None
        if progress and bar.tty:
            err.write("\n")
    except (RuntimeError, ValueError, TypeError, FileNotFoundError) as exc:
        print(f"sigp: {exc}", file=err)
        return 2
    if stop is not None:
        stop.defer()  # the results are written in full, whatever signal comes now
    elapsed = time.perf_counter() - t0
    paired = paired_results(results)
    summary = summarise(paired)
    errors = sum(s.get("error_count", 0) for s in summary.values())

    vis = scenario.visible if visible is None else visible
    header = (
        f"scenario {scenario.name} ({scenario.kind}, {'visible' if vis and scenario.reactive else 'invisible'}"
        f" robot{'' if scenario.reactive else ', replayed crowd'}), {episodes} episodes, seed {seed}, "
        f"{elapsed:.1f} s"
    )
    signum = stopped.signum if stopped is not None else None
    partial = partial_note(results, paired, episodes, signum) if stopped is not None else None
    log_paths: dict = {}
    if log_dir is not None:
        from ..sim.episode_log import write_episode_logs

        log_paths = write_episode_logs(results, log_dir)
    track_paths: list = []
    if tracks_dir is not None:
        from ..sim.episode_tracks import write_episode_tracks

        track_paths = write_episode_tracks(results, tracks_dir, run=f"{scenario.name}_seed{seed}")
    payload = None
    if json_path is not None:
        payload = results_json(scenario, results, summary, seed=seed, visible=visible, elapsed=elapsed)
        payload = {**partial_fields(results, paired, episodes, signum), **payload}
        if stopped is not None:
            for p, left_out in unpaired_indices(results, paired).items():
                payload["planners"][p]["unpaired"] = left_out
        if log_paths:
            from ..sim.episode_log import attach_log_paths

            attach_log_paths(payload, log_paths)
    if json_path == "-":
        print(json.dumps(payload, indent=2))
        if partial:
            print(partial, file=err)
    else:
        print(header)
        if partial:
            print(partial)
        print()
        print(format_table(summary))
        if json_path is not None:
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            Path(json_path).write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
            print(f"\nresults: {json_path}")
    if errors:
        print(f"sigp: {errors} episode(s) ended in a controller error:", file=err)
        shown = 0
        for p, rs in results.items():
            for r in rs:
                if r.error and shown < 5:
                    print(f"  {p} #{r.index}: {r.error}", file=err)
                    shown += 1
    if stopped is not None and (plot_dir is not None or animate_dir is not None):
        print("sigp: stopped: no pictures or animations drawn", file=err)
        plot_dir = animate_dir = None
    if plot_dir is not None:
        from ..sim.plots import plot_run

        paths = plot_run(results, summary, plot_dir, episodes=plot_episodes)
        dest = sys.stdout if json_path != "-" else err
        print("pictures: " + ", ".join(str(p) for p in paths), file=dest)
    note = sys.stdout if json_path != "-" else err
    if log_paths:
        print(f"episode logs: {len(log_paths)} MCAP file(s) in {log_dir}", file=note)
    if tracks_dir is not None:
        print(f"people's tracks: {len(track_paths)} 'frame ped x y' file(s) in {tracks_dir}", file=note)
        others = sorted(set(Path(tracks_dir).glob("*.txt")) - {Path(t) for t in track_paths})
        if others:
            print(f"sigp simulate: warning: --tracks {tracks_dir} also holds {len(others)} other .txt file(s) "
                  f"({others[0].name}{', ...' if len(others) > 1 else ''}): training on or evaluating that folder "
                  "reads them too", file=sys.stderr)
    if animate_dir is not None:
        from ..sim.animate import animate_run

        paths = animate_run(results, animate_dir, episodes=plot_episodes)
        print("animations: " + ", ".join(str(p) for p in paths), file=note)
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    if getattr(args, "bag", None) is not None:  # replay of a robot recording: via a temporary --data
        return run_with_bag(args, cmd_simulate)
    animate_dir = args.plot if args.animate == "" else args.animate
    if args.animate == "" and args.plot is None:
        print("sigp: --animate needs a DIR (or --plot DIR)", file=sys.stderr)
        return 2
    try:
        robot_items, robot_sigp = _robot_items(getattr(args, "robot", None))
    except ValueError as exc:
        print(f"sigp: --robot: {exc}", file=sys.stderr)
        return 2
    from ..sim.interrupt import run_stoppable

    return run_stoppable(
        _run,
        log_dir=args.log,
        tracks_dir=args.tracks,
        animate_dir=animate_dir,
        scenario_name=args.scenario,
        planners_arg=args.planner,
        episodes=args.episodes,
        seed=args.seed,
        visible=args.visible,
        workers=args.workers,
        json_path=args.json,
        plot_dir=args.plot,
        plot_episodes=args.plot_episodes,
        checkpoint=args.checkpoint,
        sigp_items=robot_sigp + list(args.sigp or []),
        set_items=robot_items + list(args.set or []),
        data_dir=args.data_dir,
        max_steps=args.max_steps,
        progress=not args.no_progress,
        uniform_radius=args.uniform_radius,
    )


def _robot_items(profile: Optional[str]) -> tuple[list[str], list[str]]:
    """``--set`` and ``--sigp`` items of a robot profile (``--robot``)."""
    if profile is None:
        return [], []
    from ..robots import simulator_overrides

    scenario, sigp = simulator_overrides(profile)
    return [f"{k}={v}" for k, v in scenario.items()], [f"{k}={v}" for k, v in sigp.items()]


def cmd_demo(args: argparse.Namespace) -> int:
    from ..output_paths import OutputPathError, check_output_dir

    out = Path(args.out)
    try:
        check_output_dir(out, "--out")
    except OutputPathError as exc:
        print(f"sigp: {exc}", file=sys.stderr)
        return 2
    from ..sim.interrupt import run_stoppable

    return run_stoppable(
        _run,
        scenario_name="circle_crossing",
        planners_arg=args.planner,
        episodes=args.episodes,
        seed=args.seed,
        visible=None,
        workers=args.workers,
        json_path=args.json if args.json is not None else str(out / "results.json"),
        plot_dir=str(out),
        plot_episodes=3,
        checkpoint=args.checkpoint,
        sigp_items=args.sigp,
        set_items=None,
        data_dir=None,
        max_steps=args.max_steps,
        progress=not args.no_progress,
        uniform_radius=args.uniform_radius,
    )


# ----------------------------------------------------------------------------
# Robot recordings (``sigp simulate --scenario replay --bag FILE --topic T``)
# ----------------------------------------------------------------------------

#: Scenario settings of a bag's tracks: :mod:`sigp_torch.data.bags` puts them on
#: the 0.4 s grid, 10 frame ids per step, whatever the bag is called.
BAG_REPLAY_SET = ("frame_step=10", "frame_dt=0.4", "frame_dt_overrides={}")


def run_with_bag(args, run) -> int:
    """``--bag``: read the bag's tracks (``data.bags``), write them as
    ``<bag stem>.txt`` (``frame ped x y``) into a temporary directory and call
    ``run`` (``cmd_simulate``) with that directory as ``--data`` and
    :data:`BAG_REPLAY_SET` added to ``--set``. The episodes are those of
    ``--data`` on the same rows. A bad bag, topic or mapping: one line, exit 2."""
    import argparse
    import sys
    import tempfile

    from ..data.bags import bag_source_from_args, write_rows

    try:
        if getattr(args, "data_dir", None) is not None:
            raise ValueError("give either --data DIR or --bag FILE, not both")
        _check_replays(args)
        rec = bag_source_from_args(args).load()
    except ValueError as exc:
        print(f"sigp: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="sigp-bag-") as tmp:
        write_rows(rec, Path(tmp) / f"{rec.name}.txt")
        sets = [*(args.set or []), *BAG_REPLAY_SET]
        return run(argparse.Namespace(**{**vars(args), "bag": None, "data_dir": tmp, "set": sets}))


def _check_replays(args) -> None:
    from ..sim.scenarios import load_scenario

    try:
        scn = load_scenario(args.scenario, _parse_kv(args.set, "--set"))
    except (ValueError, FileNotFoundError):
        return  # the run reports it
    if not hasattr(scn, "data_dir"):
        raise ValueError(f"--bag: scenario {scn.name!r} ({scn.kind}) replays no recordings; use --scenario replay")
