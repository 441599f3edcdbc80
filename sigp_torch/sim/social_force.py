"""A small numpy social force crowd (Helbing & Molnar 1995; Helbing, Farkas &
Vicsek 2000; anisotropy as in Helbing & Johansson 2009).

Why our own ~200 lines and not the ``pysocialforce`` package: its
person-person force is Moussaid et al.'s angle-dependent variant rather than
Helbing's exponential one, it has a single radius for everybody (CrowdNav++
style crowds need one radius per person), no notion of a robot that is not a
pedestrian with a goal, and it needs ``numba`` (a JIT compile on first use)
and, on import, sets the root logger to DEBUG and writes ``./file.log``. The
model here is a few vectorised lines that the tests check against
hand-computed forces, with no side effects.

Per person ``i`` (position ``x_i``, velocity ``v_i``, radius ``r_i``, preferred
speed ``v0_i``, goal ``g_i``), all quantities per unit mass (m/s^2):

* goal attraction ``(v_des_i - v_i) / tau`` with ``v_des_i = e_i * min(v0_i,
  |g_i - x_i| / tau)`` and ``e_i`` the unit vector to the goal (people slow
  down when they arrive and stand at their goal; ``e_i = 0`` there);
* repulsion from each other person ``j``:
  ``A exp((r_i + r_j - d_ij) / B) n_ij w_ij`` with ``d_ij = |x_i - x_j|``,
  ``n_ij = (x_i - x_j) / d_ij`` and the anisotropy
  ``w_ij = lam + (1 - lam) (1 + cos phi_ij) / 2``, ``cos phi_ij = e_i . (-n_ij)``
  (someone ahead counts fully, someone behind by ``lam``);
* the same from the robot (centre ``x_R``, radius ``r_R``) with its own
  ``A_R``, ``B_R`` when the robot is visible;
* repulsion from wall segments: ``A_W exp((r_i - d_iW) / B_W) n_iW`` with
  ``d_iW`` the distance to the nearest point of the segment.

Velocities are capped at ``max_speed_factor * v0_i``. One simulation step of
``dt`` is integrated with semi-implicit Euler substeps of at most ``substep``
seconds (``v += h a; v = cap(v); x += h v``); during the step the robot moves
with its commanded velocity, as the harness moves it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = [
    "SocialForceConfig",
    "SocialForceCrowd",
    "desired_velocities",
    "goal_forces",
    "person_forces",
    "robot_forces",
    "wall_forces",
    "accelerations",
]


@dataclass(frozen=True)
class SocialForceConfig:
    """Parameters of the social force crowd (per unit mass).

    ``tau`` (s): relaxation time. ``ped_strength`` (m/s^2) / ``ped_range`` (m):
    ``A`` / ``B`` of the person-person repulsion; ``robot_*`` and ``wall_*``
    likewise for the robot and for walls. ``anisotropy``: ``lam`` in [0, 1]
    (1: isotropic). ``max_speed_factor``: speed cap as a multiple of each
    person's preferred speed. ``substep`` (s): longest integration substep.

    The defaults were chosen so that two people of radius 0.3 m walking
    head-on at 1.3 m/s with a 5 cm lateral offset pass without touching
    (closest centre distance about 0.63 m); with much weaker or shorter-range
    repulsion this circular model (no body forces) lets them overlap.
    """

    tau: float = 0.5
    ped_strength: float = 5.0
    ped_range: float = 0.5
    robot_strength: float = 5.0
    robot_range: float = 0.5
    wall_strength: float = 5.0
    wall_range: float = 0.2
    anisotropy: float = 0.35
    max_speed_factor: float = 1.3
    substep: float = 0.05

    def validate(self, where: str) -> None:
        """Raise a one-line ValueError naming the bad key (``where`` prefixes it)."""
        for key in ("tau", "ped_range", "robot_range", "wall_range", "substep"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{where}: 'social_force.{key}' must be > 0, got {getattr(self, key)}")
        for key in ("ped_strength", "robot_strength", "wall_strength"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"{where}: 'social_force.{key}' must be >= 0, got {getattr(self, key)}")
        if not 0.0 <= self.anisotropy <= 1.0:
            raise ValueError(f"{where}: 'social_force.anisotropy' must be in [0, 1], got {self.anisotropy}")
        if not self.max_speed_factor >= 1.0:
            raise ValueError(
                f"{where}: 'social_force.max_speed_factor' must be >= 1, got {self.max_speed_factor}"
            )


# ----------------------------------------------------------------------------
# Forces (all arrays float64; n people)
# ----------------------------------------------------------------------------


def _unit(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and norms of ``d (..., 2)``; zero vectors stay zero."""
    norm = np.linalg.norm(d, axis=-1)
    safe = np.where(norm > 1e-12, norm, 1.0)
    return np.where((norm > 1e-12)[..., None], d / safe[..., None], 0.0), norm


