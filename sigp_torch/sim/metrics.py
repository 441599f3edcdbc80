"""Navigation metrics (SIGP.md section 8, CrowdNav conventions).

Pure functions on arrays. A trajectory is sampled at ``S + 1`` states
``k = 0 .. S`` (``k * dt`` seconds after the start); segment ``k`` goes from
state ``k - 1`` to state ``k``.

Definitions (per episode):

* ``gap[k, i]`` = centre distance between robot and person ``i`` at state ``k``
  minus the sum of their radii (negative = overlapping bodies). Absent people
  (replay) are ignored.
* collision: some state has ``gap < 0`` (centre distance < sum of radii).
* goal reached at the first state with ``|p_k - goal| < goal_tolerance``.
  A collision at or before that state makes the episode a collision (CrowdNav
  checks collisions first). The episode is *evaluated up to its end state*:
  the first collision or goal state, else the last state.
* success: goal reached, no collision, ``k * dt <= time_limit``, no error.
  timeout: none of collision, success, error.
* navigation time: ``k_goal * dt`` for successes (NaN otherwise).
* discomfort frequency: share of states ``1 .. end`` whose smallest gap is
  ``< discomfort_dist`` (0.2 m).
* minimum gap: smallest gap over states ``0 .. end`` (NaN without people).
* path length: sum of segment lengths ``1 .. end``.
* freezing share: among segments ``1 .. end`` that start away from the goal,
  the share whose speed ``|p_k - p_{k-1}| / dt`` is below
  ``freeze_ratio * pref_speed`` (10 %).
* planning time: median and 95th percentile of the per-step times.
* minimum centre distance: smallest centre distance to a present person over
  states ``0 .. end`` (NaN without people); *contact at d* means it is ``< d``.
* path length ratio (replay, set by the harness): path length / the replaced
  person's own path length on the same episode, for successful episodes only
  (NaN otherwise, and when the reference is not positive).
* unwinnable (set by the harness, :mod:`.unwinnable`): every planner must
  collide within the first second.
* blindsided (set by the harness, replay only,
  :func:`.unwinnable.check_blindside`): the collision was with a person whose
  recorded track began less than a second before it, within reach of the
  robot (from where the robot was when the track began, every motion
  collides).

``stop_at_collision=False`` (the recorded human of a replay episode) evaluates
up to the goal state (else the last state) even after a collision; the episode
is still a collision when one occurs at or before that state.

Aggregates: Wilson score intervals (95 %) for rates, Student-t intervals for
means (or a percentile bootstrap), pooled median / p95 for planning time.
Besides the rates over all episodes: ``success_winnable`` /
``collision_winnable`` over the episodes not flagged unwinnable;
``blindsided_count`` and ``collision_foreseeable`` (collisions neither
unwinnable nor blindsided, over all episodes);
``contact_<d>`` (``d`` in :data:`CONTACT_DISTS`, e.g. ``contact_0.21``): share
of episodes without a controller error whose minimum centre distance is
``< d``; ``path_ratio`` (mean) and ``path_ratio_over_1.25`` (share of the
episodes with a path ratio whose ratio is ``> 1.25``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Optional, Sequence

import numpy as np

__all__ = [
    "EpisodeMetrics",
    "Interval",
    "gaps",
    "episode_metrics",
    "wilson_interval",
    "t_interval",
    "bootstrap_interval",
    "aggregate",
    "RATE_KEYS",
    "MEAN_KEYS",
    "CONTACT_DISTS",
    "PATH_RATIO_THRESHOLD",
    "contact_key",
    "path_ratio",
]

Z95 = 1.959963984540054


@dataclass
class EpisodeMetrics:
    success: bool
    collision: bool
    timeout: bool
    error: bool
    nav_time: float
    discomfort: float
    min_gap: float
    path_length: float
    freezing: float
    mean_speed: float
    plan_time_median: float
    plan_time_p95: float
    steps: int
    end_step: int
    min_centre_dist: float = math.nan
    path_ratio: float = math.nan
    unwinnable: bool = False
    blindsided: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def gaps(
    robot_pos: np.ndarray,
    humans_pos: np.ndarray,
    robot_radius: float,
    human_radii: np.ndarray | float,
    present: Optional[np.ndarray] = None,
) -> np.ndarray:
    """``(S + 1, n)`` surface gaps; ``+inf`` where a person is absent."""
    robot_pos = np.asarray(robot_pos, float)
    humans_pos = np.asarray(humans_pos, float).reshape(robot_pos.shape[0], -1, 2)
    n = humans_pos.shape[1]
    radii = np.broadcast_to(np.asarray(human_radii, float), (n,))
    d = np.linalg.norm(humans_pos - robot_pos[:, None, :], axis=-1)
    g = d - (robot_radius + radii)[None, :]
    if present is not None:
        g = np.where(np.asarray(present, bool), g, np.inf)
    return g


def _first(mask: np.ndarray) -> Optional[int]:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def episode_metrics(
    robot_pos: np.ndarray,
    humans_pos: np.ndarray,
    dt: float,
    goal: np.ndarray,
    *,
    robot_radius: float,
    human_radii: np.ndarray | float,
    pref_speed: float,
    goal_tolerance: float,
    time_limit: float,
    present: Optional[np.ndarray] = None,
    plan_times: Optional[np.ndarray] = None,
    error: bool = False,
    discomfort_dist: float = 0.2,
    freeze_ratio: float = 0.1,
    stop_at_collision: bool = True,
) -> EpisodeMetrics:
    """Metrics of one episode (see the module docstring for the definitions)."""
    robot_pos = np.asarray(robot_pos, float)
    S = robot_pos.shape[0] - 1
    goal = np.asarray(goal, float)
    g = gaps(robot_pos, humans_pos, robot_radius, human_radii, present)
    step_gap = g.min(axis=1) if g.shape[1] else np.full(S + 1, np.inf)
    centre = g + (robot_radius + np.broadcast_to(np.asarray(human_radii, float), (g.shape[1],)))[None, :]
    step_centre = centre.min(axis=1) if g.shape[1] else np.full(S + 1, np.inf)
    at_goal = np.linalg.norm(robot_pos - goal[None, :], axis=1) < goal_tolerance

    k_col = _first(step_gap < 0)
    k_goal = _first(at_goal)
    if not stop_at_collision:
        end = k_goal if k_goal is not None else S
        collision = k_col is not None and k_col <= end and not error
        reached = k_goal is not None and not collision
    elif k_col is not None and (k_goal is None or k_col <= k_goal):
        end = k_col
        collision = not error
        reached = False
    elif k_goal is not None:
        end = k_goal
        collision = False
        reached = True
    else:
        end = S
        collision = False
        reached = False
    success = reached and not error and k_goal * dt <= time_limit + 1e-9
    timeout = not (success or collision or error)

    nav_time = float(k_goal * dt) if success else math.nan
    if end >= 1:
        discomfort = float(np.mean(step_gap[1 : end + 1] < discomfort_dist))
    else:
        discomfort = math.nan
    finite = step_gap[: end + 1][np.isfinite(step_gap[: end + 1])]
    min_gap = float(finite.min()) if finite.size else math.nan
    finite_c = step_centre[: end + 1][np.isfinite(step_centre[: end + 1])]
    min_centre = float(finite_c.min()) if finite_c.size else math.nan
    seg = np.linalg.norm(np.diff(robot_pos[: end + 1], axis=0), axis=1)
    path_length = float(seg.sum())
    speed = seg / dt
    away = ~at_goal[:end]  # segment k starts at state k - 1
    if away.any():
        freezing = float(np.mean(speed[away] < freeze_ratio * pref_speed))
    else:
        freezing = math.nan
    mean_speed = path_length / (end * dt) if end >= 1 else math.nan
    pt = np.asarray(plan_times if plan_times is not None else [], float)
    pt = pt[np.isfinite(pt)]
    return EpisodeMetrics(
        success=bool(success),
        collision=bool(collision),
        timeout=bool(timeout),
        error=bool(error),
        nav_time=nav_time,
        discomfort=discomfort,
        min_gap=min_gap,
        path_length=path_length,
        freezing=freezing,
        mean_speed=float(mean_speed),
        plan_time_median=float(np.median(pt)) if pt.size else math.nan,
        plan_time_p95=float(np.percentile(pt, 95)) if pt.size else math.nan,
        steps=int(S),
        end_step=int(end),
        min_centre_dist=min_centre,
    )


def path_ratio(metrics: EpisodeMetrics, reference_length: float) -> float:
    """``metrics.path_length / reference_length`` for a successful episode with
    a positive finite reference, else NaN (missing)."""
    ref = float(reference_length)
    if not metrics.success or not math.isfinite(ref) or ref <= 0:
        return math.nan
    return float(metrics.path_length) / ref


# ----------------------------------------------------------------------------
# Confidence intervals
# ----------------------------------------------------------------------------


@dataclass
class Interval:
    value: float
    low: float
    high: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def wilson_interval(k: int, n: int, z: float = Z95) -> Interval:
    """Wilson score interval for ``k`` successes out of ``n``."""
    if n <= 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half), n)


def t_interval(values: Sequence[float], level: float = 0.95) -> Interval:
    """Mean with a Student-t interval over the finite ``values``."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    m = float(x.mean())
    if n == 1:
        return Interval(m, math.nan, math.nan, 1)
    from scipy import stats

    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    return Interval(m, m - half, m + half, n)


