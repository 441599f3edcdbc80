"""``sigp benchmark``: planning time and objective per selection mode.

Times ``SIGPPlanner.plan`` on one CPU thread for several crowd sizes, for
the star argmax (table and exact overlap), the paper's sampled selection and,
where it finishes, brute-force enumeration of all ``L K^n`` joint bases of the
same (star) objective. Reports the median and spread per case and the
objective each reached on the same scenes.
"""
import os
import shutil
import statistics
import tempfile
import time
from typing import Callable, Dict, List, Optional, Tuple

import torch

from . import core
from .config import SIGPConfig
from .planner import SIGPPlanner
from .scenes import random_scene
from .select import argmax_star, enumerate_full, logsumexp_star
from .validate import check_scene


def _times(fn, repeats: int, warmup: int = 2) -> List[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _alternating(calls: Dict[str, Callable[[], object]], reps: int, ts: Dict[str, List[float]],
                 cpu: Dict[str, List[float]], samples: Optional[Dict[str, int]] = None) -> None:
    """Time ``calls`` alternating call by call (two warm-up rounds, then ``reps``
    rounds; ``samples[name]`` timed calls of ``name`` per round, default 1), so that a
    change in the machine's load hits every one alike: wall-clock seconds appended to
    ``ts[name]``, the thread's CPU time (not counting the time other processes hold
    the core) to ``cpu[name]``."""
    for _ in range(2):  # warm-up
        for fn in calls.values():
            fn()
    for _ in range(reps):
        for name, fn in calls.items():
            for _ in range((samples or {}).get(name, 1)):
                c0 = time.thread_time()
                t0 = time.perf_counter()
                fn()
                ts[name].append(time.perf_counter() - t0)
                cpu[name].append(time.thread_time() - c0)


def _summary(ts: List[float]) -> Dict[str, float]:
    ts = sorted(ts)
    q = lambda p: ts[min(len(ts) - 1, int(round(p * (len(ts) - 1))))]  # noqa: E731
    return {"median_ms": 1e3 * statistics.median(ts), "p10_ms": 1e3 * q(0.1), "p90_ms": 1e3 * q(0.9),
            "min_ms": 1e3 * ts[0], "max_ms": 1e3 * ts[-1], "runs": len(ts)}


def stage_profile(planner: SIGPPlanner, scene, repeats: int = 20) -> Dict[str, float]:
    """Median milliseconds of each stage of one ``plan`` (the data flow)."""
    rh, rg, ph, pm = scene
    cfg = planner.config
    stages: Dict[str, float] = {}
    with torch.no_grad():
        stages["validate"] = statistics.median(_times(lambda: check_scene(rh, rg, ph, pm, cfg.torch_dtype), repeats))
        rh_, rg_, ph_, pm_ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:4]
        stages["robot_bases"] = statistics.median(_times(lambda: planner.robot_bases(rh_, rg_), repeats))
        stages["ped_bases"] = statistics.median(_times(lambda: planner.pedestrian_bases(ph_, pm_), repeats))
        rb = planner.robot_bases(rh_, rg_)
        pb = planner.pedestrian_bases(ph_, pm_)
        stages["log_overlap"] = statistics.median(_times(lambda: planner.log_lambda(rb, pb), repeats))
        _, _, lam, valid = planner.joint_terms(rh_, rg_, ph_, pm_)
        stages["argmax_star"] = statistics.median(_times(lambda: argmax_star(rb.log_w, pb.log_w, lam, valid), repeats))
        stages["logsumexp_star"] = statistics.median(
            _times(lambda: logsumexp_star(rb.log_w, pb.log_w, lam, valid), repeats))
        stages["plan_total"] = statistics.median(_times(lambda: planner.plan(rh, rg, ph, pm), repeats))
    return {k: 1e3 * v for k, v in stages.items()}


def brute_force_objective(planner: SIGPPlanner, rh, rg, ph, pm) -> torch.Tensor:
    """The best ``log alpha`` of one checked scene by enumerating every joint basis
    whose robot basis the chance constraint allows (``core.feasible_star``): the
    objective the star selection maximises exactly."""
    t = planner.terms(rh, rg, ph, pm)
    lw = core.feasible_star(planner.settings(), t).restricted_log_w
    return enumerate_full(lw[0], t.peds.log_w[0], t.log_lambda[0], None, t.valid[0])[2]