def desired_velocities(pos: np.ndarray, goals: np.ndarray, pref_speeds: np.ndarray, tau: float) -> np.ndarray:
    """``v_des (n, 2)`` (m/s): towards the goal at ``min(v0, distance / tau)``."""
    e, dist = _unit(goals - pos)
    return e * np.minimum(pref_speeds, dist / tau)[:, None]


def goal_forces(pos, vel, goals, pref_speeds, tau: float) -> np.ndarray:
    """Goal attraction ``(v_des - v) / tau``, ``(n, 2)`` m/s^2."""
    return (desired_velocities(pos, goals, pref_speeds, tau) - vel) / tau


def _anisotropy(e: np.ndarray, n_away: np.ndarray, lam: float) -> np.ndarray:
    """``lam + (1 - lam)(1 + cos phi)/2`` with ``cos phi = e . (-n_away)``."""
    cos_phi = -np.sum(e * n_away, axis=-1)
    return lam + (1.0 - lam) * 0.5 * (1.0 + cos_phi)


def person_forces(pos: np.ndarray, radii: np.ndarray, e: np.ndarray, strength: float, rng_b: float,
                  lam: float) -> np.ndarray:
    """Sum over ``j != i`` of the exponential person-person repulsion, ``(n, 2)``.

    ``pos (n, 2)`` m, ``radii (n,)`` m, ``e (n, 2)`` desired directions.
    """
    n = pos.shape[0]
    if n < 2 or strength == 0.0:
        return np.zeros((n, 2))
    n_ij, d = _unit(pos[:, None, :] - pos[None, :, :])  # (n, n, 2): from j to i
    mag = strength * np.exp((radii[:, None] + radii[None, :] - d) / rng_b)
    mag = mag * _anisotropy(e[:, None, :], n_ij, lam)
    np.fill_diagonal(mag, 0.0)
    return np.sum(mag[..., None] * n_ij, axis=1)


def robot_forces(pos, radii, e, robot_pos, robot_radius: float, strength: float, rng_b: float,
                 lam: float) -> np.ndarray:
    """Repulsion of every person from the robot at ``robot_pos (2,)``, ``(n, 2)``."""
    n_ir, d = _unit(pos - np.asarray(robot_pos, float)[None, :])
    mag = strength * np.exp((radii + robot_radius - d) / rng_b) * _anisotropy(e, n_ir, lam)
    return mag[:, None] * n_ir


def wall_forces(pos, radii, walls: Optional[np.ndarray], strength: float, rng_b: float) -> np.ndarray:
    """Repulsion from wall segments ``walls (m, 2, 2)`` (start, end), ``(n, 2)``."""
    n = pos.shape[0]
    if walls is None or len(walls) == 0 or strength == 0.0:
        return np.zeros((n, 2))
    a, b = walls[:, 0, :], walls[:, 1, :]  # (m, 2)
    ab = b - a
    t = np.sum((pos[:, None, :] - a[None]) * ab[None], axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    q = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]  # nearest points (n, m, 2)
    n_iw, d = _unit(pos[:, None, :] - q)
    mag = strength * np.exp((radii[:, None] - d) / rng_b)
    return np.sum(mag[..., None] * n_iw, axis=1)


