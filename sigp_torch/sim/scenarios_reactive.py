"""Scenarios with their own reactive crowd: social force crossing and corridor
flows, and CrowdNav++'s dense goal-changing crowd.

Each class here defines ``make_crowd(layout, visible, rng)``, which the
harness calls instead of building its plain ORCA crowd (see
:func:`~sigp_torch.sim.crowds.make_crowd`). :mod:`.scenario_registry` adds
:data:`KINDS` to ``SCENARIO_KINDS`` and :data:`BUILTINS` to
``BUILTIN_SCENARIOS`` (the same values as the YAML files in
``configs/scenarios/``; a test checks that).

Units: metres, seconds, m/s. Shapes: ``(n, 2)`` for ``n`` humans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional

import numpy as np

from .crowds import GoalChangingCrowd, OrcaCrowd
from .scenario_base import EpisodeLayout, Scenario, _far_enough
from .scenarios_crowdnav import Corridor
from .social_force import SocialForceConfig, SocialForceCrowd

__all__ = ["SocialForceCrossing", "SocialForceCorridor", "CrowdNavPP", "KINDS", "BUILTINS"]


def _range(scn: Scenario, key: str, lo_hi: tuple[float, float], *, positive: bool = True) -> None:
    lo, hi = lo_hi
    if not (lo <= hi and (lo > 0 if positive else lo >= 0)):
        need = "0 < low <= high" if positive else "0 <= low <= high"
        raise ValueError(f"scenario {scn.name!r}: '{key}' must be [low, high] with {need}, got {list(lo_hi)}")


def _positive(scn: Scenario, key: str, allow_zero: bool = False) -> None:
    v = getattr(scn, key)
    if not (v >= 0 if allow_zero else v > 0):
        raise ValueError(f"scenario {scn.name!r}: '{key}' must be {'>= 0' if allow_zero else '> 0'}, got {v}")


def _probability(scn: Scenario, key: str) -> None:
    v = getattr(scn, key)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"scenario {scn.name!r}: '{key}' must be in [0, 1], got {v}")


# ----------------------------------------------------------------------------
# Social force scenarios
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class SocialForceCrossing(Scenario):
    """The robot crosses two flows of social force walkers, plus head-on walkers.

    The robot goes north from ``(0, -L/2)`` to ``(0, L/2)``
    (``L = crossing_length``). Of the ``num_humans`` people, ``num_head_on``
    walk south towards the robot (start ``|x| <= head_on_lateral``, ``y`` in
    ``head_on_start``; goal ``(x, -head_on_goal)``); the others form two flows
    perpendicular to the robot's path, eastbound (the extra one when odd) and
    westbound, mixed over the band ``|y| <= band_half_width``: each starts
    ``flow_start`` metres upstream of the robot's line ``x = 0`` and walks to
    ``x = +-flow_goal`` keeping its ``y``. Preferred speeds are
    ``human_pref_speed +- pref_speed_spread`` (uniform). Starts are
    ``2 * human_radius + spawn_margin`` apart and ``start_clearance`` from the
    robot's start and goal. ``visible`` (default true): people are repelled
    by the robot.
    """

    kind: ClassVar[str] = "social_force_crossing"

    visible: bool = True
    crossing_length: float = 10.0
    num_head_on: int = 3
    band_half_width: float = 2.5
    flow_start: tuple[float, float] = (0.5, 8.0)
    flow_goal: float = 10.0
    head_on_lateral: float = 1.0
    head_on_start: tuple[float, float] = (1.0, 8.0)
    head_on_goal: float = 10.0
    pref_speed_spread: float = 0.2
    spawn_margin: float = 0.2
    start_clearance: float = 1.0
    max_attempts: int = 10000
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)

    def validate(self) -> None:
        super().validate()
        for key in ("crossing_length", "band_half_width", "flow_goal", "head_on_goal"):
            _positive(self, key)
        for key in ("head_on_lateral", "pref_speed_spread", "spawn_margin", "start_clearance"):
            _positive(self, key, allow_zero=True)
        _range(self, "flow_start", self.flow_start, positive=False)
        _range(self, "head_on_start", self.head_on_start, positive=False)
        if not 0 <= self.num_head_on <= self.num_humans:
            raise ValueError(f"scenario {self.name!r}: 'num_head_on' must be in [0, num_humans], "
                             f"got {self.num_head_on}")
        if not self.pref_speed_spread < self.human_pref_speed:
            raise ValueError(f"scenario {self.name!r}: 'pref_speed_spread' must be < human_pref_speed")
        self.social_force.validate(f"scenario {self.name!r}")

    def roles(self) -> list[str]:
        """``"east"``, ``"west"`` or ``"head_on"`` per person (in layout order)."""
        n_cross = self.num_humans - self.num_head_on
        n_east = (n_cross + 1) // 2
        return ["east"] * n_east + ["west"] * (n_cross - n_east) + ["head_on"] * self.num_head_on

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        L = self.crossing_length
        rs, rg = self._robot_endpoints((0.0, -L / 2), (0.0, L / 2))
        roles = self.roles()

        def propose(role: str) -> tuple[np.ndarray, np.ndarray]:
            if role == "head_on":
                x = rng.uniform(-self.head_on_lateral, self.head_on_lateral)
                y = rng.uniform(*self.head_on_start)
                return np.array([x, y]), np.array([x, -self.head_on_goal])
            s = 1.0 if role == "east" else -1.0
            y = rng.uniform(-self.band_half_width, self.band_half_width)
            return np.array([-s * rng.uniform(*self.flow_start), y]), np.array([s * self.flow_goal, y])

        starts: list[np.ndarray] = []
        goals: list[np.ndarray] = []
        min_dist = 2 * self.human_radius + self.spawn_margin
        for i, role in enumerate(roles):
            for _ in range(self.max_attempts):
                p, g = propose(role)
                if _far_enough(p, starts, min_dist) and _far_enough(p, [rs, rg], self.start_clearance):
                    starts.append(p)
                    goals.append(g)
                    break
            else:
                raise RuntimeError(f"{self.name or self.kind}: could not place human {i + 1} of "
                                   f"{self.num_humans} after {self.max_attempts} attempts")
        n = len(roles)
        speeds = self.human_pref_speed + rng.uniform(-self.pref_speed_spread, self.pref_speed_spread, n)
        return self._layout(rs, rg, starts, goals, speed=speeds, info={"roles": roles})

    def make_crowd(self, layout: EpisodeLayout, visible: bool, rng: np.random.Generator) -> SocialForceCrowd:
        return SocialForceCrowd(self.social_force, layout, self.dt, visible, self.robot.radius)


@dataclass(frozen=True)
class SocialForceCorridor(Corridor):
    """:class:`~sigp_torch.sim.scenarios.Corridor`'s layouts (two opposing
    flows) with social force walkers instead of ORCA agents.

    ``walls`` (default true): people are repelled by the corridor's side walls
    ``y = +-width / 2`` (they reach ``goal_overshoot + 5`` m past both ends).
    The walls act on people only: the harness does not collide the robot with
    them. ``visible`` (default true): people are repelled by the robot.
    """

    kind: ClassVar[str] = "social_force_corridor"

    visible: bool = True
    walls: bool = True
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)

    def validate(self) -> None:
        super().validate()
        self.social_force.validate(f"scenario {self.name!r}")

    def wall_segments(self) -> Optional[np.ndarray]:
        """``(2, 2, 2)`` wall segments (start, end), or ``None`` without walls."""
        if not self.walls:
            return None
        x = self.length / 2 + self.goal_overshoot + 5.0
        y = self.width / 2
        return np.array([[[-x, -y], [x, -y]], [[-x, y], [x, y]]], float)

    def make_crowd(self, layout: EpisodeLayout, visible: bool, rng: np.random.Generator) -> SocialForceCrowd:
        return SocialForceCrowd(self.social_force, layout, self.dt, visible, self.robot.radius,
                                walls=self.wall_segments())


# ----------------------------------------------------------------------------
# CrowdNav++
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class CrowdNavPP(Scenario):
    """CrowdNav++'s dense crowd (Liu et al., ICRA 2023, ``CrowdNav_Prediction_AttnGraph``).

    * The robot's start and goal are uniform in the square
      ``[-arena_size, arena_size]^2``, redrawn until they are at least
      ``robot_min_travel`` apart (``robot.start`` / ``robot.goal`` override).
    * Each human draws a radius uniform in ``human_radius_range`` and a
      preferred speed ``v`` uniform in ``human_pref_speed_range``, starts on
      the circle of radius ``circle_radius`` (random angle, plus a uniform
      ``+-v/2`` jitter per coordinate) and heads for the antipode of its start.
      A start is redrawn when it is closer than the radius sum plus
      ``discomfort_dist`` to the robot's start or goal or to another human's
      start or goal.
    * Goal changes: every ``goal_change_interval`` seconds each human with
      probability ``goal_change_prob`` picks a new goal, and one that has
      reached its goal (closer than its radius) picks a new one with
      probability ``end_goal_change_prob``; a new goal is a random circle
      point with the same jitter, at least the radius sum plus
      ``discomfort_dist`` from everybody's position and goal.
    * ``human_policy``: ``orca`` (CrowdNav++'s default) or ``social_force``.

    ``human_radius`` is only the nominal radius the controllers are told
    (``EpisodeInfo.human_radius``, the planners' ``ped_radius``); collisions
    use each person's own radius. Differences from CrowdNav++: a human who
    reaches its goal keeps walking from where it is (CrowdNav++'s holonomic
    variant respawns it on the circle); one joint ORCA simulation moves the
    crowd; the preferred speed is each human's own ``v`` (CrowdNav++'s ORCA
    humans aim at 1 m/s capped at ``v``); the sensor range
    (``observation.sensor_range``) is a centre distance (CrowdNav++ subtracts
    both radii).
    """

    kind: ClassVar[str] = "crowdnav_pp"

    arena_size: float = 6.0
    robot_min_travel: float = 8.0
    circle_radius: float = 6.0 * math.sqrt(2.0)
    human_radius_range: tuple[float, float] = (0.3, 0.5)
    human_pref_speed_range: tuple[float, float] = (0.5, 1.5)
    discomfort_dist: float = 0.25
    goal_change_interval: float = 5.0
    goal_change_prob: float = 0.5
    end_goal_change_prob: float = 1.0
    human_policy: str = "orca"
    max_attempts: int = 1000
    max_restarts: int = 100
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)

    def validate(self) -> None:
        super().validate()
        for key in ("arena_size", "circle_radius", "goal_change_interval"):
            _positive(self, key)
        for key in ("robot_min_travel", "discomfort_dist", "max_restarts"):
            _positive(self, key, allow_zero=True)
        _positive(self, "max_attempts")
        if self.robot_min_travel >= 2 * math.sqrt(2) * self.arena_size:
            raise ValueError(f"scenario {self.name!r}: 'robot_min_travel' must be < the arena's diagonal "
                             f"{2 * math.sqrt(2) * self.arena_size:.3f}")
        _range(self, "human_radius_range", self.human_radius_range)
        _range(self, "human_pref_speed_range", self.human_pref_speed_range)
        _probability(self, "goal_change_prob")
        _probability(self, "end_goal_change_prob")
        if self.goal_change_interval < self.dt - 1e-9:
            raise ValueError(f"scenario {self.name!r}: 'goal_change_interval' must be >= dt")
        if self.human_policy not in ("orca", "social_force"):
            raise ValueError(f"scenario {self.name!r}: 'human_policy' must be 'orca' or 'social_force', "
                             f"got {self.human_policy!r}")
        self.social_force.validate(f"scenario {self.name!r}")

    def _circle_point(self, rng: np.random.Generator, speed: float) -> np.ndarray:
        a = rng.uniform(0.0, 2.0 * math.pi)
        jitter = (rng.uniform(size=2) - 0.5) * speed
        return self.circle_radius * np.array([math.cos(a), math.sin(a)]) + jitter

    def _robot(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        a = self.arena_size
        fixed = self.robot.start is not None and self.robot.goal is not None
        for _ in range(self.max_attempts):
            s = rng.uniform(-a, a, 2) if self.robot.start is None else np.asarray(self.robot.start, float)
            g = rng.uniform(-a, a, 2) if self.robot.goal is None else np.asarray(self.robot.goal, float)
            if fixed or float(np.hypot(*(s - g))) >= self.robot_min_travel:
                return s, g
        raise RuntimeError(f"{self.name or self.kind}: no robot start/goal {self.robot_min_travel} m apart "
                           f"after {self.max_attempts} attempts")

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        """Robot first, then the humans; when a human cannot be placed in
        ``max_attempts`` draws (the circle is jammed, a few % of layouts), all
        humans are drawn again (attributes too), up to ``max_restarts`` times;
        ``info["spawn_restarts"]`` counts them."""
        rs, rg = self._robot(rng)
        for restart in range(self.max_restarts + 1):
            layout = self._humans(rng, rs, rg)
            if layout is not None:
                if restart:
                    layout.info["spawn_restarts"] = restart
                return layout
        raise RuntimeError(f"{self.name or self.kind}: could not place {self.num_humans} humans "
                           f"({self.max_restarts} restarts of {self.max_attempts} attempts per human)")

    def _humans(self, rng: np.random.Generator, rs: np.ndarray, rg: np.ndarray) -> Optional[EpisodeLayout]:
        n = self.num_humans
        radii = rng.uniform(*self.human_radius_range, n)
        speeds = rng.uniform(*self.human_pref_speed_range, n)
        rr, disc = self.robot.radius, self.discomfort_dist
        starts = np.zeros((n, 2))
        for i in range(n):
            for _ in range(self.max_attempts):
                p = self._circle_point(rng, speeds[i])
                others = np.vstack([starts[:i], -starts[:i]])
                need = np.concatenate([radii[:i], radii[:i]]) + radii[i] + disc
                if (np.all(np.linalg.norm(others - p, axis=1) >= need)
                        and min(np.hypot(*(p - rs)), np.hypot(*(p - rg))) >= radii[i] + rr + disc):
                    starts[i] = p
                    break
            else:
                return None
        return EpisodeLayout(
            robot_start=rs, robot_goal=rg, human_starts=starts, human_goals=-starts,
            human_radii=radii, human_pref_speeds=speeds, time_limit=float(self.time_limit),
        )

    def propose_goal(self, rng: np.random.Generator, i: int, pos: np.ndarray, goals: np.ndarray,
                     radii: np.ndarray, speeds: np.ndarray, robot_pos: np.ndarray,
                     robot_goal: np.ndarray) -> Optional[np.ndarray]:
        """A new goal for human ``i`` (``None`` when none is found in
        ``max_attempts`` draws; the old goal is then kept)."""
        others = np.flatnonzero(np.arange(pos.shape[0]) != i)
        pts = np.vstack([pos[others], goals[others], robot_pos[None], robot_goal[None]])
        need = np.concatenate([radii[others], radii[others], [self.robot.radius] * 2]) + radii[i]
        need = need + self.discomfort_dist
        for _ in range(self.max_attempts):
            g = self._circle_point(rng, speeds[i])
            if np.all(np.linalg.norm(pts - g, axis=1) >= need):
                return g
        return None

    def make_crowd(self, layout: EpisodeLayout, visible: bool, rng: np.random.Generator) -> GoalChangingCrowd:
        if self.human_policy == "social_force":
            inner: Any = SocialForceCrowd(self.social_force, layout, self.dt, visible, self.robot.radius)
        else:
            inner = OrcaCrowd(self, layout, visible)
        return GoalChangingCrowd(
            inner, layout, interval_steps=int(round(self.goal_change_interval / self.dt)),
            change_prob=self.goal_change_prob, end_change_prob=self.end_goal_change_prob,
            propose=self.propose_goal, rng=rng,
        )


# ----------------------------------------------------------------------------
# Registration (the same values as configs/scenarios/*.yaml)
# ----------------------------------------------------------------------------

KINDS: dict[str, type[Scenario]] = {c.kind: c for c in (SocialForceCrossing, SocialForceCorridor, CrowdNavPP)}

BUILTINS: dict[str, dict[str, Any]] = {
    "social_force_crossing": {
        "kind": "social_force_crossing",
        "dt": 0.25,
        "time_limit": 30.0,
        "visible": True,
        "num_humans": 13,
        "num_head_on": 3,
        "human_radius": 0.3,
        "human_pref_speed": 1.2,
        "pref_speed_spread": 0.2,
        "crossing_length": 10.0,
        "band_half_width": 2.5,
        "flow_start": [0.5, 8.0],
        "flow_goal": 10.0,
        "head_on_lateral": 1.0,
        "head_on_start": [1.0, 8.0],
        "head_on_goal": 10.0,
        "spawn_margin": 0.2,
        "start_clearance": 1.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
        "social_force": {"tau": 0.5, "ped_strength": 5.0, "ped_range": 0.5, "robot_strength": 5.0,
                         "robot_range": 0.5, "anisotropy": 0.35, "max_speed_factor": 1.3},
    },
    "social_force_corridor": {
        "kind": "social_force_corridor",
        "dt": 0.25,
        "time_limit": 30.0,
        "visible": True,
        "num_humans": 14,
        "human_radius": 0.3,
        "human_pref_speed": 1.3,
        "length": 12.0,
        "width": 3.0,
        "with_flow_share": 0.5,
        "mixed_lanes": False,
        "goal_overshoot": 3.0,
        "spawn_margin": 0.05,
        "start_clearance": 1.0,
        "walls": True,
        "robot": {"radius": 0.3, "max_speed": 1.0},
        "social_force": {"tau": 0.5, "ped_strength": 5.0, "ped_range": 0.5, "robot_strength": 5.0,
                         "robot_range": 0.5, "wall_strength": 5.0, "wall_range": 0.2,
                         "anisotropy": 0.35, "max_speed_factor": 1.3},
    },
    "crowdnav_pp": {
        "kind": "crowdnav_pp",
        "dt": 0.25,
        "time_limit": 50.0,
        "visible": False,
        "num_humans": 20,
        "human_radius": 0.4,
        "human_radius_range": [0.3, 0.5],
        "human_pref_speed_range": [0.5, 1.5],
        "arena_size": 6.0,
        "robot_min_travel": 8.0,
        "circle_radius": 6.0 * math.sqrt(2.0),
        "discomfort_dist": 0.25,
        "goal_change_interval": 5.0,
        "goal_change_prob": 0.5,
        "end_goal_change_prob": 1.0,
        "human_policy": "orca",
        "robot": {"radius": 0.3, "max_speed": 1.0},
        "orca": {"neighbor_dist": 10.0, "time_horizon": 5.0, "radius_padding": 0.16},
        "observation": {"sensor_range": 5.0},
    },
}
