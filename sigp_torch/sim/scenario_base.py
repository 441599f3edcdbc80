"""The base of every scenario: :class:`EpisodeLayout` (one sampled episode),
:class:`Scenario` (the fields every kind shares, with the nested blocks of
:mod:`.scenario_blocks`), the placement helpers of the sampled kinds and
:func:`track_positions` (where recorded tracks are at given times).

This module imports no other scenario module: the kinds (:mod:`.scenarios_crowdnav`,
:mod:`.replay`, :mod:`.scenarios_reactive`) build on it, :mod:`.scenario_registry`
collects them, :mod:`.scenario_loading` reads files with that registry and
:mod:`.scenarios` re-exports the lot (the import path users rely on).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional

import numpy as np

from .scenario_blocks import ObservationConfig, OrcaConfig, RobotConfig

__all__ = ["EpisodeLayout", "Scenario", "RobotConfig", "OrcaConfig", "ObservationConfig", "track_positions"]


# ----------------------------------------------------------------------------
# Episode layout
# ----------------------------------------------------------------------------


@dataclass
class EpisodeLayout:
    """One sampled episode.

    For ORCA crowds ``human_starts``/``human_goals`` are ``(n, 2)`` and
    ``tracks`` is ``None``. For replay, ``tracks`` is a list of ``n``
    ``(times (k,), xy (k, 2))`` pairs (seconds from the episode start) and the
    starts/goals are the tracks' first/last points (not used by the crowd).
    ``reference`` (replay): the replaced person's own recorded track, a
    ``(times (k,), xy (k, 2))`` pair, for the ``human`` baseline row.
    """

    robot_start: np.ndarray
    robot_goal: np.ndarray
    human_starts: np.ndarray
    human_goals: np.ndarray
    human_radii: np.ndarray
    human_pref_speeds: np.ndarray
    time_limit: float
    tracks: Optional[list[tuple[np.ndarray, np.ndarray]]] = None
    info: dict[str, Any] = field(default_factory=dict)
    reference: Optional[tuple[np.ndarray, np.ndarray]] = None

    @property
    def num_humans(self) -> int:
        return int(self.human_radii.shape[0])


# ----------------------------------------------------------------------------
# Scenario dataclasses
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """Fields shared by every scenario."""

    kind: ClassVar[str] = ""

    name: str = ""
    dt: float = 0.25
    time_limit: float = 25.0
    visible: bool = False
    goal_tolerance: Optional[float] = None  # None: the robot's radius (CrowdNav)
    num_humans: int = 5
    human_radius: float = 0.3
    human_pref_speed: float = 1.0
    robot: RobotConfig = field(default_factory=RobotConfig)
    orca: OrcaConfig = field(default_factory=OrcaConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)

    @property
    def reactive(self) -> bool:
        """True when humans are ORCA agents (False for replay)."""
        return True

    @property
    def tolerance(self) -> float:
        return self.robot.radius if self.goal_tolerance is None else self.goal_tolerance

    def validate(self) -> None:
        if self.dt <= 0:
            raise ValueError(f"scenario {self.name!r}: dt must be > 0, got {self.dt}")
        if self.time_limit <= 0:
            raise ValueError(f"scenario {self.name!r}: time_limit must be > 0")
        if self.num_humans < 0:
            raise ValueError(f"scenario {self.name!r}: num_humans must be >= 0")
        if self.robot.radius <= 0 or self.human_radius <= 0:
            raise ValueError(f"scenario {self.name!r}: radii must be > 0")
        if self.robot.max_speed <= 0:
            raise ValueError(f"scenario {self.name!r}: robot.max_speed must be > 0")
        r = self.robot
        if r.kinematics not in ("holonomic", "unicycle"):
            raise ValueError(f"scenario {self.name!r}: robot.kinematics must be 'holonomic' or 'unicycle', "
                             f"got {r.kinematics!r}")
        if r.max_acceleration is not None and not r.max_acceleration > 0:
            raise ValueError(f"scenario {self.name!r}: robot.max_acceleration must be > 0 or null")
        if r.kinematics == "unicycle" and not (r.max_angular_speed or 0) > 0:
            raise ValueError(f"scenario {self.name!r}: a unicycle robot needs robot.max_angular_speed > 0 (rad/s)")
        if not 0.0 <= self.observation.drop_prob < 1.0:
            raise ValueError(f"scenario {self.name!r}: observation.drop_prob must be in [0, 1)")
        if self.observation.noise_std < 0:
            raise ValueError(f"scenario {self.name!r}: observation.noise_std must be >= 0")
        if self.observation.sensor_range is not None and not self.observation.sensor_range > 0:
            raise ValueError(f"scenario {self.name!r}: observation.sensor_range must be > 0 or null")

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:  # pragma: no cover
        raise NotImplementedError

    # helpers -----------------------------------------------------------------

    def _robot_endpoints(self, start: tuple[float, float], goal: tuple[float, float]):
        s = np.asarray(self.robot.start if self.robot.start is not None else start, float)
        g = np.asarray(self.robot.goal if self.robot.goal is not None else goal, float)
        return s, g

    def _layout(self, rs, rg, starts, goals, speed=None, info=None) -> EpisodeLayout:
        n = len(starts)
        return EpisodeLayout(
            robot_start=rs,
            robot_goal=rg,
            human_starts=np.asarray(starts, float).reshape(n, 2),
            human_goals=np.asarray(goals, float).reshape(n, 2),
            human_radii=np.full(n, self.human_radius, float),
            human_pref_speeds=np.full(n, self.human_pref_speed if speed is None else speed, float),
            time_limit=float(self.time_limit),
            info=dict(info or {}),
        )


def _far_enough(p: np.ndarray, others: list[np.ndarray], dist: float) -> bool:
    return all(float(np.hypot(*(p - q))) >= dist for q in others)


def _place(
    propose,
    n: int,
    min_dist: float,
    robot_points: list[np.ndarray],
    clearance: float,
    max_attempts: int,
    what: str,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Rejection sampling of ``n`` (start, goal) pairs.

    A candidate is kept when its start and goal are each at least ``min_dist``
    (centre distance) from every accepted human's start and goal, and at least
    ``clearance`` from each of ``robot_points`` (the robot's start and goal).
    """
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    for i in range(n):
        for _ in range(max_attempts):
            p, g = propose()
            placed = starts + goals
            if (
                _far_enough(p, placed, min_dist)
                and _far_enough(g, placed, min_dist)
                and _far_enough(p, robot_points, clearance)
                and _far_enough(g, robot_points, clearance)
            ):
                starts.append(p)
                goals.append(g)
                break
        else:
            raise RuntimeError(
                f"{what}: could not place human {i + 1} of {n} after {max_attempts} attempts "
                "(too many humans for the space?)"
            )
    return starts, goals


def track_positions(
    tracks: list[tuple[np.ndarray, np.ndarray]], times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of recorded tracks at ``times``.

    ``tracks``: ``(t (k,), xy (k, 2))`` pairs. Returns ``pos (S, n, 2)`` (0
    where absent) and ``present (S, n)``: a person is present from their first
    to their last recorded time (inclusive, with a tiny tolerance) and linearly
    interpolated in between.
    """
    times = np.asarray(times, float)
    S, n = times.shape[0], len(tracks)
    pos = np.zeros((S, n, 2))
    present = np.zeros((S, n), dtype=bool)
    eps = 1e-9
    for i, (t, xy) in enumerate(tracks):
        inside = (times >= t[0] - eps) & (times <= t[-1] + eps)
        if not inside.any():
            continue
        tt = np.clip(times[inside], t[0], t[-1])
        pos[inside, i, 0] = np.interp(tt, t, xy[:, 0])
        pos[inside, i, 1] = np.interp(tt, t, xy[:, 1])
        present[inside, i] = True
    return pos, present
