"""Prediction benchmark on ETH/UCY-style windows: ``sigp evaluate``.

Protocol (SIGP.md sections 7-8): strict focal windows of ``obs + pred``
steps (every agent observed at all steps is the *focal* agent of one window
per start frame). In each window:

* the **predicted agent** is the focal agent, always a crowd member;
* the **ego** (the "robot", which knows its goal) is the focal agent's
  nearest neighbour that is observed at every step of the window (nearest
  at the last observed step); it is conditioned on its last observed
  positions and on its position at the last step of the window as goal. A
  window without such a neighbour has no ego (its sIGP reduces to the
  crowd's own mixtures; the share of windows with an ego is reported);
* the **crowd** is the focal agent and up to ``max_neighbours`` of its other
  neighbours (nearest first); they are never given their goals.

Metrics of the predicted agent, per scene and averaged over scenes (each
scene's mean over its windows): ADE/FDE (m) of the most likely basis,
minADE/minFDE over the ``top`` most likely bases, and the NLL of the true
futures under the joint mixture (``sigp_torch.learn.joint_log_likelihood``),
in nats per agent per future step over the whole window (ego + crowd).

A *basis* is ranked by its posterior under the joint mixture
(``crowd_posterior``: robot posterior times the interaction-reweighted crowd
weights). Flexibility scales share their intention's mean, so bases are
ranked per intention (the posterior summed over its flexibility scales): the
"20 most likely bases" are the 20 most likely distinct mean trajectories.

Models compared on the same windows: the learned sIGP (a checkpoint), the
same with the interaction switched off (``log Lambda = 0``), the untrained
heuristic sIGP (default kernels and flexibility scales, a fan of 20 goals
around the constant-velocity endpoint, ``learn.fan_intents``) and the
constant-velocity model (last observed displacement, no NLL).
"""
import argparse
import dataclasses
import json
import sys
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import torch

from .config import SIGPConfig
from .horizon_metrics import STEP_METRICS, step_metrics, step_table  # noqa: F401 (re-exported)
from .focal import choose_ego, collate_focal, constant_velocity, with_dummy_slot  # noqa: F401 (re-exported)
from .learn import (JointTerms, bases_log_density, crowd_posterior, fan_intents, intent_ranking, joint_terms,
                    split_ego)
from .planner import SIGPPlanner
from .select import logsumexp_star

#: Model names, in table order.
LEARNED = "sIGP learned"
NO_INTERACTION = "sIGP learned, no interaction"
#: ``--checkpoint none``: the heuristic crowd model of the navigation defaults in the learned model's place.
HEURISTIC = "sIGP heuristic (navigation defaults)"
UNTRAINED = "sIGP untrained (fan of 20)"
#: The untrained fan's tracking noise (m): the kernel default its tables were measured
#: with (``SIGPConfig.ped_noise_scale`` is now 0.02, chosen for navigation).
UNTRAINED_NOISE_SCALE = 0.05
#: and its random acceleration (m^2/s^3), the kernel default its tables were measured with.
UNTRAINED_ACCELERATION = 0.1
CV = "constant velocity"
METRICS = ("ade", "fde", "min_ade", "min_fde", "nll")


# ------------------------------------------------------------------ metrics


def displacement_metrics(means: torch.Tensor, log_post: torch.Tensor, truth: torch.Tensor,
                         top: int = 20) -> Dict[str, torch.Tensor]:
    """ADE/FDE of the most likely prediction and min over the ``top`` most likely.

    Args:
        means: ``(B, I, T, 2)``; log_post ``(B, I)``; truth ``(B, T, 2)``.

    Returns:
        dict of ``(B,)`` tensors ``ade, fde, min_ade, min_fde`` (m).
    """
    err = torch.sqrt(((means - truth.unsqueeze(-3)) ** 2).sum(-1))  # shape: (B, I, T)
    ade = err.mean(-1)
    fde = err[..., -1]
    order = torch.argsort(log_post, -1, descending=True)
    best = order[:, 0:1]
    top_idx = order[:, :min(top, order.shape[-1])]
    return {
        "ade": torch.gather(ade, -1, best).squeeze(-1),
        "fde": torch.gather(fde, -1, best).squeeze(-1),
        "min_ade": torch.gather(ade, -1, top_idx).min(-1).values,
        "min_fde": torch.gather(fde, -1, top_idx).min(-1).values,
    }


