"""Navigation scenarios: typed dataclasses, YAML loading and episode sampling.

A scenario is a frozen dataclass. Its :meth:`Scenario.sample` turns a seeded
``numpy.random.Generator`` into an :class:`EpisodeLayout` (robot start and goal,
humans' starts and goals for ORCA crowds, or recorded tracks for replay).

Scenarios are stored as YAML files in ``configs/scenarios/`` (one file per
scenario, ``kind`` selects the dataclass). :func:`load_scenario` accepts a name
(a file stem there, or a built-in) or a path; unknown keys are errors that name
the key. The built-in defaults in :data:`BUILTIN_SCENARIOS` are the same values
as the shipped YAML files (a test checks this), so an installed package without
the ``configs`` folder still works.

The nested blocks are defined in :mod:`.scenario_blocks` and loading in
:mod:`.scenario_loading` (both re-exported here); the reactive-crowd scenarios
(social force, CrowdNav++) in :mod:`.scenarios_reactive`, registered in
:data:`SCENARIO_KINDS` and :data:`BUILTIN_SCENARIOS` when this module loads.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Optional

import numpy as np

from .scenario_blocks import ObservationConfig, OrcaConfig, RobotConfig

__all__ = [
    "RobotConfig",
    "OrcaConfig",
    "ObservationConfig",
    "Scenario",
    "CircleCrossing",
    "SquareCrossing",
    "Corridor",
    "Replay",
    "EpisodeLayout",
    "SCENARIO_KINDS",
    "BUILTIN_SCENARIOS",
    "scenario_dir",
    "scenario_names",
    "load_scenario",
    "scenario_from_dict",
    "apply_overrides",
]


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


@dataclass(frozen=True)
class CircleCrossing(Scenario):
    """CrowdNav circle crossing: humans start on a circle (random angle plus a
    uniform jitter of +-``jitter`` per coordinate) and walk to the antipode of
    their start; the robot crosses from ``(0, -R)`` to ``(0, R)``."""

    kind: ClassVar[str] = "circle_crossing"

    circle_radius: float = 4.0
    jitter: float = 0.5
    spawn_margin: float = 0.2  # humans >= 2 * radius + margin apart
    start_clearance: float = 1.0  # humans >= this from the robot's start and goal
    max_attempts: int = 10000

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        R = self.circle_radius
        rs, rg = self._robot_endpoints((0.0, -R), (0.0, R))

        def propose():
            a = rng.uniform(0.0, 2.0 * math.pi)
            p = R * np.array([math.cos(a), math.sin(a)]) + rng.uniform(-self.jitter, self.jitter, 2)
            return p, -p

        starts, goals = _place(
            propose,
            self.num_humans,
            2 * self.human_radius + self.spawn_margin,
            [rs, rg],
            self.start_clearance,
            self.max_attempts,
            self.name or self.kind,
        )
        return self._layout(rs, rg, starts, goals)


@dataclass(frozen=True)
class SquareCrossing(Scenario):
    """CrowdNav square crossing: each human starts in one half of a square
    (random side, random point) and walks to a random point in the other half."""

    kind: ClassVar[str] = "square_crossing"

    square_width: float = 10.0
    spawn_margin: float = 0.2
    start_clearance: float = 1.0
    max_attempts: int = 10000

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        w = self.square_width
        rs, rg = self._robot_endpoints((0.0, -4.0), (0.0, 4.0))

        def propose():
            sign = 1.0 if rng.uniform() < 0.5 else -1.0
            p = np.array([sign * rng.uniform(0.0, w / 2), rng.uniform(-w / 2, w / 2)])
            g = np.array([-sign * rng.uniform(0.0, w / 2), rng.uniform(-w / 2, w / 2)])
            return p, g

        starts, goals = _place(
            propose,
            self.num_humans,
            2 * self.human_radius + self.spawn_margin,
            [rs, rg],
            self.start_clearance,
            self.max_attempts,
            self.name or self.kind,
        )
        return self._layout(rs, rg, starts, goals)


@dataclass(frozen=True)
class Corridor(Scenario):
    """Two opposing flows in a corridor along x.

    The robot goes from ``(-length/2, 0)`` to ``(length/2, 0)``. Humans of the
    flow going with the robot (+x) walk in the lane ``y < 0`` (keep right), the
    opposing flow (-x) in ``y > 0`` (``mixed_lanes: true`` spreads both over the
    whole width). People are packed ``2 * radius + spawn_margin`` apart, so with
    a small margin they brush shoulders. Each walks straight along x to
    ``goal_overshoot`` beyond the corridor's far end (their y is kept).
    The corridor has no walls in the simulation.

    ``safe_start`` (default on): a layout in which someone's path (the ORCA
    crowd without the robot) comes within the radius sum of the robot's start
    during the first second is redrawn whole (at most ``max_attempts`` times;
    ``info["spawn_redraws"]`` counts the redraws), so a robot that stays put
    is safe for a second and no layout is unwinnable
    (:mod:`~sigp_torch.sim.unwinnable`). ``false`` gives the old layouts.
    """

    kind: ClassVar[str] = "corridor"

    length: float = 12.0
    width: float = 3.0
    with_flow_share: float = 0.5  # share of humans walking in the robot's direction
    mixed_lanes: bool = False
    goal_overshoot: float = 3.0
    spawn_margin: float = 0.05
    start_clearance: float = 1.0
    max_attempts: int = 10000
    safe_start: bool = True

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        layout = self._sample_once(rng)
        if not self.safe_start:
            return layout
        from .unwinnable import check_layout

        for redraws in range(self.max_attempts):
            if not check_layout(self, layout, visible=False).threatened:
                if redraws:
                    layout.info["spawn_redraws"] = redraws
                return layout
            layout = self._sample_once(rng)
        raise RuntimeError(
            f"{self.name or self.kind}: no layout with a safe start (nobody reaching the robot's start "
            f"in the first second) after {self.max_attempts} attempts"
        )

    def _sample_once(self, rng: np.random.Generator) -> EpisodeLayout:
        L, W, r = self.length, self.width, self.human_radius
        rs, rg = self._robot_endpoints((-L / 2, 0.0), (L / 2, 0.0))
        n_with = int(round(self.with_flow_share * self.num_humans))
        directions = [1.0] * n_with + [-1.0] * (self.num_humans - n_with)
        order = iter(directions)

        def propose_for(d: float):
            if self.mixed_lanes:
                y = rng.uniform(-W / 2 + r, W / 2 - r)
            elif d > 0:
                y = rng.uniform(-W / 2 + r, 0.0)
            else:
                y = rng.uniform(0.0, W / 2 - r)
            x = rng.uniform(-L / 2, L / 2) if d > 0 else rng.uniform(-L / 2, L / 2 + 4.0)
            p = np.array([x, y])
            g = np.array([d * (L / 2 + self.goal_overshoot), y])
            return p, g

        starts: list[np.ndarray] = []
        goals: list[np.ndarray] = []
        min_dist = 2 * r + self.spawn_margin
        for i, d in enumerate(order):
            for _ in range(self.max_attempts):
                p, g = propose_for(d)
                if _far_enough(p, starts, min_dist) and _far_enough(p, [rs, rg], self.start_clearance):
                    starts.append(p)
                    goals.append(g)
                    break
            else:
                raise RuntimeError(
                    f"{self.name or self.kind}: could not place human {i + 1} of "
                    f"{self.num_humans} after {self.max_attempts} attempts"
                )
        # Goals share the far end; people keep their lanes, so goals may be close
        # to each other: ORCA lets them settle there, which is harmless.
        return self._layout(rs, rg, starts, goals)


def _default_replay_dir() -> str:
    env = os.environ.get("SIGP_ETH_UCY_DIR")
    if env:
        return env
    # the recordings vendored in the package (no machine-specific fallback)
    return str(Path(__file__).resolve().parents[1] / "data" / "eth_ucy" / "raw" / "all_data")


@dataclass(frozen=True)
class Replay(Scenario):
    """The robot replaces one pedestrian of a recorded ETH/UCY scene.

    Start = that person's first recorded position, goal = their last. The other
    people follow their recorded tracks (non-reactive, linearly interpolated
    from the recording's frames to the simulation's dt; absent before their
    first and after their last frame). The time limit is
    ``min(time_limit, max(min_time_limit, time_limit_factor * duration))`` with
    ``duration`` the replaced person's recorded duration.

    ``data_dir``: any directory of ``frame ped x y`` files (``None``: the
    vendored copy in ``sigp_torch/data/eth_ucy/raw/all_data``; env
    ``SIGP_ETH_UCY_DIR`` wins).
    ``frame_dt_overrides`` maps a file stem to its true seconds per
    ``frame_step`` frame ids (biwi_eth's file runs 10/6 too fast at 0.4 s).

    ``safe_start`` (default on): a drawn person whose episode has someone
    else's recorded path within the radius sum of the start during the first
    second is replaced by another draw among the remaining eligible people
    (``info["spawn_redraws"]`` counts the redraws), so no episode is
    unwinnable (:mod:`~sigp_torch.sim.unwinnable`); ``false`` gives the old
    episodes. The replaced person's own track is ``layout.reference`` (the
    ``human`` baseline row).
    """

    kind: ClassVar[str] = "replay"

    data_dir: Optional[str] = None
    files: tuple[str, ...] = ("*.txt",)
    frame_step: float = 10.0
    frame_dt: float = 0.4
    frame_dt_overrides: dict[str, float] = field(default_factory=dict)
    file: Optional[str] = None  # restrict to one file (stem or name)
    ped_id: Optional[int] = None  # restrict to one person (with ``file``)
    min_duration: float = 8.0
    min_path_length: float = 4.0
    min_neighbors: int = 1
    start_clearance: float = 1.0  # nobody within this of the start at t=0
    time_limit_factor: float = 2.0
    min_time_limit: float = 10.0
    safe_start: bool = True

    @property
    def reactive(self) -> bool:
        return False

    @property
    def resolved_data_dir(self) -> str:
        return self.data_dir if self.data_dir else _default_replay_dir()

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        from . import replay as _replay

        return _replay.sample_replay_episode(self, rng)


SCENARIO_KINDS: dict[str, type[Scenario]] = {
    cls.kind: cls for cls in (CircleCrossing, SquareCrossing, Corridor, Replay)
}


# ----------------------------------------------------------------------------
# Built-in defaults (the same values as configs/scenarios/*.yaml)
# ----------------------------------------------------------------------------

from .scenario_builtins import BUILTINS as _BUILTINS  # noqa: E402

BUILTIN_SCENARIOS: dict[str, dict[str, Any]] = {k: dict(v) for k, v in _BUILTINS.items()}


# ----------------------------------------------------------------------------
# Loading (in scenario_loading.py) and the reactive-crowd scenarios (in
# scenarios_reactive.py, which adds its kinds and built-ins to the registries
# above when it is imported). Both imports stay at the end of this module.
# ----------------------------------------------------------------------------

from .scenario_loading import (  # noqa: E402
    apply_overrides,
    load_scenario,
    scenario_dir,
    scenario_from_dict,
    scenario_names,
)
from . import scenarios_reactive as _scenarios_reactive  # noqa: E402,F401