def run_benchmark(sizes=(1, 4, 14, 32, 64, 100), scenes: int = 5, repeats: int = 20,
                  brute_force_limit: float = 5e6, config: Optional[SIGPConfig] = None,
                  threads: int = 1, profile_n: int = 14, progress=None, latency_sizes: Tuple[int, ...] = (100,),
                  aoti: bool = True) -> Dict:
    """Run the benchmark; returns a JSON-able dict (see module doc)."""
    torch.set_num_threads(threads)
    cfg = config if config is not None else SIGPConfig()
    star = SIGPPlanner(cfg)
    variants = {
        "star": star,
        "star-exact": star.replace(pointwise_method="exact"),
        "sampled": star.replace(selection="sampled"),
    }
    rows = []
    for n in sizes:
        scene_list = [random_scene(n, cfg.history, cfg.dt, seed=1000 * n + s) for s in range(scenes)]
        objective: Dict[str, List[float]] = {name: [] for name in variants}
        objective["brute-force"] = []
        for name, planner in variants.items():
            ts: List[float] = []
            for sc in scene_list:
                reps = max(3, repeats // scenes) if name != "star-exact" else max(2, repeats // (2 * scenes))
                ts += _times(lambda: planner.plan(*sc), reps, warmup=1)
                out = planner.plan(*sc)
                objective[name].append(float(out.score))
            rows.append({"n": n, "selection": name, "L": cfg.num_robot_bases, "K": cfg.num_ped_bases,
                         "T": cfg.horizon, **_summary(ts), "objective": objective[name]})
            if progress is not None:
                progress(f"n={n:<4d} {name:<12s} median {rows[-1]['median_ms']:.2f} ms")
        joint = cfg.num_robot_bases * float(cfg.num_ped_bases) ** n
        if joint <= brute_force_limit:
            ts = []
            for sc in scene_list:
                rh, rg, ph, pm = check_scene(*sc, cfg.torch_dtype)[:4]
                with torch.no_grad():
                    t0 = time.perf_counter()
                    s = brute_force_objective(star, rh, rg, ph, pm)
                    ts.append(time.perf_counter() - t0)
                objective["brute-force"].append(float(s))
            rows.append({"n": n, "selection": "brute-force", "L": cfg.num_robot_bases, "K": cfg.num_ped_bases,
                         "T": cfg.horizon, "joint_bases": joint, **_summary(ts), "objective": objective["brute-force"]})
            if progress is not None:
                progress(f"n={n:<4d} brute-force  median {rows[-1]['median_ms']:.2f} ms ({joint:.3g} joint bases)")
        else:
            rows.append({"n": n, "selection": "brute-force", "joint_bases": joint, "skipped": True,
                         "reason": f"L*K^n = {joint:.3g} joint bases > limit {brute_force_limit:.3g}"})
        for r in rows:
            if r["n"] == n and r["selection"] == "brute-force" and not r.get("skipped"):
                r["equals_star_on_every_scene"] = all(
                    abs(a - b) <= 1e-4 * max(1.0, abs(b)) for a, b in zip(objective["star"], objective["brute-force"]))
            if r["n"] == n and r["selection"] == "sampled":
                r["star_ge_sampled_on_every_scene"] = all(
                    a >= b - 1e-4 * max(1.0, abs(b)) for a, b in zip(objective["star"], objective["sampled"]))
    prof_scene = random_scene(profile_n, cfg.history, cfg.dt, seed=7)
    tmp = tempfile.mkdtemp(prefix="sigp_benchmark_")
    try:  # the exported formats built once (the AOTInductor compile takes 1-2 min), timed twice
        built: Dict = {}
        runners = export_runners(star, aoti, tmp, built)
        sparsity = sparsity_ratios(star, scenes=scenes, runners=runners, built=built)
        latency = export_latency(star, n=profile_n, sizes=latency_sizes, aoti=aoti, runners=runners, built=built)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"threads": threads, "config": cfg.to_dict(), "scenes_per_n": scenes, "rows": rows,
            "profile": {"n": profile_n, "stages_ms": stage_profile(star, prof_scene)},
            "sparsity": sparsity, "export_latency": latency, "torch": torch.__version__}


#: The formats ``sparsity_ratios`` times against the dense pass besides eager ``plan``.
SPARSITY_FORMATS = ("scripted", "aoti")


