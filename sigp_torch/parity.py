"""Parity of an exported planner with ``SIGPPlanner.plan`` on random scenes.

``parity_scene`` draws a random scene (masks with holes, late and lost
tracks, never-seen pedestrians, NaN or junk in masked entries); ``parity``
compares a module's outputs (TorchScript, ``torch.export`` program) with the
eager plan on many of them: robot and pedestrian bases, feasibility, and
velocity / robot mean / score / risk within a relative tolerance.
"""
import math
import statistics
import time
from typing import Dict, List, Optional, Tuple

import torch

def parity_scene(gen: torch.Generator, n: int, dtype: torch.dtype = torch.float32, history: int = 8,
                 m: Optional[int] = None, m_r: Optional[int] = None, dt: float = 0.4):
    """A random scene: robot pose, goal and speed random; ``n`` pedestrians on
    noisy straight or curving lines within ~6 m; masks random (all observed,
    seen late, holes, lost, never seen); masked entries hold NaN or junk.
    ``m``/``m_r`` default to random history lengths around ``history``."""
    def u(*shape):
        return torch.rand(shape, generator=gen, dtype=torch.float64)

    def ri(lo: int, hi: int) -> int:
        return int(torch.randint(lo, hi + 1, (1,), generator=gen))

    m = ri(1, history + 2) if m is None else m
    m_r = ri(1, history + 2) if m_r is None else m_r
    t_r = torch.arange(m_r, dtype=torch.float64) * dt - (m_r - 1) * dt
    head = u(1) * 2 * math.pi
    sp = u(1) * 1.2
    pos = (u(2) * 2 - 1) * 3
    d = torch.cat((torch.cos(head), torch.sin(head)))
    robot = pos + d * sp * t_r.unsqueeze(-1) + 0.01 * torch.randn((m_r, 2), generator=gen, dtype=torch.float64)
    goal = pos + (u(2) * 2 - 1) * 10.0
    if ri(0, 9) == 0:
        goal = robot[-1].clone()  # already there
    t = torch.arange(m, dtype=torch.float64) * dt - (m - 1) * dt
    p0 = pos + (u(n, 2) * 2 - 1) * 6.0
    hd = u(n) * 2 * math.pi
    turn = (u(n) - 0.5) * 0.6
    spd = u(n) * 1.8
    ang = hd.unsqueeze(-1) + turn.unsqueeze(-1) * t.view(1, -1)
    vel = torch.stack((torch.cos(ang), torch.sin(ang)), -1) * spd.view(-1, 1, 1)
    peds = p0.view(n, 1, 2) + vel * t.view(1, -1, 1) + 0.03 * torch.randn((n, m, 2), generator=gen, dtype=torch.float64)
    mask = torch.ones(n, m, dtype=torch.bool)
    for i in range(n):
        kind = ri(0, 9)
        if kind == 1:
            mask[i, : ri(1, m)] = False  # seen late
        elif kind == 2:
            mask[i] = u(m) > 0.4  # holes
        elif kind == 3:
            mask[i, m - ri(1, m):] = False  # lost
        elif kind == 4:
            mask[i] = False  # never seen
    junk = torch.where(u(n, m, 1) < 0.5, torch.full((n, m, 2), float("nan"), dtype=torch.float64),
                       (u(n, m, 2) - 0.5) * 1e3)
    peds = torch.where(mask.unsqueeze(-1), peds, junk)
    return robot.to(dtype), goal.to(dtype), peds.to(dtype), mask


def _close(a: torch.Tensor, b: torch.Tensor, rtol: float) -> Tuple[bool, float]:
    """``|a - b| <= rtol * max(|b|, 1)`` elementwise; returns (ok, max relative error)."""
    a = a.double()
    b = b.double()
    err = ((a - b).abs() / b.abs().clamp_min(1.0))
    worst = float(err.max()) if err.numel() else 0.0
    return bool(worst <= rtol), worst


