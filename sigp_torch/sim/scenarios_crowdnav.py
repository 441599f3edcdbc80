"""The CrowdNav scenario kinds, whose humans are plain ORCA agents: circle
crossing, square crossing and the two-flow corridor (built on
:mod:`.scenario_base`, registered in :mod:`.scenario_registry`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .scenario_base import EpisodeLayout, Scenario, _far_enough, _place

__all__ = ["CircleCrossing", "SquareCrossing", "Corridor"]


def _crossers_layout(sc: "CircleCrossing | SquareCrossing", propose, rs, rg) -> EpisodeLayout:
    """Place ``sc.num_humans`` crossers drawn by ``propose`` clear of each other and of the robot's
    start and goal, and lay the episode out (circle and square crossing share it)."""
    starts, goals = _place(propose, sc.num_humans, 2 * sc.human_radius + sc.spawn_margin, [rs, rg],
                           sc.start_clearance, sc.max_attempts, sc.name or sc.kind)
    return sc._layout(rs, rg, starts, goals)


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

        return _crossers_layout(self, propose, rs, rg)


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

        return _crossers_layout(self, propose, rs, rg)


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
