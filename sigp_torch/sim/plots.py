"""Pictures of benchmark runs (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .harness import EpisodeResult

__all__ = ["plot_trajectories", "plot_metrics", "plot_run", "tube_path", "time_marks", "legend_handles"]

_STATUS_COLOUR = {"success": "tab:green", "collision": "tab:red", "timeout": "tab:orange", "error": "tab:purple"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, rect=None) -> Path:
    """Lay out (within ``rect``, figure fractions), write (creating the
    folder) and close ``fig``; returns the path."""
    if rect is None:
        fig.tight_layout()
    else:
        fig.tight_layout(rect=rect)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")  # a legend wider than a one-column figure stays whole
    _plt().close(fig)
    return path


# Colours shared with :mod:`.animate`.
ROBOT, PERSON, GOAL, PLAN, REPLAY = "tab:blue", "0.55", "tab:green", "tab:orange", "tab:green"
TIME_MARK_S = 2.0


def _disc(c, r: float, n: int = 40) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)  # counter-clockwise
    return np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)])


def tube_path(mean: np.ndarray, sigma: np.ndarray, start=None):
    """A matplotlib ``Path`` of a 1-sigma tube: discs of radius ``sigma`` at
    the ``mean`` points (T, 2) joined by the quadrilaterals between
    neighbours, all counter-clockwise, so a fill (non-zero rule) paints their
    union once. ``start`` (the robot's position) joins in with sigma 0."""
    from matplotlib.path import Path as MPath

    pts = np.asarray(mean, float).reshape(-1, 2)
    sig = np.asarray(sigma, float).reshape(-1)
    if start is not None:
        pts = np.vstack([np.asarray(start, float).reshape(1, 2), pts])
        sig = np.concatenate([[0.0], sig])
    polys = [_disc(c, s) for c, s in zip(pts, sig) if s > 0]
    for (p0, s0), (p1, s1) in zip(zip(pts[:-1], sig[:-1]), zip(pts[1:], sig[1:])):
        d = p1 - p0
        n = np.hypot(d[0], d[1])
        if n < 1e-12:
            continue
        nv = np.array([-d[1], d[0]]) / n
        quad = np.array([p0 - s0 * nv, p1 - s1 * nv, p1 + s1 * nv, p0 + s0 * nv])
        x, y = quad[:, 0], quad[:, 1]
        if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
            quad = quad[::-1]
        polys.append(quad)
    verts, codes = [], []
    for poly in polys:
        verts += [*poly, poly[0]]
        codes += [MPath.MOVETO] + [MPath.LINETO] * (len(poly) - 1) + [MPath.CLOSEPOLY]
    if not verts:
        return MPath(np.zeros((0, 2)))
    return MPath(np.array(verts), codes)


def time_marks(r: EpisodeResult, every_s: float = TIME_MARK_S) -> np.ndarray:
    """State indices of the robot's time marks: every ``every_s`` seconds
    (``t = every_s, 2 every_s, ...`` up to the episode's end)."""
    every = max(1, int(round(every_s / r.dt)))
    return np.arange(every, r.steps + 1, every)


def legend_handles(*, replay: bool = False, collision: bool = False, marks: bool = True,
                   animation: bool = False) -> list:
    """Proxy artists for the legend of trajectory pictures (or, with
    ``animation``, of animation frames)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    h = [
        Line2D([], [], color=ROBOT, lw=1.6, marker="o", mfc=ROBOT if animation else "none",
               label="robot (disc, path so far)" if animation else "robot (path, start circle)"),
        Line2D([], [], color=ROBOT, ls="none", marker="*", ms=9,
               label="robot goal (dashed: tolerance)" if animation else "robot goal"),
        Line2D([], [], color=PERSON, lw=0.8, marker="o", ms=6, mfc="0.85",
               label="people (last 2 s)" if animation else "people (final discs)"),
        Line2D([], [], color=PLAN, lw=1.0, label="chosen GP mean"),
        Patch(fc=PLAN, alpha=0.25, label="GP 1-sigma tube"),
    ]
    if marks:
        h.append(Line2D([], [], color=ROBOT, ls="none", marker="o", ms=3,
                        label=f"robot every {TIME_MARK_S:g} s (labelled)"))
    if replay:
        h.append(Line2D([], [], color=REPLAY, lw=1.0, ls="--", label="replaced person's own walk"))
    if collision:
        h.append(Line2D([], [], color="tab:red", ls="none", marker="x", mew=2, label="collision"))
    return h


def _draw_plan(ax, start, snap, alpha: float = 0.15, lw: float = 0.9):
    """The chosen GP mean (from ``start``) and its 1-sigma tube; returns the artists."""
    from matplotlib.patches import PathPatch

    mean = np.vstack([start, snap.mean])
    arts = ax.plot(mean[:, 0], mean[:, 1], color=PLAN, lw=lw, alpha=0.9, zorder=2)
    if snap.var is not None:
        sig = np.sqrt(np.clip(np.asarray(snap.var, float), 0.0, None))
        patch = PathPatch(tube_path(snap.mean, sig, start=start), fc=PLAN, ec="none", alpha=alpha, zorder=2)
        ax.add_patch(patch)
        arts.append(patch)
    return arts


def _draw_episode(ax, r: EpisodeResult, plan_every_s: float = 2.0) -> None:
    from matplotlib.patches import Circle

    hp, pr = r.humans_pos, r.humans_present
    for i in range(hp.shape[1]):
        idx = np.flatnonzero(pr[:, i])
        if idx.size == 0:
            continue
        xy = hp[idx, i]
        ax.plot(xy[:, 0], xy[:, 1], color=PERSON, lw=0.8, zorder=1)
        ax.plot(xy[0, 0], xy[0, 1], "o", color=PERSON, ms=2.5, zorder=1)
        ax.add_patch(Circle(xy[-1], r.human_radii[i], fc="0.85", ec="0.45", lw=0.6, zorder=1))
    # Chosen plans: GP mean and 1-sigma tube every few seconds.
    every = max(1, int(round(plan_every_s / r.dt)))
    for snap in r.plans:
        if snap.step % every == 0:
            _draw_plan(ax, r.robot_pos[min(snap.step, r.steps)], snap)
    hpos = getattr(r, "human_pos", None)
    if hpos is not None:  # replay: the replaced person's own recorded walk
        ax.plot(hpos[:, 0], hpos[:, 1], color=REPLAY, lw=1.0, ls="--", zorder=2)
    rp = r.robot_pos
    ax.plot(rp[:, 0], rp[:, 1], color=ROBOT, lw=1.6, zorder=3)
    ax.add_patch(Circle(rp[0], r.robot_radius, fc="none", ec=ROBOT, lw=1.0, zorder=3))
    ax.add_patch(Circle(rp[-1], r.robot_radius, fc=ROBOT, ec=ROBOT, alpha=0.5, zorder=3))
    ax.plot(r.goal[0], r.goal[1], "*", color=ROBOT, ms=9, zorder=3)
    marks = time_marks(r)
    if marks.size:
        ax.plot(rp[marks, 0], rp[marks, 1], "o", color=ROBOT, ms=2.5, zorder=4)
        for k in marks:
            ax.annotate(f"{k * r.dt:g} s", rp[k], xytext=(3, 3), textcoords="offset points", fontsize=5,
                        color=ROBOT, zorder=4)
    if r.status == "collision":
        ax.plot(rp[-1, 0], rp[-1, 1], "x", color="tab:red", ms=10, mew=2, zorder=4)
    t = r.metrics.nav_time
    label = f"{r.planner} #{r.index}: {r.status}" + (f" {t:.1f}s" if math.isfinite(t) else "")
    ax.set_title(label, fontsize=8, color=_STATUS_COLOUR.get(r.status, "black"))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.grid(True, lw=0.3, alpha=0.5)


def plot_trajectories(
    results: dict[str, list[EpisodeResult]], path: Path | str, episodes: int = 3
) -> Path:
    """A grid: one row per planner, one column per episode (the same seeded
    episodes in each column). Robot in blue (dots labelled with the time
    every 2 s) with its chosen GP means (orange, every 2 s) and 1-sigma tubes;
    people in grey (final positions as discs); in replay the replaced person's
    recorded walk dashed green. A legend below the grid; axes in metres."""
    plt = _plt()
    planners = list(results)
    cols = max(1, min(episodes, max((len(v) for v in results.values()), default=1)))
    height = 3.2 * len(planners) + 0.7
    fig, axes = plt.subplots(len(planners), cols, figsize=(3.2 * cols, height), squeeze=False)
    shown = []
    for row, p in enumerate(planners):
        for c in range(cols):
            ax = axes[row][c]
            if c < len(results[p]):
                _draw_episode(ax, results[p][c])
                shown.append(results[p][c])
            else:
                ax.axis("off")
    handles = legend_handles(replay=any(getattr(r, "human_pos", None) is not None for r in shown),
                             collision=any(r.status == "collision" for r in shown))
    ncol = min(len(handles), 2 if cols < 2 else 4)
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=6.5, frameon=False)
    rows = -(-len(handles) // ncol)
    return _save(fig, path, rect=(0, (0.15 + 0.15 * rows) / height, 1, 1))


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