def accelerations(
    pos: np.ndarray,
    vel: np.ndarray,
    goals: np.ndarray,
    pref_speeds: np.ndarray,
    radii: np.ndarray,
    cfg: SocialForceConfig,
    robot_pos: Optional[np.ndarray] = None,
    robot_radius: float = 0.0,
    walls: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Total social force per unit mass on each person, ``(n, 2)`` m/s^2.

    ``robot_pos`` ``None``: the robot is invisible (no robot term).
    """
    pos = np.asarray(pos, float)
    e, _ = _unit(np.asarray(goals, float) - pos)
    f = goal_forces(pos, np.asarray(vel, float), goals, pref_speeds, cfg.tau)
    f = f + person_forces(pos, radii, e, cfg.ped_strength, cfg.ped_range, cfg.anisotropy)
    if robot_pos is not None:
        f = f + robot_forces(pos, radii, e, robot_pos, robot_radius, cfg.robot_strength, cfg.robot_range,
                             cfg.anisotropy)
    return f + wall_forces(pos, radii, walls, cfg.wall_strength, cfg.wall_range)


# ----------------------------------------------------------------------------
# The crowd used by the harness
# ----------------------------------------------------------------------------


class SocialForceCrowd:
    """Social force humans for :func:`~sigp_torch.sim.harness.run_episode`.

    ``layout``: an :class:`~sigp_torch.sim.scenarios.EpisodeLayout` (starts,
    goals, radii, preferred speeds). People start at their desired velocity.
    ``visible``: the robot repels people. ``walls``: ``(m, 2, 2)`` segments
    (they act on people only; the harness does not collide the robot with
    them). ``goals`` may be changed between steps (goal-changing crowds).
    """

    def __init__(self, cfg: SocialForceConfig, layout, dt: float, visible: bool, robot_radius: float,
                 walls: Optional[np.ndarray] = None) -> None:
        n = layout.num_humans
        self.cfg = cfg
        self.dt = float(dt)
        self.visible = bool(visible)
        self.robot_radius = float(robot_radius)
        self.walls = None if walls is None else np.asarray(walls, float).reshape(-1, 2, 2)
        self.pos = np.asarray(layout.human_starts, float).reshape(n, 2).copy()
        self.goals = np.asarray(layout.human_goals, float).reshape(n, 2).copy()
        self.speeds = np.asarray(layout.human_pref_speeds, float).reshape(n).copy()
        self.radii = np.asarray(layout.human_radii, float).reshape(n).copy()
        self.vel = desired_velocities(self.pos, self.goals, self.speeds, cfg.tau)
        self.substeps = max(1, int(math.ceil(self.dt / cfg.substep - 1e-9)))

    def positions(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.pos, np.ones(self.pos.shape[0], bool)

    def step(self, k: int, robot_pos: np.ndarray, robot_vel: np.ndarray, robot_cmd: np.ndarray) -> None:
        """Advance by ``dt``; the robot moves from ``robot_pos`` with ``robot_cmd`` meanwhile."""
        cfg, h = self.cfg, self.dt / self.substeps
        vmax = cfg.max_speed_factor * self.speeds
        rp = np.asarray(robot_pos, float)
        cmd = np.asarray(robot_cmd, float)
        for s in range(self.substeps):
            robot = rp + cmd * (s * h) if self.visible else None
            a = accelerations(self.pos, self.vel, self.goals, self.speeds, self.radii, cfg,
                              robot, self.robot_radius, self.walls)
            v = self.vel + h * a
            speed = np.linalg.norm(v, axis=1)
            over = speed > vmax
            v[over] *= (vmax[over] / speed[over])[:, None]
            self.vel = v
            self.pos = self.pos + h * v