def untrained_planner(config: SIGPConfig) -> SIGPPlanner:
    """The untrained heuristic sIGP on ``config``'s geometry: default kernels and
    flexibility scales, a fan of 20 goals (``learn.fan_intents``), the pedestrians'
    tracking noise ``UNTRAINED_NOISE_SCALE`` and acceleration ``UNTRAINED_ACCELERATION``."""
    d = SIGPConfig()  # the ego keeps a robot flexibility of 0.25 (the navigation default it had before 0.1)
    cfg = dataclasses.replace(config, ped_intents=fan_intents(), ped_flex_scales=d.ped_flex_scales,
                              robot_flex_scales=(0.25,), ped_noise_scale=UNTRAINED_NOISE_SCALE,
                              ped_acceleration=UNTRAINED_ACCELERATION)
    return SIGPPlanner(cfg).eval()


def heuristic_planner(config: SIGPConfig) -> SIGPPlanner:
    """The crowd model ``sigp simulate`` uses without ``--checkpoint`` (the crowd part of
    ``SIGPConfig()``: heuristic kernel, flexibility scales, intentions and tracking noise)
    on ``config``'s ego (robot) side."""
    return SIGPPlanner(config.with_part(SIGPConfig().part("crowd"))).eval()


def no_interaction(terms: JointTerms) -> JointTerms:
    """The same joint terms with ``log Lambda = 0``."""
    return terms._replace(log_lambda=torch.zeros_like(terms.log_lambda))