def export_runners(planner: SIGPPlanner, aoti: bool, tmp: str, info: Dict) -> Dict:
    """The planner's callables by format: ``"eager"`` (``plan``), ``"scripted"``
    (TorchScript), ``"exported"`` (``torch.export``, run as ``export.load`` runs it:
    ``export_passes.direct_module``), ``"exported_module"`` (the same program's plain
    ``.module()``, what ``torch.export.load(path).module()`` gives) and, with
    ``aoti``, ``"aoti"`` (AOTInductor, compiled into ``tmp``). What a format
    records goes into ``info``: ``exported_nodes``, ``aoti_compile_s``, and
    ``"<name>_ms": None`` with ``"<name>_error"`` for one that cannot be exported
    (it is then left out of the result)."""
    from .export import ExportError, export_program, export_torchscript
    from .export_passes import direct_module, node_count

    runners = {"eager": planner.plan}
    program = None
    for name in ("scripted", "exported", "aoti"):
        if name == "aoti" and (not aoti or program is None):
            continue
        try:
            if name == "scripted":
                runners[name] = export_torchscript(planner)
            elif name == "exported":
                program = export_program(planner)
                info["exported_nodes"] = node_count(program)
                runners[name] = direct_module(program)
                runners["exported_module"] = program.module()
            else:
                runners[name] = _aoti_runner(planner, info, tmp)
        except ExportError as err:
            info[f"{name}_ms"] = None
            info[f"{name}_error"] = str(err)
    return runners


