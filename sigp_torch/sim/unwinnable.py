"""Unwinnable episodes: layouts in which every planner must collide.

An episode is *unwinnable* when no robot motion that respects the robot's
maximum speed avoids a collision during the first ``horizon`` seconds
(default 1 s), given where the other people are at the simulation's states
``k * dt``, ``k = 0 .. K`` with ``K = floor(horizon / dt)``:

* the people's positions are the recorded tracks (replay), or, for ORCA
  crowds (scenarios without their own ``make_crowd``: circle/square
  crossing, corridor), the crowd simulated *without* the robot, which is
  exactly what the humans do in the invisible setting. In the visible
  setting (humans avoid the robot) and for scenarios with their own crowd
  (social force, goal changes) the people's motion depends on the robot or
  on the crowd's random stream, so only an overlap at ``t = 0`` counts;
* the simulation checks collisions at the states only (centre distance
  ``<`` radius sum), and the robot's state ``k`` can be anywhere within
  ``max_speed * dt`` of state ``k - 1``.

The check (:func:`trapped_state`) first tests ``t = 0`` exactly. After that it
propagates the set of collision-free reachable positions on a square grid
(spacing ``resolution``, centred on the start) with a *relaxed* robot: a step
may be ``2 e`` longer and a person ``e`` closer (``e = resolution / sqrt(2)``,
the farthest any point is from its nearest grid point). Every real
collision-free motion rounds to a relaxed grid motion, so an empty relaxed
set proves the episode unwinnable; the flag can only miss layouts whose way
out is narrower than about ``2 e`` (1.4 cm at the default resolution).

:func:`check_layout` works on a sampled layout alone (no planner). It also
reports whether the layout is *threatened*: someone's path comes within the
radius sum of the robot's start within the horizon, so a robot that stays put
collides. Unwinnable implies threatened; ``corridor`` and ``replay`` redraw
threatened layouts (``reject_unwinnable``), which leaves none unwinnable.
:func:`unwinnable_share` counts the flag over the layouts ``sigp simulate``
would run (``sigp unwinnable --scenario corridor``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np

from .scenario_base import track_positions
from .seeding import episode_seed

if TYPE_CHECKING:  # pragma: no cover
    from .scenario_base import EpisodeLayout, Scenario

__all__ = [
    "ReachCheck",
    "trapped_state",
    "human_paths",
    "check_layout",
    "episode_layout",
    "unwinnable_share",
    "check_blindside",
    "DEFAULT_HORIZON",
]

#: Seconds after the start within which a forced collision makes an episode unwinnable.
DEFAULT_HORIZON = 1.0


def _plain_orca(scenario) -> bool:
    """The harness gives this scenario the plain ORCA crowd (:func:`.crowds.make_crowd`)."""
    return getattr(scenario, "make_crowd", None) is None


@dataclass(frozen=True)
class ReachCheck:
    """Result of :func:`check_layout`.

    ``unwinnable``: every robot motion collides by ``time`` (seconds, a state
    time). ``people``: indices (into the layout's people) of those whose bodies
    can reach the robot at that state. ``reason``: one line, ``None`` when the
    episode is winnable. ``threatened``: a robot that stays at its start
    collides within the horizon (someone's path comes within the radius sum of
    the start); ``unwinnable`` implies it, and its absence proves the episode
    winnable (the spawn rule of ``corridor`` and ``replay``).
    """

    unwinnable: bool
    time: Optional[float] = None
    people: tuple[int, ...] = ()
    reason: Optional[str] = None
    threatened: bool = False


def _positive(value: float, name: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


def trapped_state(
    robot_start: np.ndarray,
    humans_pos: np.ndarray,
    present: Optional[np.ndarray],
    radius_sum: np.ndarray | float,
    max_step: float,
    resolution: float = 0.01,
) -> Optional[tuple[int, tuple[int, ...]]]:
    """First state at which every reachable robot position collides.

    ``humans_pos (K + 1, n, 2)`` and ``present (K + 1, n)`` (None: all present)
    give the people at states ``0 .. K``; ``radius_sum`` is the robot's radius
    plus each person's; the robot moves at most ``max_step`` metres per state.
    Returns ``(k, people)`` (people within reach at state ``k``), or ``None``
    when some motion stays collision-free through state ``K``. See the module
    docstring for the grid relaxation (sound: ``(k, ...)`` is a proof).
    """
    from scipy.ndimage import distance_transform_edt

    s = np.asarray(robot_start, float).reshape(-1)
    if s.shape != (2,) or not np.all(np.isfinite(s)):
        raise ValueError(f"robot_start must be a finite (2,) point, got {robot_start!r}")
    hp = np.asarray(humans_pos, float)
    if hp.ndim != 3 or hp.shape[2] != 2 or hp.shape[0] < 1:
        raise ValueError(f"humans_pos must have shape (K + 1, n, 2), got {hp.shape}")
    K1, n = hp.shape[0], hp.shape[1]
    pr = np.ones((K1, n), bool) if present is None else np.asarray(present, bool)
    if pr.shape != (K1, n):
        raise ValueError(f"present must have shape {(K1, n)}, got {pr.shape}")
    rs = np.broadcast_to(np.asarray(radius_sum, float), (n,)).copy() if n else np.zeros(0)
    if np.any(~np.isfinite(rs)) or np.any(rs <= 0):
        raise ValueError(f"radius_sum must be > 0, got {radius_sum!r}")
    step = _positive(max_step, "max_step", allow_zero=True)
    h = _positive(resolution, "resolution")
    if n == 0:
        return None
    hp = np.where(pr[..., None], hp, 0.0)
    if not np.all(np.isfinite(hp)):
        raise ValueError("humans_pos must be finite where present")

    d = np.linalg.norm(hp - s, axis=-1)  # (K + 1, n)
    hit0 = pr[0] & (d[0] < rs)
    if hit0.any():
        return 0, tuple(int(i) for i in np.flatnonzero(hit0))
    K = K1 - 1
    if K == 0:
        return None
    e = h / math.sqrt(2.0)
    reach = step * np.arange(K1) + e
    near = pr & (d < rs[None, :] + reach[:, None])
    if not near[1:].any():  # nobody can touch the reachable disc: staying put is safe
        return None
    m = int(math.ceil((K * step + e) / h)) + 1
    offs = np.arange(-m, m + 1) * h
    gx, gy = np.meshgrid(offs, offs, indexing="ij")
    from_start = np.hypot(gx, gy)
    cur = np.zeros(gx.shape, bool)
    cur[m, m] = True  # the start itself is a grid point
    relaxed_step = step + 2.0 * e
    for k in range(1, K1):
        nxt = distance_transform_edt(~cur) * h <= relaxed_step + 1e-12
        nxt &= from_start <= k * step + e + 1e-12
        for i in np.flatnonzero(near[k]):
            nxt &= np.hypot(gx + (s[0] - hp[k, i, 0]), gy + (s[1] - hp[k, i, 1])) >= rs[i] - e
        if not nxt.any():
            return k, tuple(int(i) for i in np.flatnonzero(near[k]))
        cur = nxt
    return None


def human_paths(scenario: "Scenario", layout: "EpisodeLayout", steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The people's positions ``(steps + 1, n, 2)`` and presence at states
    ``0 .. steps`` when they ignore the robot: recorded tracks (replay) or the
    ORCA crowd without the robot (the invisible setting's own simulation)."""
    steps = int(steps)
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    n = layout.num_humans
    if layout.tracks is not None:
        return track_positions(layout.tracks, np.arange(steps + 1) * scenario.dt)
    if not _plain_orca(scenario):
        raise ValueError(f"human_paths: scenario kind {scenario.kind!r} has no robot-independent crowd")
    from .crowds import OrcaCrowd

    crowd = OrcaCrowd(scenario, layout, visible=False)
    pos = np.zeros((steps + 1, n, 2))
    pos[0] = layout.human_starts
    zero = np.zeros(2)
    for k in range(steps):
        crowd.step(k, layout.robot_start, zero, zero)
        pos[k + 1] = crowd.pos
    return pos, np.ones((steps + 1, n), bool)


def _people_names(layout: "EpisodeLayout", people) -> tuple[str, list[str]]:
    """How a reason names ``people`` (indices into the layout's people): ``("ped", the
    recording's ped ids)`` in replay, else ``("person", the indices)``."""
    ids = layout.info.get("ped_ids")  # replay: the recording's ped ids
    if ids is not None and len(ids) == layout.num_humans:
        return "ped", [str(ids[i]) for i in people]
    return "person", [str(int(i)) for i in people]


def check_layout(
    scenario: "Scenario",
    layout: "EpisodeLayout",
    *,
    visible: Optional[bool] = None,
    horizon: float = DEFAULT_HORIZON,
    resolution: float = 0.01,
) -> ReachCheck:
    """Is the episode ``layout`` of ``scenario`` unwinnable for every planner?

    ``visible`` (default: the scenario's setting) matters for ORCA crowds
    only: with a visible robot the humans react to it, so only an overlap at
    ``t = 0`` counts. See the module docstring for the definition.
    """
    horizon = _positive(horizon, "horizon", allow_zero=True)
    dt = float(scenario.dt)
    visible = scenario.visible if visible is None else bool(visible)
    robot_independent = layout.tracks is not None or (_plain_orca(scenario) and not visible)
    K = int(math.floor(horizon / dt + 1e-9)) if robot_independent else 0
    if K > 0:
        pos, pr = human_paths(scenario, layout, K)
    else:
        n = layout.num_humans
        pos, pr = np.asarray(layout.human_starts, float).reshape(1, n, 2), None
        if layout.tracks is not None:
            pos, pr = human_paths(scenario, layout, 0)
    rr = float(scenario.robot.radius)
    rsum = rr + np.asarray(layout.human_radii, float)
    hit = trapped_state(layout.robot_start, pos, pr, rsum, float(scenario.robot.max_speed) * dt, resolution)
    stay = np.linalg.norm(np.asarray(pos, float) - np.asarray(layout.robot_start, float), axis=-1) < rsum
    threatened = bool(np.any(stay if pr is None else (stay & np.asarray(pr, bool))))
    if hit is None:
        return ReachCheck(False, threatened=threatened)
    k, people = hit
    t = k * dt
    label, names = _people_names(layout, people)
    if k == 0:
        d = float(np.min(np.linalg.norm(pos[0, list(people)] - layout.robot_start, axis=1)))
        reason = f"{label} {names[0]} overlaps the robot at t=0 (centre distance {d:.2f} m)"
    else:
        reason = f"every robot motion collides by t={t:.2f} s ({label}s within reach: {', '.join(names)})"
    return ReachCheck(True, t, people, reason, threatened=True)


def check_blindside(
    scenario: "Scenario",
    layout: "EpisodeLayout",
    robot_pos: np.ndarray,
    end_step: int,
    collision: bool,
    *,
    horizon: float = DEFAULT_HORIZON,
    resolution: float = 0.01,
) -> ReachCheck:
    """Was the episode's collision with someone who *appeared* within reach?

    Replay only (recorded tracks begin and end during an episode; other
    crowds are present from the start, so nothing is flagged). The episode
    is *blindsided* when it ended in a collision at state ``end_step`` with a
    person whose track began at a state ``k0 >= 1`` less than ``horizon``
    seconds before, and from the robot's position at state ``k0`` (where it
    was when that person first existed: a position chosen without knowing of
    them) every motion within the speed limit collides with someone (the
    recorded tracks) by state ``k0 + K``,
    ``K = floor(horizon / dt)`` (:func:`trapped_state`, the same sound grid
    relaxation; an overlap at ``k0`` itself counts), while without that
    person some motion stays clear (so the people the robot could see were
    not what trapped it): no planner in its place could have avoided it. Unlike
    ``unwinnable`` (the layout alone), this depends on where the robot was.
    ``robot_pos (>= end_step + 1, 2)``: the robot's states.
    """
    horizon = _positive(horizon, "horizon", allow_zero=True)
    if not collision or layout.tracks is None:
        return ReachCheck(False)
    dt = float(scenario.dt)
    kc = int(end_step)
    K = int(math.floor(horizon / dt + 1e-9))
    rp = np.asarray(robot_pos, float)
    if rp.ndim != 2 or rp.shape[1] != 2 or rp.shape[0] <= kc:
        raise ValueError(f"robot_pos must have shape (>= {kc + 1}, 2), got {rp.shape}")
    rr = float(scenario.robot.radius)
    rsum = rr + np.asarray(layout.human_radii, float)
    pos_c, pr_c = track_positions(layout.tracks, np.array([kc * dt]))
    hit_now = pr_c[0] & (np.linalg.norm(pos_c[0] - rp[kc], axis=-1) < rsum)
    step = float(scenario.robot.max_speed) * dt
    for i in np.flatnonzero(hit_now):
        t0 = float(layout.tracks[i][0][0])  # the track's first time
        k0 = int(math.ceil(t0 / dt - 1e-9))  # the first state at which it is present
        if k0 < 1 or (kc - k0) * dt >= horizon - 1e-9:
            continue
        times = (k0 + np.arange(K + 1)) * dt
        pos, pr = track_positions(layout.tracks, times)
        hit = trapped_state(rp[k0], pos, pr, rsum, step, resolution)
        without = pr.copy()
        without[:, i] = False
        if hit is not None and trapped_state(rp[k0], pos, without, rsum, step, resolution) is None:
            label, (name,) = _people_names(layout, (int(i),))
            reason = (f"{label} {name} appeared at t={k0 * dt:.2f} s within reach: every robot motion from "
                      f"there collides by t={(k0 + hit[0]) * dt:.2f} s")
            return ReachCheck(True, (k0 + hit[0]) * dt, (int(i),), reason, threatened=True)
    return ReachCheck(False)


def episode_layout(scenario: "Scenario", seed: int) -> "EpisodeLayout":
    """The layout :func:`~sigp_torch.sim.harness.run_episode` samples for ``seed``
    (the first stream spawned from it)."""
    layout_rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[0])
    return scenario.sample(layout_rng)


def unwinnable_share(
    scenario: "Scenario", episodes: int, seed: int = 0, *, visible: Optional[bool] = None
) -> dict:
    """Count unwinnable layouts among the ``episodes`` episodes of a run seeded
    with ``seed`` (the same layouts as ``sigp simulate --seed``)."""
    if int(episodes) < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    flagged = []
    threatened = 0
    for i in range(int(episodes)):
        chk = check_layout(scenario, episode_layout(scenario, episode_seed(seed, i)), visible=visible)
        threatened += chk.threatened
        if chk.unwinnable:
            flagged.append((i, chk.reason))
    n = int(episodes)
    return {"episodes": n, "unwinnable": len(flagged), "share": len(flagged) / n,
            "threatened": threatened, "threatened_share": threatened / n, "flagged": flagged}


if __name__ == "__main__":  # pragma: no cover
    import sys

    from ..cli import main as _sigp  # one parser: python -m sigp_torch.sim.unwinnable = sigp unwinnable

    sys.exit(_sigp(["unwinnable", *sys.argv[1:]]))
