"""Animations of episodes: a GIF per episode, and an MP4 when ffmpeg is there.

One frame per *state* of the episode: an episode of ``S`` steps has ``S + 1``
frames, the start (t = 0) and the state after each step (t = k dt), shown at
the simulation's pace (one frame per ``dt``). Each frame shows the people (discs
of their radius, with their last 2 s of track), the robot (disc, path so far),
its goal (star and tolerance circle), the GP mean and 1-sigma tube the planner
chose at that state (none on the last frame: no plan is made there), a
legend, axes in metres and the time.

``sigp simulate --animate [DIR]`` writes ``DIR/<planner>_<index>.gif`` (and
``.mp4``) for the episodes of the trajectory picture (``--plot-episodes`` per
planner; DIR defaults to the ``--plot`` folder).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from .harness import EpisodeResult
from .plots import GOAL, PERSON, ROBOT, _draw_plan, _plt, legend_handles

__all__ = ["render_frames", "animate_episode", "animate_run", "ffmpeg_available"]

TRAIL_S = 2.0


def ffmpeg_available() -> bool:
    """Whether imageio-ffmpeg's ffmpeg binary is there (MP4 output)."""
    try:
        import imageio_ffmpeg

        return bool(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:  # noqa: BLE001 - not installed or no binary
        return False


def _limits(r: EpisodeResult, pad: float = 0.8) -> tuple[float, float, float, float]:
    pts = [r.robot_pos, r.goal[None, :]]
    if r.humans_present.any():
        pts.append(r.humans_pos[r.humans_present])
    pts += [np.asarray(p.mean, float).reshape(-1, 2) for p in r.plans]
    xy = np.vstack(pts)
    lo, hi = xy.min(axis=0) - pad, xy.max(axis=0) + pad
    half = 0.5 * float(max(hi - lo))  # square, so the frame keeps its aspect
    c = 0.5 * (lo + hi)
    return c[0] - half, c[0] + half, c[1] - half, c[1] + half


def render_frames(r: EpisodeResult, *, size_px: int = 512, dpi: int = 100) -> np.ndarray:
    """The frames of episode ``r``: (S + 1, H, W, 3) uint8, frame ``k`` at
    time ``k * dt``. ``size_px`` (a multiple of 16 keeps video encoders
    happy) is the frame's width and height."""
    plt = _plt()
    from matplotlib.patches import Circle

    fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    ax = fig.add_axes((0.12, 0.1, 0.85, 0.8))
    x0, x1, y0, y1 = _limits(r)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.plot(r.goal[0], r.goal[1], "*", color=ROBOT, ms=11, zorder=5)
    ax.add_patch(Circle(r.goal, r.goal_tolerance, fc="none", ec=GOAL, lw=0.8, ls="--", zorder=1))
    ax.legend(handles=legend_handles(marks=False, animation=True), loc="upper left", fontsize=6, framealpha=0.8)
    title = ax.set_title("", fontsize=9)
    plans = {p.step: p for p in r.plans}
    trail = max(1, int(round(TRAIL_S / r.dt)))
    hp, pr = r.humans_pos, r.humans_present
    frames = []
    try:
        for k in range(r.steps + 1):
            arts = []
            for i in np.flatnonzero(pr[k]):
                ks = np.arange(max(0, k - trail), k + 1)
                ks = ks[pr[ks, i]]
                arts += ax.plot(hp[ks, i, 0], hp[ks, i, 1], color=PERSON, lw=0.8, zorder=3)
                c = Circle(hp[k, i], r.human_radii[i], fc="0.85", ec="0.4", lw=0.8, zorder=3)
                ax.add_patch(c)
                arts.append(c)
            arts += ax.plot(r.robot_pos[: k + 1, 0], r.robot_pos[: k + 1, 1], color=ROBOT, lw=1.4, zorder=4)
            c = Circle(r.robot_pos[k], r.robot_radius, fc=ROBOT, ec=ROBOT, alpha=0.6, zorder=4)
            ax.add_patch(c)
            arts.append(c)
            if k in plans:
                arts += _draw_plan(ax, r.robot_pos[k], plans[k], alpha=0.3, lw=1.2)
            end = f"  ({r.status})" if k == r.steps else ""
            title.set_text(f"{r.planner} #{r.index}   t = {k * r.dt:5.2f} s{end}")
            fig.canvas.draw()
            frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
            for a in arts:
                a.remove()
    finally:
        plt.close(fig)
    return np.stack(frames)


def animate_episode(r: EpisodeResult, stem: Path | str, *, mp4: Optional[bool] = None,
                    size_px: int = 512) -> list[Path]:
    """Write ``<stem>.gif`` (and ``<stem>.mp4`` when ``mp4``; default: when
    ffmpeg is there) of episode ``r``; returns the paths written."""
    import imageio.v3 as iio

    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    frames = render_frames(r, size_px=size_px)
    gif = stem.with_name(stem.name + ".gif")
    iio.imwrite(gif, frames, extension=".gif", duration=float(r.dt) * 1000.0, loop=0)
    out = [gif]
    if mp4 is None:
        mp4 = ffmpeg_available()
    if mp4:
        import imageio.v2 as iio2

        path = stem.with_name(stem.name + ".mp4")
        with iio2.get_writer(path, format="FFMPEG", mode="I", fps=1.0 / float(r.dt), codec="libx264",
                             macro_block_size=16, ffmpeg_log_level="error") as w:
            for f in frames:
                w.append_data(f)
        out.append(path)
    return out


def animate_run(results: dict[str, list[EpisodeResult]], out_dir: Path | str, episodes: int = 3,
                mp4: Optional[bool] = None) -> list[Path]:
    """Animations of the first ``episodes`` episodes of each planner (the
    ones in the trajectory picture) into ``out_dir/<planner>_<index>.gif``
    (and ``.mp4``)."""
    out = Path(out_dir)
    paths: list[Path] = []
    for p, rs in results.items():
        for r in rs[: max(0, episodes)]:
            paths += animate_episode(r, out / f"{p}_{r.index}", mp4=mp4)
    return paths
