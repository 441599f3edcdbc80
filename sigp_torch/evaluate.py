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
from .learn import (JointTerms, crowd_posterior, fan_intents, intent_ranking, joint_log_likelihood, joint_terms,
                    split_ego)
from .planner import SIGPPlanner

#: Model names, in table order.
LEARNED = "sIGP learned"
NO_INTERACTION = "sIGP learned, no interaction"
UNTRAINED = "sIGP untrained (fan of 20)"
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


def constant_velocity(obs: torch.Tensor, pred_len: int) -> torch.Tensor:
    """Constant velocity from the last observed displacement: ``(..., m, 2) -> (..., T, 2)``."""
    last = obs[..., -1, :]
    vel = last - obs[..., -2, :]
    k = torch.arange(1, pred_len + 1, dtype=obs.dtype, device=obs.device).view(-1, 1)
    return last.unsqueeze(-2) + k * vel.unsqueeze(-2)


def choose_ego(complete: torch.Tensor, agent_mask: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """Ego of each focal window: the first complete neighbour (neighbours are
    ordered nearest first). Returns ``ego_index (B,)`` and ``has_ego (B,)``;
    windows without one get index ``A`` (a dummy slot, see ``with_dummy_slot``)."""
    cand = complete & agent_mask
    cand[:, 0] = False
    has = cand.any(-1)
    a = complete.shape[-1]
    first = torch.where(cand, torch.arange(a, device=complete.device), torch.full_like(cand, a, dtype=torch.long))
    return first.min(-1).values, has


def with_dummy_slot(positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor
                    ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Append an agent slot (a copy of the focal agent, marked as padding) to
    serve as the neutral ego of windows without one."""
    pos = torch.cat((positions, positions[:, :1]), 1)
    msk = torch.cat((mask, mask[:, :1]), 1)
    am = torch.cat((agent_mask, torch.zeros_like(agent_mask[:, :1])), 1)
    return pos, msk, am


def untrained_planner(config: SIGPConfig) -> SIGPPlanner:
    """The untrained heuristic sIGP on ``config``'s geometry: default kernels and
    flexibility scales, a fan of 20 goals (``learn.fan_intents``)."""
    d = SIGPConfig()
    cfg = dataclasses.replace(config, ped_intents=fan_intents(), ped_flex_scales=d.ped_flex_scales,
                              robot_flex_scales=d.robot_flex_scales)
    return SIGPPlanner(cfg).eval()


def no_interaction(terms: JointTerms) -> JointTerms:
    """The same joint terms with ``log Lambda = 0``."""
    return terms._replace(log_lambda=torch.zeros_like(terms.log_lambda))


@torch.no_grad()
def evaluate_batch(planner: SIGPPlanner, batch: Dict[str, torch.Tensor], obs_len: int, top: int = 20,
                   interaction: bool = True, also_without_interaction: bool = False
                   ) -> Dict[str, Dict[str, torch.Tensor]]:
    """Metrics of one batch of focal windows for one planner.

    ``batch``: ``positions (B, A, T, 2)``, ``mask (B, A, T)``, ``agent_mask
    (B, A)``, ``complete (B, A)``. Returns ``{variant: {metric: (B,)}}`` with
    variant ``"interaction"`` / ``"no_interaction"``; ``nll`` is per window
    (``-loglik / count``) and ``loglik`` / ``count`` are included for pooling.
    """
    cfg = planner.config
    dtype = cfg.torch_dtype
    positions = batch["positions"].to(dtype)
    ego_index, has_ego = choose_ego(batch["complete"], batch["agent_mask"])
    pos, msk, am = with_dummy_slot(positions, batch["mask"], batch["agent_mask"])
    ego, crowd, cmask, _ = split_ego(pos, msk, am, ego_index)
    m_r = min(cfg.robot_history, obs_len)
    terms = joint_terms(planner, ego[:, obs_len - m_r:obs_len], ego[:, -1], crowd[:, :, :obs_len],
                        cmask[:, :, :obs_len], has_robot=has_ego, interaction=interaction)
    variants = [("interaction" if interaction else "no_interaction", terms)]
    if also_without_interaction and interaction:
        variants.append(("no_interaction", no_interaction(terms)))
    num_flex = planner.raw_ped_flex.shape[0]
    truth = crowd[:, 0, obs_len:]
    out = {}
    for name, t in variants:
        loglik, count = joint_log_likelihood(t, ego[:, obs_len:], crowd[:, :, obs_len:], cmask[:, :, obs_len:])
        post = crowd_posterior(t)[:, 0]  # shape: (B, K) of the focal agent
        lp, mu = intent_ranking(post, t.peds.mean[:, 0], num_flex)
        met = displacement_metrics(mu, lp, truth, top)
        met["nll"] = -loglik / count
        met["loglik"] = loglik
        met["count"] = count
        met["has_ego"] = has_ego.to(dtype)
        out[name] = met
    return out


def cv_batch(batch: Dict[str, torch.Tensor], obs_len: int) -> Dict[str, torch.Tensor]:
    """Constant-velocity metrics ``(B,)`` of the focal agents."""
    pos = batch["positions"].to(torch.float64)
    pred = constant_velocity(pos[:, 0, :obs_len], pos.shape[2] - obs_len)
    met = displacement_metrics(pred.unsqueeze(1), torch.zeros(pos.shape[0], 1, dtype=pos.dtype), pos[:, 0, obs_len:])
    return met


def collate_focal(windows: Sequence[Any]) -> Dict[str, Any]:
    """Collate focal windows into the dict ``evaluate_batch`` reads (plus ``scenes``)."""
    from .data import collate_windows

    wb = collate_windows(list(windows))
    return {"positions": wb.positions, "mask": wb.mask, "agent_mask": wb.agent_mask, "complete": wb.complete,
            "scenes": list(wb.scenes)}


class _Acc:
    """Per-scene accumulator of per-window metrics."""

    def __init__(self) -> None:
        self.sums: Dict[str, Dict[str, Dict[str, float]]] = OrderedDict()

    def add(self, model: str, scenes: Sequence[str], met: Dict[str, torch.Tensor]) -> None:
        per_model = self.sums.setdefault(model, OrderedDict())
        for j, sc in enumerate(scenes):
            d = per_model.setdefault(sc, {"n": 0.0})
            d["n"] += 1.0
            for k, v in met.items():
                d[k] = d.get(k, 0.0) + float(v[j])

    def table(self) -> Dict[str, Dict[str, Dict[str, float]]]:
        """``{model: {scene | "average": {metric: value, "windows": n}}}``."""
        res: Dict[str, Dict[str, Dict[str, float]]] = OrderedDict()
        for model, per_scene in self.sums.items():
            rows: Dict[str, Dict[str, float]] = OrderedDict()
            for sc, d in per_scene.items():
                n = d["n"]
                row = {"windows": int(n)}
                for k in ("ade", "fde", "min_ade", "min_fde"):
                    row[k] = d[k] / n
                if "loglik" in d:
                    row["nll"] = -d["loglik"] / d["count"]
                    row["ego_share"] = d["has_ego"] / n
                rows[sc] = row
            avg: Dict[str, float] = {"windows": int(sum(r["windows"] for r in rows.values()))}
            for k in ("ade", "fde", "min_ade", "min_fde", "nll", "ego_share"):
                vals = [r[k] for r in rows.values() if k in r]
                if vals:
                    avg[k] = sum(vals) / len(vals)
            rows["average"] = avg
            res[model] = rows
        return res


def evaluate_windows(windows: Sequence[Any], planner: SIGPPlanner, obs_len: int, *, top: int = 20,
                     batch_size: int = 32, baselines: bool = True, progress: bool = True,
                     untrained: Optional[SIGPPlanner] = None) -> Dict[str, Dict[str, Dict[str, float]]]:
    """Run the benchmark on focal ``windows`` (a sequence of ``Window``).

    Returns ``{model: {scene | "average": {metric: value}}}`` for the learned
    model and, with ``baselines``, the learned model without interaction, the
    untrained heuristic sIGP and constant velocity (same windows).
    """
    acc = _Acc()
    heur = untrained if untrained is not None else (untrained_planner(planner.config) if baselines else None)
    n = len(windows)
    bar = None
    if progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=n, desc="evaluate", unit="win", file=sys.stderr)
        except ImportError:  # pragma: no cover
            bar = None
    for start in range(0, n, batch_size):
        batch = collate_focal([windows[i] for i in range(start, min(n, start + batch_size))])
        scenes = batch["scenes"]
        res = evaluate_batch(planner, batch, obs_len, top, interaction=True, also_without_interaction=baselines)
        acc.add(LEARNED, scenes, res["interaction"])
        if baselines:
            acc.add(NO_INTERACTION, scenes, res["no_interaction"])
            acc.add(UNTRAINED, scenes, evaluate_batch(heur, batch, obs_len, top)["interaction"])
            acc.add(CV, scenes, cv_batch(batch, obs_len))
        if bar is not None:
            bar.update(len(scenes))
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


@torch.no_grad()
def plot_windows(windows: Sequence[Any], planner: SIGPPlanner, obs_len: int, out_dir: str, *,
                 count: int = 4, top: int = 20) -> List[Path]:
    """Pictures of a few windows (the most crowded of each scene first):
    observed histories, the focal agent's truth, its top predicted bases
    (opacity ~ posterior), constant velocity and the ego. Returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_scene: Dict[str, List[int]] = OrderedDict()
    for i, w in enumerate(windows):
        by_scene.setdefault(w.scene, []).append(i)
    picks: List[int] = []
    rank = 0
    while len(picks) < count and any(len(v) > rank for v in by_scene.values()):
        for sc, idx in by_scene.items():
            if len(picks) >= count:
                break
            busy = sorted(idx, key=lambda j: (-int(windows[j].complete.sum()), j))
            if len(busy) > rank * 7:
                picks.append(busy[rank * 7])
        rank += 1
    files: List[Path] = []
    num_flex = planner.raw_ped_flex.shape[0]
    for j in picks:
        w = windows[j]
        batch = collate_focal([w])
        cfg = planner.config
        positions = batch["positions"].to(cfg.torch_dtype)
        ego_index, has_ego = choose_ego(batch["complete"], batch["agent_mask"])
        pos, msk, am = with_dummy_slot(positions, batch["mask"], batch["agent_mask"])
        ego, crowd, cmask, _ = split_ego(pos, msk, am, ego_index)
        m_r = min(cfg.robot_history, obs_len)
        terms = joint_terms(planner, ego[:, obs_len - m_r:obs_len], ego[:, -1], crowd[:, :, :obs_len],
                            cmask[:, :, :obs_len], has_robot=has_ego)
        lp, mu = intent_ranking(crowd_posterior(terms)[0, 0], terms.peds.mean[0, 0], num_flex)
        order = torch.argsort(lp, descending=True)[:top]
        prob = torch.softmax(lp, -1)
        fig, ax = plt.subplots(figsize=(6, 6))
        p = w.positions.numpy()
        mk = w.mask.numpy()
        for a in range(1, w.num_agents):
            sel = mk[a, :obs_len]
            if sel.any():
                ax.plot(p[a, :obs_len][sel, 0], p[a, :obs_len][sel, 1], "-", color="0.7", lw=1)
                ax.plot(p[a, :obs_len][sel, 0][-1:], p[a, :obs_len][sel, 1][-1:], "o", color="0.7", ms=3)
        if bool(has_ego[0]):
            e = int(ego_index[0])
            ax.plot(p[e, :obs_len, 0], p[e, :obs_len, 1], "k-", lw=1.5, label="ego history")
            ax.plot(p[e, obs_len - 1:, 0], p[e, obs_len - 1:, 1], "k--", lw=1.2, label="ego future (goal known)")
        for r, i in enumerate(order.tolist()):
            m = mu[i].numpy()
            ax.plot(m[:, 0], m[:, 1], "-", color="tab:red", lw=1.0 + (1.0 if r == 0 else 0.0),
                    alpha=float(min(1.0, 0.15 + 3.0 * float(prob[i]))), label="sIGP bases" if r == 0 else None)
        cv = constant_velocity(w.positions[0, :obs_len].double(), w.pred_len).numpy()
        ax.plot(cv[:, 0], cv[:, 1], ":", color="tab:orange", lw=1.5, label="constant velocity")
        ax.plot(p[0, :obs_len, 0], p[0, :obs_len, 1], "-", color="tab:blue", lw=2, label="observed")
        ax.plot(p[0, obs_len - 1:, 0], p[0, obs_len - 1:, 1], "-", color="tab:green", lw=2, label="truth")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{w.scene} ({Path(w.path).stem}) frame {w.start_frame}, ped {int(w.ped_ids[0])}")
        ax.legend(fontsize=7, loc="best")
        f = out / f"{w.scene}_{w.start_frame}_{int(w.ped_ids[0])}.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(f)
    return files


# ----------------------------------------------------------------------- CLI


def load_windows(data: Optional[str], split: Optional[str], obs: int, pred: int, max_neighbours: int,
                 stride: int = 1) -> List[Any]:
    """Focal windows of a folder of ``frame ped x y`` files, or of a LOO fold's test part."""
    from .data import focal_windows, load_split

    if (data is None) == (split is None):
        raise ValueError("give exactly one of --data DIR and --split SCENE")
    if split is not None:
        ds = load_split(split, "test", obs, pred, kind="focal", max_neighbours=max_neighbours, stride=stride)
    else:
        ds = focal_windows(data, obs, pred, max_neighbours=max_neighbours, stride=stride)
    return [ds[i] for i in range(len(ds))]


def add_subcommands(subparsers) -> None:
    """Add ``evaluate`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "evaluate",
        help="prediction benchmark (ADE/FDE, minADE/minFDE@20, NLL) on ETH/UCY-style data",
        description="Evaluate a learned sIGP checkpoint against constant velocity, the untrained heuristic "
                    "sIGP and the learned sIGP without interaction, on the same focal windows. The focal agent "
                    "is predicted; its nearest complete neighbour plays the ego (robot) with its own goal.",
    )
    p.add_argument("--checkpoint", default=None, help="planner checkpoint (default: the shipped default)")
    p.add_argument("--data", default=None, metavar="DIR", help="folder (or file) of frame/ped/x/y recordings")
    p.add_argument("--split", default=None, metavar="SCENE",
                   help="evaluate the test part of a leave-one-out fold (eth, hotel, univ, zara1, zara2)")
    p.add_argument("--obs", type=int, default=8, help="observed steps")
    p.add_argument("--pred", type=int, default=12, help="predicted steps (must equal the checkpoint's horizon)")
    p.add_argument("--top", type=int, default=20, help="minADE/minFDE over this many most likely bases")
    p.add_argument("--max-neighbours", type=int, default=12, help="crowd size cap per window (nearest first)")
    p.add_argument("--stride", type=int, default=1, help="use every STRIDE-th start frame")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--threads", type=int, default=None, help="torch threads")
    p.add_argument("--no-baselines", action="store_true", help="only the learned model")
    p.add_argument("--json", action="store_true", help="print JSON instead of the Markdown table")
    p.add_argument("--plot", default=None, metavar="DIR", help="write pictures of a few windows to DIR")
    p.add_argument("--plot-count", type=int, default=4)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .checkpoint import load_planner

    if args.threads:
        torch.set_num_threads(int(args.threads))
    planner = load_planner(args.checkpoint)
    if args.pred != planner.config.horizon:
        print(f"sigp evaluate: --pred {args.pred} differs from the checkpoint's horizon "
              f"{planner.config.horizon}", file=sys.stderr)
        return 2
    if args.obs < 2:
        print("sigp evaluate: --obs must be >= 2", file=sys.stderr)
        return 2
    try:
        windows = load_windows(args.data, args.split, args.obs, args.pred, args.max_neighbours, args.stride)
    except (ValueError, KeyError, FileNotFoundError) as err:
        print(f"sigp evaluate: {err}", file=sys.stderr)
        return 2
    if not windows:
        print("sigp evaluate: no complete windows in the data", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res = evaluate_windows(windows, planner, args.obs, top=args.top, batch_size=args.batch_size,
                           baselines=not args.no_baselines, progress=not args.no_progress)
    secs = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"checkpoint": args.checkpoint or "default", "obs": args.obs, "pred": args.pred,
                          "top": args.top, "max_neighbours": args.max_neighbours, "seconds": secs,
                          "results": res}, indent=2))
    else:
        print(markdown_table(res, args.top))
        print(f"\n{len(windows)} windows in {secs:.1f} s; ego = nearest neighbour observed over the whole "
              f"window (goal: its last position); predicted = the focal agent.")
    if args.plot:
        files = plot_windows(windows, planner, args.obs, args.plot, count=args.plot_count, top=args.top)
        print("pictures: " + ", ".join(str(f) for f in files), file=sys.stderr if args.json else sys.stdout)
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m sigp_torch.evaluate ...`` (same options as ``sigp evaluate``)."""
    parser = argparse.ArgumentParser(prog="sigp")
    sub = parser.add_subparsers(dest="command", required=True)
    add_subcommands(sub)
    args = parser.parse_args(["evaluate"] + list(sys.argv[1:] if argv is None else argv))
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