def parity(planner, module, scenes: int = 1000, seed: int = 0, max_n: int = 40, rtol: float = 1e-5,
           fixed_history: bool = False, progress=None, min_n: int = 0, peds_radius: bool = False) -> Dict:
    """Compare ``module`` (exported) with ``planner.plan`` on random scenes.

    Returns a dict: scenes, mismatches (list of descriptions, first 10),
    max relative errors of velocity / robot_mean / score / risk (and of the
    robot profile's ``command`` where both have one), ok. With
    ``fixed_history`` the histories have at least ``history`` /
    ``robot_history`` steps (what ``torch.export`` programs accept). With
    ``peds_radius`` every person gets a radius drawn in [0.2, 0.5] m, given to
    both (a program exported with ``peds_radius=True``; TorchScript takes them always).
    """
    cfg = planner.config
    gen = torch.Generator().manual_seed(seed)
    worst = {"velocity": 0.0, "robot_mean": 0.0, "score": 0.0, "risk": 0.0}
    bad: List[str] = []
    n_bad = 0
    eager_s: List[float] = []
    mod_s: List[float] = []
    for s in range(scenes):
        n = int(torch.randint(min_n, max_n + 1, (1,), generator=gen))
        kw = {}
        if fixed_history:
            kw = {"m": cfg.history + int(torch.randint(0, 3, (1,), generator=gen)),
                  "m_r": cfg.robot_history + int(torch.randint(0, 3, (1,), generator=gen))}
        rh, rg, ph, pm = parity_scene(gen, n, cfg.torch_dtype, cfg.history, dt=cfg.dt, **kw)
        args = (rh, rg, ph, pm)
        radius = None
        if peds_radius:
            radius = (torch.rand(n, generator=gen, dtype=torch.float64) * 0.3 + 0.2).to(cfg.torch_dtype)
            args = (rh, rg, ph, pm, radius)
        if cfg.selection == "sampled":
            planner._generator.manual_seed(cfg.seed)  # the exported module is stateless
        t0 = time.perf_counter()
        ref = planner.plan(rh, rg, ph, pm, peds_radius=radius)
        t1 = time.perf_counter()
        vel, mean, l_idx, k_idx, score, feasible, risk = module(*args)
        t2 = time.perf_counter()
        eager_s.append(t1 - t0)
        mod_s.append(t2 - t1)
        why = []
        if int(l_idx) != int(ref.robot_basis):
            why.append(f"robot basis {int(l_idx)} != {int(ref.robot_basis)}")
        if k_idx.shape != ref.ped_bases.shape or not torch.equal(k_idx, ref.ped_bases):
            why.append("pedestrian bases differ")
        if bool(feasible) != bool(ref.feasible):
            why.append(f"feasible {bool(feasible)} != {bool(ref.feasible)}")
        for name, got, want in (("velocity", vel, ref.velocity), ("robot_mean", mean, ref.robot_mean),
                                ("score", score, ref.score), ("risk", risk, ref.risk)):
            if got.shape != want.shape:
                why.append(f"{name} shape {tuple(got.shape)} != {tuple(want.shape)}")
                continue
            ok, err = _close(got, want, rtol)
            worst[name] = max(worst[name], err)
            if not ok:
                why.append(f"{name} rel. error {err:.3g}")
        ref_cmd = getattr(ref, "command", None)
        if ref_cmd is not None and hasattr(module, "command"):
            ok, err = _close(module.command(vel, rh, None), ref_cmd, rtol)
            worst["command"] = max(worst.get("command", 0.0), err)
            if not ok:
                why.append(f"command rel. error {err:.3g}")
        if why:
            n_bad += 1
            if len(bad) < 10:
                bad.append(f"scene {s} (n={n}): " + "; ".join(why))
        if progress is not None and (s + 1) % 100 == 0:
            progress(f"parity: {s + 1}/{scenes} scenes, {n_bad} mismatching")
    return {"scenes": scenes, "mismatching": n_bad, "mismatches": bad, "max_rel_err": worst, "rtol": rtol,
            "ok": n_bad == 0, "eager_ms_per_plan": _steady_ms(eager_s), "module_ms_per_plan": _steady_ms(mod_s),
            "eager_first_ms": 1e3 * eager_s[0] if eager_s else 0.0,
            "module_first_ms": 1e3 * mod_s[0] if mod_s else 0.0}


def _steady_ms(seconds: List[float]) -> float:
    """Median ms per plan after the first call (whose one-off costs, a TorchScript
    module's compilation or the overlap table, are reported apart); one call: its time."""
    rest = seconds[1:] or seconds
    return 1e3 * statistics.median(rest) if rest else 0.0