def focal_split(batch: Dict[str, torch.Tensor], obs_len: int, dtype: torch.dtype
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Ego ``(B, T, 2)``, crowd ``(B, n, T, 2)``, crowd mask ``(B, n, T)`` and
    ``has_ego (B,)`` of focal windows (``choose_ego``; the focal agent is crowd
    member 0). The dummy ego slot is added only if some window lacks an ego;
    crowd members without an observed history step (they have no bases and
    drop out of every term) are moved behind the others and the columns that
    are empty in every window are cut, so the crowd is as small as the batch
    allows (the results are unchanged up to the order of sums)."""
    positions = batch["positions"].to(dtype)
    mask, am = batch["mask"], batch["agent_mask"]
    ego_index, has_ego = choose_ego(batch["complete"], am)
    if not bool(has_ego.all()):
        positions, mask, am = with_dummy_slot(positions, mask, am)
    ego, crowd, cmask, _ = split_ego(positions, mask, am, ego_index)
    seen = cmask[:, :, :obs_len].any(-1)  # shape: (B, n)
    n = int(seen.sum(-1).max()) if seen.numel() else 0
    if n < seen.shape[1]:
        order = torch.sort((~seen).to(torch.int8), dim=-1, stable=True).indices[:, :n]  # seen first, in order
        crowd = torch.gather(crowd, 1, order.view(order.shape + (1, 1)).expand(-1, -1, crowd.shape[2], 2))
        cmask = torch.gather(cmask, 1, order.unsqueeze(-1).expand(-1, -1, cmask.shape[2]))
    return ego, crowd, cmask, has_ego


def joint_log_likelihoods(terms: JointTerms, log_lambdas: Sequence[torch.Tensor], robot_future: torch.Tensor,
                          crowd_future: torch.Tensor, crowd_future_mask: torch.Tensor
                          ) -> Tuple[List[torch.Tensor], torch.Tensor]:
    """``learn.joint_log_likelihood`` of the same bases under several
    ``log Lambda`` (each ``(B, L or 1, n, K)``), the basis densities computed
    once. Returns the log-likelihoods ``[(B,)]`` and the count ``(B,)``."""
    robot, peds, _, valid, has_robot = terms[:5]
    log_n_r = bases_log_density(robot, terms.robot_flex, robot_future)  # shape: (B, L)
    base_r = robot.log_w + log_n_r * has_robot.unsqueeze(-1).to(log_n_r.dtype)
    fmask = crowd_future_mask & valid.unsqueeze(-1)
    log_n_p = bases_log_density(peds, terms.ped_flex, crowd_future, fmask)  # shape: (B, n, K)
    num_p = (peds.log_w + log_n_p).unsqueeze(-3)  # shape: (B, 1, n, K)
    out = []
    for lam in log_lambdas:
        per_ped = torch.logsumexp(num_p + lam, -1)  # shape: (B, L or 1, n)
        per_ped = torch.where(valid.unsqueeze(-2), per_ped, torch.zeros_like(per_ped))
        log_z, _ = logsumexp_star(robot.log_w, peds.log_w, lam, valid)
        out.append(torch.logsumexp(base_r + per_ped.sum(-1), -1) - log_z)
    count = fmask.sum((-1, -2)).to(log_n_r.dtype) + has_robot.to(log_n_r.dtype) * robot_future.shape[-2]
    return out, count


@torch.no_grad()
def evaluate_batch(planner: SIGPPlanner, batch: Dict[str, torch.Tensor], obs_len: int, top: int = 20,
                   interaction: bool = True, also_without_interaction: bool = False, by_step: bool = False
                   ) -> Dict[str, Dict[str, torch.Tensor]]:
    """Metrics of one batch of focal windows for one planner.

    ``batch``: ``positions (B, A, T, 2)``, ``mask (B, A, T)``, ``agent_mask
    (B, A)``, ``complete (B, A)``. Returns ``{variant: {metric: (B,)}}`` with
    variant ``"interaction"`` / ``"no_interaction"``; ``nll`` is per window
    (``-loglik / count``) and ``loglik`` / ``count`` are included for pooling.
    The variants share the bases (and their densities of the true futures).
    ``by_step`` adds ``step_metrics`` (``(B, T)`` each).
    """
    cfg = planner.config
    ego, crowd, cmask, has_ego = focal_split(batch, obs_len, cfg.torch_dtype)
    m_r = min(cfg.robot_history, obs_len)
    terms = joint_terms(planner, ego[:, obs_len - m_r:obs_len], ego[:, -1], crowd[:, :, :obs_len],
                        cmask[:, :, :obs_len], has_robot=has_ego, interaction=interaction)
    lam = terms.log_lambda
    variants = [("interaction" if interaction else "no_interaction", lam)]
    if also_without_interaction and interaction:
        variants.append(("no_interaction", torch.zeros_like(lam[:, :1])))
    logliks, count = joint_log_likelihoods(terms, [v for _, v in variants], ego[:, obs_len:],
                                           crowd[:, :, obs_len:], cmask[:, :, obs_len:])
    num_flex = planner.raw_ped_flex.shape[0]
    truth = crowd[:, 0, obs_len:]
    out = {}
    for (name, lam_v), loglik in zip(variants, logliks):
        post = crowd_posterior(terms._replace(log_lambda=lam_v))[:, 0]  # shape: (B, K) of the focal agent
        lp, mu = intent_ranking(post, terms.peds.mean[:, 0], num_flex)
        met = displacement_metrics(mu, lp, truth, top)
        met["nll"] = -loglik / count
        met["loglik"] = loglik
        met["count"] = count
        met["has_ego"] = has_ego.to(cfg.torch_dtype)
        if by_step:
            met.update(step_metrics(post, terms.peds.mean[:, 0], terms.peds.var[:, 0], truth, num_flex))
        out[name] = met
    return out


def cv_batch(batch: Dict[str, torch.Tensor], obs_len: int, by_step: bool = False) -> Dict[str, torch.Tensor]:
    """Constant-velocity metrics ``(B,)`` of the focal agents (``by_step``: also its
    ``step_error (B, T)``; it has no density, so no ``step_nll``)."""
    pos = batch["positions"].to(torch.float64)
    pred = constant_velocity(pos[:, 0, :obs_len], pos.shape[2] - obs_len)
    met = displacement_metrics(pred.unsqueeze(1), torch.zeros(pos.shape[0], 1, dtype=pos.dtype), pos[:, 0, obs_len:])
    if by_step:
        met["step_error"] = torch.sqrt(((pred - pos[:, 0, obs_len:]) ** 2).sum(-1))
    return met


class _Acc:
    """Per-window metrics of ``n`` windows (float64, by window index), pooled per scene."""

    def __init__(self, scenes: Sequence[str]) -> None:
        self.scenes = list(scenes)
        self.values: Dict[str, Dict[str, torch.Tensor]] = OrderedDict()

    def add(self, model: str, index: torch.Tensor, met: Dict[str, torch.Tensor]) -> None:
        per_model = self.values.setdefault(model, OrderedDict())
        for k, v in met.items():
            if k not in per_model:  # (windows,) or, for STEP_METRICS, (windows, T)
                per_model[k] = torch.full((len(self.scenes),) + tuple(v.shape[1:]), float("nan"),
                                          dtype=torch.float64)
            per_model[k][index] = v.detach().to(torch.float64)

    def table(self) -> Dict[str, Dict[str, Dict[str, float]]]:
        """``{model: {scene | "average": {metric: value, "windows": n}}}`` (scenes in order of appearance)."""
        groups: Dict[str, List[int]] = OrderedDict()
        for i, sc in enumerate(self.scenes):
            groups.setdefault(sc, []).append(i)
        index = {sc: torch.tensor(idx, dtype=torch.long) for sc, idx in groups.items()}
        res: Dict[str, Dict[str, Dict[str, float]]] = OrderedDict()
        for model, vals in self.values.items():
            rows: Dict[str, Dict[str, float]] = OrderedDict()
            for sc, idx in index.items():
                n = int(idx.numel())
                d = {k: float(v[idx].sum()) for k, v in vals.items() if k not in STEP_METRICS}
                row: Dict[str, Any] = {"windows": n}
                for k in STEP_METRICS:
                    if k in vals:
                        row[k] = (vals[k][idx].sum(0) / n).tolist()
                for k in ("ade", "fde", "min_ade", "min_fde"):
                    row[k] = d[k] / n
                if "loglik" in d:
                    row["nll"] = -d["loglik"] / d["count"]
                    row["ego_share"] = d["has_ego"] / n
                rows[sc] = row
            avg: Dict[str, Any] = {"windows": int(sum(r["windows"] for r in rows.values()))}
            for k in ("ade", "fde", "min_ade", "min_fde", "nll", "ego_share"):
                vals_k = [r[k] for r in rows.values() if k in r]
                if vals_k:
                    avg[k] = sum(vals_k) / len(vals_k)
            for k in STEP_METRICS:
                lists = [r[k] for r in rows.values() if k in r]
                if lists:
                    avg[k] = [sum(col) / len(col) for col in zip(*lists)]
            rows["average"] = avg
            res[model] = rows
        return res


def batch_order(windows: Sequence[Any], obs_len: int) -> List[int]:
    """Window indices in evaluation order: windows with an ego first, then by
    their number of agents with an observed history step (the crowd size that
    ``focal_split`` keeps), so that a batch is padded as little as possible."""
    def key(i: int) -> Tuple[bool, int, int]:
        w = windows[i]
        return not bool(w.complete[1:].any()), int(w.mask[:, :obs_len].any(-1).sum()), i

    return sorted(range(len(windows)), key=key)


def evaluate_windows(windows: Sequence[Any], planner: SIGPPlanner, obs_len: int, *, top: int = 20,
                     batch_size: int = 16, baselines: bool = True, progress: bool = True,
                     untrained: Optional[SIGPPlanner] = None, by_step: bool = False, label: str = LEARNED
                     ) -> Dict[str, Dict[str, Dict[str, Any]]]:
    """Run the benchmark on focal ``windows`` (a sequence of ``Window``).

    Returns ``{model: {scene | "average": {metric: value}}}`` for the learned
    model and, with ``baselines``, the learned model without interaction, the
    untrained heuristic sIGP and constant velocity (same windows). Batches
    are formed in ``batch_order`` (results do not depend on it). ``by_step``
    adds ``STEP_METRICS`` (lists of ``T`` per-step means, ``step_metrics``).
    ``label`` names ``planner``'s rows (``label`` and ``label + ", no interaction"``).
    """
    acc = _Acc([w.scene for w in windows])
    heur = untrained if untrained is not None else (untrained_planner(planner.config) if baselines else None)
    n = len(windows)
    bar = None
    if progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=n, desc="evaluate", unit="win", file=sys.stderr)
        except ImportError:  # pragma: no cover
            bar = None
    order = batch_order(windows, obs_len)
    for start in range(0, n, batch_size):
        chunk = order[start:start + batch_size]
        idx = torch.tensor(chunk, dtype=torch.long)
        batch = collate_focal([windows[i] for i in chunk])
        res = evaluate_batch(planner, batch, obs_len, top, interaction=True, also_without_interaction=baselines,
                             by_step=by_step)
        acc.add(label, idx, res["interaction"])
        if baselines:
            acc.add(f"{label}, no interaction", idx, res["no_interaction"])
            acc.add(UNTRAINED, idx, evaluate_batch(heur, batch, obs_len, top, by_step=by_step)["interaction"])
            acc.add(CV, idx, cv_batch(batch, obs_len, by_step))
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    return acc.table()


def markdown_table(results: Dict[str, Dict[str, Dict[str, float]]], top: int = 20) -> str:
    """Results as a Markdown table (one row per model and scene)."""
    head = (f"| model | scene | windows | ADE | FDE | minADE@{top} | minFDE@{top} | NLL (nats/agent/step) "
            f"| ego share |\n|---|---|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head]
    for model, rows in results.items():
        for sc, r in rows.items():
            def f(k: str, fmt: str = "{:.3f}") -> str:
                return fmt.format(r[k]) if k in r else "-"
            lines.append(f"| {model} | {sc} | {r['windows']} | {f('ade')} | {f('fde')} | {f('min_ade')} "
                         f"| {f('min_fde')} | {f('nll')} | {f('ego_share', '{:.2f}')} |")
    return "\n".join(lines)


# --------------------------------------------------------------------- plots


def plot_windows(windows: Sequence[Any], planner: SIGPPlanner, obs_len: int, out_dir: str, *,
                 count: int = 4, top: int = 20) -> List[Path]:
    """Pictures of a few windows (``evaluate_plots.plot_windows``; needs matplotlib)."""
    from .evaluate_plots import plot_windows as plot

    return plot(windows, planner, obs_len, out_dir, count=count, top=top)


# ----------------------------------------------------------------------- CLI


def load_windows(data: Optional[str], split: Optional[str], obs: int, pred: int, max_neighbours: int,
                 stride: int = 1, bag: Optional[Any] = None) -> List[Any]:
    """Focal windows of a folder of ``frame ped x y`` files, of a LOO fold's test part, or of
    a robot recording (``bag``: a ``data.bags.BagSource``, e.g. from ``--bag FILE --topic T``)."""
    from .data import focal_windows, load_split

    if sum(x is not None for x in (data, split, bag)) != 1:
        raise ValueError("give exactly one of --data DIR, --split SCENE and --bag FILE")
    if split is not None:
        ds = load_split(split, "test", obs, pred, kind="focal", max_neighbours=max_neighbours, stride=stride)
    else:
        ds = focal_windows(data if bag is None else bag.load(), obs, pred, max_neighbours=max_neighbours,
                           stride=stride)
    out = WindowList(ds[i] for i in range(len(ds)))
    out.summary = getattr(ds, "summary", None)
    return out


class WindowList(list):
    """The windows, with the builder's ``summary`` (``data.WindowSummary``: candidates, kept, rejected)."""

    summary: Any = None



def keep_freed_memory(threshold: int = 1 << 28) -> bool:
    """Ask glibc's ``malloc`` to keep freed blocks below ``threshold`` bytes
    instead of returning them to the system (``mallopt`` ``M_MMAP_THRESHOLD``
    and ``M_TRIM_THRESHOLD``): every batch allocates the same large temporary
    tensors, and handing their pages back and faulting them in again cost
    about 15 % of ``sigp evaluate``'s time (sys time and 25 M page faults on
    univ). The process keeps its peak heap instead. False where it is not
    glibc (then nothing changes)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    trim = bool(mallopt(m_trim_threshold, 4 * int(threshold)))
    # older glibc caps the mmap threshold at 32 MiB
    return trim and bool(mallopt(m_mmap_threshold, int(threshold)) or mallopt(m_mmap_threshold, 1 << 25))


def train_overlap_note(checkpoint: Optional[str], windows: Sequence[Any]) -> Optional[Dict[str, Any]]:
    """``data.provenance.train_overlap`` of a checkpoint (``None``: the default)
    and the files of ``windows``: ``None`` when they share no recording."""
    from .checkpoint import read_checkpoint
    from .data.provenance import train_overlap

    return train_overlap(read_checkpoint(checkpoint).get("meta") or {}, sorted({w.path for w in windows}))


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .checkpoint import load_planner

    if args.threads:
        torch.set_num_threads(int(args.threads))
    keep_freed_memory()
    heuristic = args.checkpoint is not None and str(args.checkpoint).lower() == "none"
    # none: the navigation defaults' heuristic crowd model, on the shipped default's ego side
    planner = heuristic_planner(load_planner(None).config) if heuristic else load_planner(args.checkpoint)
    if args.pred != planner.config.horizon:
        print(f"sigp evaluate: --pred {args.pred} differs from the checkpoint's horizon "
              f"{planner.config.horizon}", file=sys.stderr)
        return 2
    if args.obs < 2:
        print("sigp evaluate: --obs must be >= 2", file=sys.stderr)
        return 2
    try:
        from .data.bags import bag_source_from_args

        windows = load_windows(args.data, args.split, args.obs, args.pred, args.max_neighbours, args.stride,
                               bag=bag_source_from_args(args))
    except (ValueError, KeyError, OSError) as err:
        print(f"sigp evaluate: {str(err).splitlines()[0] if str(err) else type(err).__name__}", file=sys.stderr)
        return 2
    if not windows:
        print(f"sigp evaluate: no complete windows in the data (a window needs an agent observed at "
              f"{args.obs + args.pred} consecutive steps)", file=sys.stderr)
        return 2
    summary = getattr(windows, "summary", None)
    if summary is not None:
        print(f"sigp evaluate: {summary.describe()}", file=sys.stderr)
    overlap = None if heuristic else train_overlap_note(args.checkpoint, windows)
    if overlap is not None:
        print(f"sigp evaluate: {overlap['warning']}", file=sys.stderr)
    t0 = time.perf_counter()
    res = evaluate_windows(windows, planner, args.obs, top=args.top, batch_size=args.batch_size,
                           baselines=not args.no_baselines, progress=not args.no_progress, by_step=args.by_step,
                           label=HEURISTIC if heuristic else LEARNED)
    secs = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"checkpoint": args.checkpoint or "default", "obs": args.obs, "pred": args.pred,
                          "top": args.top, "max_neighbours": args.max_neighbours, "seconds": secs,
                          "train_overlap": overlap, "windows": None if summary is None else summary.counts(),
                          "results": res}, indent=2))
    else:
        print(markdown_table(res, args.top))
        if args.by_step:
            print("\nBy horizon (average over scenes):\n" + step_table(res, planner.config.dt))
        print(f"\n{len(windows)} windows in {secs:.1f} s; ego = nearest neighbour observed over the whole "
              f"window (goal: its last position); predicted = the focal agent.")
    if args.plot:
        files = plot_windows(windows, planner, args.obs, args.plot, count=args.plot_count, top=args.top)
        print("pictures: " + ", ".join(str(f) for f in files), file=sys.stderr if args.json else sys.stdout)
    return 0


if __name__ == "__main__":  # pragma: no cover
    from .cli import main as _sigp  # one parser: python -m sigp_torch.evaluate = sigp evaluate

    sys.exit(_sigp(["evaluate", *sys.argv[1:]]))
