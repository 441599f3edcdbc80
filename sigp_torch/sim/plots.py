"""Pictures of benchmark runs (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .harness import EpisodeResult

__all__ = ["plot_trajectories", "plot_metrics", "plot_run"]

_STATUS_COLOUR = {"success": "tab:green", "collision": "tab:red", "timeout": "tab:orange", "error": "tab:purple"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> Path:
    """Lay out, write (creating the folder) and close ``fig``; returns the path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _draw_episode(ax, r: EpisodeResult, plan_every_s: float = 2.0) -> None:
    from matplotlib.patches import Circle

    hp, pr = r.humans_pos, r.humans_present
    for i in range(hp.shape[1]):
        idx = np.flatnonzero(pr[:, i])
        if idx.size == 0:
            continue
        xy = hp[idx, i]
        ax.plot(xy[:, 0], xy[:, 1], color="0.55", lw=0.8, zorder=1)
        ax.plot(xy[0, 0], xy[0, 1], "o", color="0.55", ms=2.5, zorder=1)
        ax.add_patch(Circle(xy[-1], r.human_radii[i], fc="0.85", ec="0.45", lw=0.6, zorder=1))
    # Chosen plans: GP mean and a 1-sigma tube (union of discs) every few seconds.
    every = max(1, int(round(plan_every_s / r.dt)))
    for snap in r.plans:
        if snap.step % every:
            continue
        mean = np.vstack([r.robot_pos[min(snap.step, r.steps)], snap.mean])
        ax.plot(mean[:, 0], mean[:, 1], color="tab:orange", lw=0.9, alpha=0.9, zorder=2)
        if snap.var is not None:
            sig = np.sqrt(np.clip(snap.var, 0.0, None))
            for (x, y), s in zip(snap.mean, sig):
                ax.add_patch(Circle((x, y), s, fc="tab:orange", ec="none", alpha=0.07, zorder=2))
    hpos = getattr(r, "human_pos", None)
    if hpos is not None:  # replay: the replaced person's own recorded walk
        ax.plot(hpos[:, 0], hpos[:, 1], color="tab:green", lw=1.0, ls="--", zorder=2)
    rp = r.robot_pos
    ax.plot(rp[:, 0], rp[:, 1], color="tab:blue", lw=1.6, zorder=3)
    ax.add_patch(Circle(rp[0], r.robot_radius, fc="none", ec="tab:blue", lw=1.0, zorder=3))
    ax.add_patch(Circle(rp[-1], r.robot_radius, fc="tab:blue", ec="tab:blue", alpha=0.5, zorder=3))
    ax.plot(r.goal[0], r.goal[1], "*", color="tab:blue", ms=9, zorder=3)
    if r.status == "collision":
        ax.plot(rp[-1, 0], rp[-1, 1], "x", color="tab:red", ms=10, mew=2, zorder=4)
    t = r.metrics.nav_time
    label = f"{r.planner} #{r.index}: {r.status}" + (f" {t:.1f}s" if math.isfinite(t) else "")
    ax.set_title(label, fontsize=8, color=_STATUS_COLOUR.get(r.status, "black"))
    ax.set_aspect("equal", adjustable="datalim")
    ax.tick_params(labelsize=6)
    ax.grid(True, lw=0.3, alpha=0.5)


def plot_trajectories(
    results: dict[str, list[EpisodeResult]], path: Path | str, episodes: int = 3
) -> Path:
    """A grid: one row per planner, one column per episode (the same seeded
    episodes in each column). Robot in blue with its chosen GP means (orange)
    and 1-sigma tubes; humans in grey (final positions as discs); in replay
    the replaced person's recorded walk dashed green."""
    plt = _plt()
    planners = list(results)
    cols = max(1, min(episodes, max((len(v) for v in results.values()), default=1)))
    fig, axes = plt.subplots(
        len(planners), cols, figsize=(3.2 * cols, 3.2 * len(planners)), squeeze=False
    )
    for row, p in enumerate(planners):
        for c in range(cols):
            ax = axes[row][c]
            if c < len(results[p]):
                _draw_episode(ax, results[p][c])
            else:
                ax.axis("off")
    return _save(fig, path)


_BARS = [
    ("success", "success rate", 1.0),
    ("collision", "collision rate", 1.0),
    ("timeout", "timeout rate", 1.0),
    ("nav_time", "navigation time (s)", 1.0),
    ("min_gap", "minimum gap (m)", 1.0),
    ("discomfort", "discomfort frequency", 1.0),
    ("freezing", "freezing share", 1.0),
    ("plan_time_median", "planning time median (ms)", 1000.0),
]


def plot_metrics(summary: dict[str, dict[str, Any]], path: Path | str) -> Path:
    """Bar chart of the aggregated metrics per planner with 95 % intervals."""
    plt = _plt()
    planners = list(summary)
    cols = 4
    rows = math.ceil(len(_BARS) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.8 * rows), squeeze=False)
    x = np.arange(len(planners))
    colours = [f"C{i % 10}" for i in range(len(planners))]
    for ax, (key, title, scale) in zip(axes.ravel(), _BARS):
        vals, lo, hi = [], [], []
        for p in planners:
            v = summary[p].get(key)
            if isinstance(v, dict):
                val, low, high = v.get("value"), v.get("low"), v.get("high")
            elif hasattr(v, "value"):
                val, low, high = v.value, v.low, v.high
            else:
                val, low, high = v, None, None
            val = math.nan if val is None else float(val) * scale
            vals.append(val)
            low = val if low is None or not math.isfinite(low) else float(low) * scale
            high = val if high is None or not math.isfinite(high) else float(high) * scale
            lo.append(max(0.0, val - low) if math.isfinite(val) else 0.0)
            hi.append(max(0.0, high - val) if math.isfinite(val) else 0.0)
        heights = [0.0 if not math.isfinite(v) else v for v in vals]
        ax.bar(x, heights, color=colours, yerr=[lo, hi], capsize=3)
        ax.set_xticks(x, planners, rotation=30, ha="right", fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", lw=0.3, alpha=0.5)
    for ax in axes.ravel()[len(_BARS):]:
        ax.axis("off")
    return _save(fig, path)


def plot_run(
    results: dict[str, list[EpisodeResult]],
    summary: dict[str, dict[str, Any]],
    out_dir: Path | str,
    episodes: int = 3,
    prefix: str = "",
) -> list[Path]:
    """Write ``trajectories.png`` and ``metrics.png`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_trajectories(results, out / f"{prefix}trajectories.png", episodes=episodes),
        plot_metrics(summary, out / f"{prefix}metrics.png"),
    ]
