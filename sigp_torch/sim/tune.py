"""``sigp tune``: choose robot-side defaults on tuning seeds, apart from reporting.

A plain grid over ``SIGPConfig`` fields, every combination run on the same
seeded episodes of one or more scenarios (the ``sigp`` planner; the harness
of ``sigp simulate``), ranked by mean success, then mean collision (lower),
then mean navigation time (lower)::

    sigp tune --scenario circle_crossing,circle_crossing_dense --episodes 100 --seed 500 \\
        --grid max_collision_prob=0.02,0.05,0.1 --grid safety_horizon=0.8,1.2,2.0

The seed is a *tuning* seed: report the chosen values with ``sigp simulate``
at other seeds (this project tunes at 500 and reports at 1000 and 2000).
"""
import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

#: The run seed this project tunes its defaults at (reports use other seeds).
TUNING_SEED = 500


def parse_grid(items: Optional[Sequence[str]]) -> Dict[str, List[Any]]:
    """``["key=v1,v2", ...]`` -> ``{key: [v1, v2]}`` (values read as YAML)."""
    import yaml

    grid: Dict[str, List[Any]] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--grid expects KEY=V1,V2,..., got {item!r}")
        key, vals = item.split("=", 1)
        values = [yaml.safe_load(v) for v in vals.split(",") if v.strip()]
        if not values:
            raise ValueError(f"--grid {key.strip()}: no values")
        grid[key.strip()] = values
    return grid


def rank_key(row: Dict[str, Any]):
    return (-row["success"], row["collision"], row["nav_time"] if row["nav_time"] is not None else 1e9)


def run_grid(scenarios: Sequence[str], grid: Dict[str, List[Any]], episodes: int, seed: int, workers: int = 1,
             fixed: Optional[Dict[str, Any]] = None, progress=None) -> List[Dict[str, Any]]:
    """Every combination of ``grid`` (plus ``fixed`` overrides) on every scenario;
    rows sorted best first (``rank_key``)."""
    from sigp_torch.config import SIGPConfig

    from .harness import run_benchmark, summarise
    from .scenarios import load_scenario

    keys = list(grid)
    known = {f for f in SIGPConfig.__dataclass_fields__}
    bad = [k for k in keys + list(fixed or {}) if k not in known]
    if bad:
        raise ValueError(f"unknown SIGPConfig field(s) {bad}")
    loaded = {name: load_scenario(name, {}) for name in scenarios}
    rows = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        overrides = dict(fixed or {})
        overrides.update(dict(zip(keys, combo)))
        SIGPConfig(**overrides)  # a bad value fails before any episode
        per: Dict[str, Dict[str, Any]] = {}
        for name, scn in loaded.items():
            t0 = time.perf_counter()
            res = run_benchmark(scn, ["sigp"], episodes, seed, workers=max(1, workers),
                                planner_options={"sigp_overrides": overrides})
            s = summarise(res)["sigp"]
            nav = s["nav_time"].value
            per[name] = {"success": float(s["success"].value), "collision": float(s["collision"].value),
                         "nav_time": None if nav is None or nav != nav else float(nav),
                         "seconds": time.perf_counter() - t0}
        times = [v["nav_time"] for v in per.values() if v["nav_time"] is not None]
        rows.append({"overrides": dict(zip(keys, combo)),
                     "success": sum(v["success"] for v in per.values()) / len(per),
                     "collision": sum(v["collision"] for v in per.values()) / len(per),
                     "nav_time": sum(times) / len(times) if times else None, "scenarios": per})
        if progress is not None:
            progress(f"{rows[-1]['overrides']}: success {rows[-1]['success']:.3f}, "
                     f"collision {rows[-1]['collision']:.3f}; " + "; ".join(
                         f"{k} {v['success']:.3f}/{v['collision']:.3f}/{v['nav_time'] or float('nan'):.2f} s"
                         for k, v in per.items()))
    return sorted(rows, key=rank_key)


def cmd_tune(args: argparse.Namespace) -> int:
    from ..cli_types import config_overrides, tuplify as _tuplify

    try:
        grid = {k: [_tuplify(v) for v in vals] for k, vals in parse_grid(args.grid).items()}
        fixed = config_overrides(args.sigp)
        scenarios = [s.strip() for s in args.scenario.split(",") if s.strip()]
        if args.episodes < 1:
            raise ValueError("--episodes must be >= 1")
        log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
        rows = run_grid(scenarios, grid, args.episodes, args.seed, args.workers, fixed, progress=log)
    except (ValueError, FileNotFoundError) as err:
        print(f"sigp tune: {err}", file=sys.stderr)
        return 2
    print(f"tuning seed {args.seed}, {args.episodes} episodes per scenario ({', '.join(scenarios)}), best first:")
    print("| rank | " + " | ".join(grid) + " | success | collision | nav time (s) |")
    print("|---:|" + "---|" * len(grid) + "---:|---:|---:|")
    for i, r in enumerate(rows, 1):
        nav = "-" if r["nav_time"] is None else f"{r['nav_time']:.2f}"
        print(f"| {i} | " + " | ".join(str(r["overrides"][k]) for k in grid)
              + f" | {r['success']:.3f} | {r['collision']:.3f} | {nav} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"seed": args.seed, "episodes": args.episodes, "scenarios": scenarios,
                                               "rows": rows}, indent=2) + "\n", encoding="utf-8")
    return 0