def sparsity_ratios(planner: SIGPPlanner, n: int = 14, n_large: int = 100, scenes: int = 5,
                    repeats: int = 20, runners: Optional[Dict] = None, built: Optional[Dict] = None) -> Dict:
    """Plan time against the dense work it avoids, measured in one run, one thread.

    ``plan_over_dense_pass``: median ``plan`` time at ``n`` over the median time
    of ONE dense pass of squared distances over its ``L x n x K x T`` step
    pairs (what any method that looks at every pair pays at least);
    ``large_over_small``: median plan time at ``n_large`` over that at ``n``,
    with the crowd's area grown with ``n`` (constant density: the scene radius
    scales with ``sqrt(n)``).

    ``runners`` (``export_runners``; ``built`` what it recorded): the formats of
    ``SPARSITY_FORMATS`` among them (TorchScript, and AOTInductor when it was
    compiled) are timed on the same scenes as the eager plan and the dense pass,
    the four alternating call by call, so that a change in the machine's load
    hits them alike: ``<name>_plan_ms`` and ``<name>_over_dense_pass``, and for a
    format that could not be built ``<name>_plan_ms: None`` and its
    ``<name>_error``. ``runs``: timed calls per format at ``n``. The same ratios
    of the thread's CPU time (``*_cpu_ms``, ``*_over_dense_pass_cpu``: not counting
    the time other processes of a shared machine hold the core) come with them.
    """
    cfg = planner.config
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    fmts = {name: fn for name, fn in (runners or {}).items() if name in SPARSITY_FORMATS}
    try:
        def scene_set(size: int):
            radius = 5.0 * (size / n) ** 0.5
            return [random_scene(size, cfg.history, cfg.dt, seed=31_000 + 97 * size + s, radius=radius,
                                 dtype=cfg.torch_dtype) for s in range(scenes)]

        reps = max(3, repeats // scenes)
        ts: Dict[str, List[float]] = {name: [] for name in ["eager", "dense"] + list(fmts)}
        cpu: Dict[str, List[float]] = {name: [] for name in ts}
        with torch.no_grad():
            for sc in scene_set(n):
                rh, rg, ph, pm = check_scene(*sc, cfg.torch_dtype)[:4]
                rb = planner.robot_bases(rh, rg, with_evasive=True)
                pb = planner.pedestrian_bases(ph, pm)
                rm = rb.mean.unsqueeze(2).unsqueeze(2)  # shape: (1, L, 1, 1, T, 2)
                pmn = pb.mean.unsqueeze(1)  # shape: (1, 1, n, K, T, 2)
                calls = {"eager": lambda: planner.plan(*sc), "dense": lambda: ((rm - pmn) ** 2).sum(-1)}
                calls.update({name: (lambda fn=fn: fn(*sc)) for name, fn in fmts.items()})
                _alternating(calls, reps, ts, cpu, {"dense": 4})  # (the pass is short: more samples)
            med = {name: 1e3 * statistics.median(v) for name, v in ts.items()}
            med_cpu = {name: 1e3 * statistics.median(v) for name, v in cpu.items()}
            large: List[float] = []
            for sc in scene_set(n_large):
                large += _times(lambda: planner.plan(*sc), reps, warmup=1)
            plan_large = 1e3 * statistics.median(large)
    finally:
        torch.set_num_threads(old_threads)
    dense_ms = med["dense"]
    out = {"n": n, "n_large": n_large, "plan_ms": med["eager"], "dense_pass_ms": dense_ms,
           "plan_over_dense_pass": med["eager"] / dense_ms, "plan_large_ms": plan_large,
           "large_over_small": plan_large / med["eager"], "runs": reps * scenes,
           "plan_cpu_ms": med_cpu["eager"], "dense_pass_cpu_ms": med_cpu["dense"],
           "plan_over_dense_pass_cpu": med_cpu["eager"] / med_cpu["dense"]}
    for name in SPARSITY_FORMATS:
        if name in fmts:
            out[f"{name}_plan_ms"] = med[name]
            out[f"{name}_over_dense_pass"] = med[name] / dense_ms
            out[f"{name}_plan_cpu_ms"] = med_cpu[name]
            out[f"{name}_over_dense_pass_cpu"] = med_cpu[name] / med_cpu["dense"]
        elif built is not None and f"{name}_error" in built:
            out[f"{name}_plan_ms"] = None
            out[f"{name}_error"] = built[f"{name}_error"]
    return out


def markdown(result: Dict) -> str:
    """The benchmark as a Markdown table."""
    lines = ["| n | selection | median ms | p10-p90 ms | objective (mean over scenes) |",
             "|---:|---|---:|---|---:|"]
    for r in result["rows"]:
        if r.get("skipped"):
            lines.append(f"| {r['n']} | {r['selection']} | - | - | skipped ({r['reason']}) |")
            continue
        obj = statistics.mean(r["objective"])
        lines.append(f"| {r['n']} | {r['selection']} | {r['median_ms']:.2f} | {r['p10_ms']:.2f}-{r['p90_ms']:.2f} "
                     f"| {obj:.3f} |")
    prof = result["profile"]
    lines.append("")
    lines.append(f"Stage profile at n={prof['n']} (median ms): " + ", ".join(
        f"{k} {v:.2f}" for k, v in prof["stages_ms"].items()))
    sp = result.get("sparsity")
    if sp:
        lines.append(f"Sparsity (one thread, one run): plan at n={sp['n']} {sp['plan_ms']:.2f} ms = "
                     f"{sp['plan_over_dense_pass']:.1f}x one dense squared-distance pass over its step pairs "
                     f"({sp['dense_pass_ms']:.2f} ms); n={sp['n_large']} at constant density {sp['plan_large_ms']:.2f} ms "
                     f"= {sp['large_over_small']:.1f}x n={sp['n']}")
        if "plan_over_dense_pass_cpu" in sp:
            lines.append(f"Sparsity in thread CPU time: plan {sp['plan_cpu_ms']:.2f} ms = "
                         f"{sp['plan_over_dense_pass_cpu']:.1f}x the dense pass ({sp['dense_pass_cpu_ms']:.2f} ms)")
        for name in SPARSITY_FORMATS:
            if sp.get(f"{name}_plan_ms") is not None:
                lines.append(f"Sparsity, {name}: plan at n={sp['n']} {sp[f'{name}_plan_ms']:.2f} ms = "
                             f"{sp[f'{name}_over_dense_pass']:.1f}x the dense pass (the same scenes, alternating; "
                             f"CPU time {sp[f'{name}_over_dense_pass_cpu']:.1f}x)")
            elif f"{name}_error" in sp:
                lines.append(f"Sparsity, {name}: not measured ({sp[f'{name}_error']})")
    lat = result.get("export_latency")
    if lat:
        for size, row in lat.get("by_n", {str(lat["n"]): lat}).items():
            parts = [f"{k[:-3]} {v:.2f}" for k, v in row.items()
                     if k.endswith("_ms") and not k.endswith("_cpu_ms") and v is not None]
            parts += [f"{k[:-len('_over_eager_cpu')]} CPU time {v:.2f}x eager's" for k, v in row.items()
                      if k.endswith("_over_eager_cpu")]
            lines.append(f"Latency at n={size}, one thread (median ms per plan, formats alternating): "
                         + ", ".join(parts))
        if lat.get("aoti_compile_s") is not None:
            lines.append(f"AOTInductor compile: {lat['aoti_compile_s']:.0f} s")
        for k, v in lat.items():
            if k.endswith("_error"):
                lines.append(f"{k[:-6]}: not measured ({v})")
    return "\n".join(lines)




def export_latency(planner: SIGPPlanner, n: int = 14, scenes: int = 5, repeats: int = 30,
                   sizes: Tuple[int, ...] = (), aoti: bool = False, runners: Optional[Dict] = None,
                   built: Optional[Dict] = None) -> Dict:
    """Median milliseconds per plan at ``n`` pedestrians (and at each of
    ``sizes``) on one thread, on the same scenes, for the eager planner
    (``plan``), its TorchScript export, its ``torch.export`` program
    (as ``sigp_torch.export.load`` runs it, ``exported``, and by plain
    ``.module()``, ``exported_module``) and, with ``aoti``, its
    AOTInductor package (``sigp_torch.export_aoti``; compiled here, its
    compile time in ``aoti_compile_s``). The runners alternate scene by
    scene and call by call, so that a change in the machine's load hits
    every format alike.

    Returns ``{"n", "threads": 1, "scenes", "runs", "eager_ms", "scripted_ms",
    "exported_ms", "exported_module_ms"[, "aoti_ms"], "exported_nodes", "by_n": {str(size): {...}}}``
    (the top-level times are those at ``n``); a format that cannot be
    exported (e.g. ``torch.export`` with selection "sampled", or AOTInductor
    without a C++ compiler) gives ``None`` and its reason under ``"<name>_error"``.
    """
    cfg = planner.config
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    result: Dict = {"n": n, "threads": 1, "scenes": scenes}
    tmp = tempfile.mkdtemp(prefix="sigp_latency_")
    try:
        if runners is None:
            runners = export_runners(planner, aoti, tmp, result)
        else:  # built by the caller (``export_runners``), with what it recorded in ``built``
            result.update(built or {})
            runners = {name: fn for name, fn in runners.items() if aoti or name != "aoti"}
        reps = max(3, repeats // scenes)
        by_n: Dict[str, Dict] = {}
        for size in (n,) + tuple(s for s in sizes if s != n):
            scene_list = [random_scene(size, cfg.history, cfg.dt, seed=14_000 + s + (100 * size if size != n else 0),
                                       dtype=cfg.torch_dtype)
                          for s in range(scenes)]
            ts: Dict[str, List[float]] = {name: [] for name in runners}
            cpu: Dict[str, List[float]] = {name: [] for name in runners}
            with torch.no_grad():
                for sc in scene_list:
                    _alternating({name: (lambda fn=fn: fn(*sc)) for name, fn in runners.items()}, reps, ts, cpu)
            # wall-clock medians, and the thread's CPU time (not counting the time other
            # processes of a shared machine hold the core: steadier ratios under load)
            row = {f"{name}_ms": 1e3 * statistics.median(v) for name, v in ts.items()}
            row.update({f"{name}_cpu_ms": 1e3 * statistics.median(v) for name, v in cpu.items()})
            for name in runners:
                if name != "eager":
                    row[f"{name}_over_eager"] = row[f"{name}_ms"] / row["eager_ms"]
                    row[f"{name}_over_eager_cpu"] = row[f"{name}_cpu_ms"] / row["eager_cpu_ms"]
            by_n[str(size)] = row
            result["runs"] = reps * scenes
        result.update(by_n[str(n)])
        result["by_n"] = by_n
    finally:
        torch.set_num_threads(old_threads)
        shutil.rmtree(tmp, ignore_errors=True)
    return result


def _aoti_runner(planner: SIGPPlanner, result: Dict, tmp: str):
    """The planner compiled by AOTInductor into ``tmp`` (its compile time in ``result``)."""
    from .export import compile_package
    from .export_aoti import load_package

    t0 = time.perf_counter()
    path = compile_package(planner, os.path.join(tmp, "planner_aoti.pt2"))
    result["aoti_compile_s"] = time.perf_counter() - t0
    return load_package(path)