def bootstrap_interval(
    values: Sequence[float],
    level: float = 0.95,
    n_boot: int = 2000,
    rng: Optional[np.random.Generator] = None,
    stat=np.mean,
) -> Interval:
    """Percentile bootstrap interval of ``stat`` over the finite ``values``."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    v = float(stat(x))
    if n == 1:
        return Interval(v, math.nan, math.nan, 1)
    rng = np.random.default_rng(0) if rng is None else rng
    idx = rng.integers(0, n, size=(n_boot, n))
    boots = np.asarray([stat(row) for row in x[idx]])
    a = (1 - level) / 2
    return Interval(v, float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a)), n)


RATE_KEYS = ("success", "collision", "timeout", "error")
MEAN_KEYS = ("nav_time", "min_gap", "discomfort", "path_length", "freezing", "mean_speed", "path_ratio")
#: Centre distances (m) of the contact rates (DistNav-style, besides the radius-sum collision).
CONTACT_DISTS = (0.21, 0.3)
#: Path length ratios above this count as detours (DistNav-style).
PATH_RATIO_THRESHOLD = 1.25


def contact_key(dist: float) -> str:
    """Summary key of the contact rate at ``dist`` (``0.21`` -> ``contact_0.21``)."""
    return f"contact_{float(dist):g}"

# Natural ranges: interval ends are clipped to them (a t-interval of a share can
# otherwise reach below 0).
_RANGES = {
    "nav_time": (0.0, math.inf),
    "discomfort": (0.0, 1.0),
    "path_length": (0.0, math.inf),
    "freezing": (0.0, 1.0),
    "mean_speed": (0.0, math.inf),
    "path_ratio": (0.0, math.inf),
}


def _clip(iv: Interval, lo: float, hi: float) -> Interval:
    def c(x: float) -> float:
        return x if not math.isfinite(x) else min(max(x, lo), hi)

    return Interval(iv.value, c(iv.low), c(iv.high), iv.n)


def aggregate(
    episodes: Sequence[EpisodeMetrics],
    plan_times: Optional[Sequence[np.ndarray]] = None,
    method: str = "t",
    rng: Optional[np.random.Generator] = None,
    contact_dists: Sequence[float] = CONTACT_DISTS,
) -> dict[str, Any]:
    """Aggregate per-episode metrics.

    Rates (``success``, ``collision``, ``timeout``, ``error``) get Wilson
    intervals over all episodes. Means get t (``method="t"``) or bootstrap
    intervals over the finite per-episode values, excluding episodes that
    ended in a controller error (``nav_time`` is finite only for successes,
    so its mean is over successful episodes). Planning time: median and p95
    of the pooled per-step times when ``plan_times`` is given, else of the
    per-episode medians / p95s. Interval ends are clipped to each metric's
    natural range (shares to [0, 1], times and lengths to >= 0). The
    unwinnable split, contact rates and path-ratio share are described in the
    module docstring; a rate without episodes is NaN with ``n == 0`` (shown as
    missing).
    """
    if method not in ("t", "bootstrap"):
        raise ValueError(f"method must be 't' or 'bootstrap', got {method!r}")
    dists = [float(d) for d in contact_dists]
    if any(not math.isfinite(d) or d <= 0 for d in dists):
        raise ValueError(f"contact_dists must be positive distances, got {list(contact_dists)!r}")
    n = len(episodes)
    out: dict[str, Any] = {"episodes": n}
    for key in RATE_KEYS:
        k = sum(bool(getattr(e, key)) for e in episodes)
        out[key] = wilson_interval(k, n)
        out[f"{key}_count"] = k
    ok = [e for e in episodes if not e.error]
    for key in MEAN_KEYS:
        vals = [getattr(e, key) for e in ok]
        iv = t_interval(vals) if method == "t" else bootstrap_interval(vals, rng=rng)
        out[key] = _clip(iv, *_RANGES[key]) if key in _RANGES else iv
    winnable = [e for e in episodes if not e.unwinnable]
    out["unwinnable_count"] = n - len(winnable)
    out["winnable_episodes"] = len(winnable)
    for key in ("success", "collision"):
        out[f"{key}_winnable"] = wilson_interval(sum(bool(getattr(e, key)) for e in winnable), len(winnable))
    out["blindsided_count"] = sum(bool(e.blindsided) for e in episodes)
    out["collision_foreseeable"] = wilson_interval(
        sum(bool(e.collision) and not e.unwinnable and not e.blindsided for e in episodes), n)
    for d in dists:
        k = sum(math.isfinite(e.min_centre_dist) and e.min_centre_dist < d for e in ok)
        out[contact_key(d)] = wilson_interval(k, len(ok))
    ratios = [e.path_ratio for e in ok if math.isfinite(e.path_ratio)]
    out[f"path_ratio_over_{PATH_RATIO_THRESHOLD:g}"] = wilson_interval(
        sum(r > PATH_RATIO_THRESHOLD for r in ratios), len(ratios)
    )
    if plan_times is not None:
        pooled = np.concatenate([np.asarray(p, float).ravel() for p in plan_times] or [np.zeros(0)])
        pooled = pooled[np.isfinite(pooled)]
        out["plan_time_median"] = float(np.median(pooled)) if pooled.size else math.nan
        out["plan_time_p95"] = float(np.percentile(pooled, 95)) if pooled.size else math.nan
    else:
        med = np.asarray([e.plan_time_median for e in episodes], float)
        p95 = np.asarray([e.plan_time_p95 for e in episodes], float)
        out["plan_time_median"] = float(np.nanmedian(med)) if np.isfinite(med).any() else math.nan
        out["plan_time_p95"] = float(np.nanmedian(p95)) if np.isfinite(p95).any() else math.nan
    return out
