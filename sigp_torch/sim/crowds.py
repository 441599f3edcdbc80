"""Reactive crowds for the harness: ORCA (``pyrvo``) humans, goal changes, and
the choice of crowd per scenario.

A crowd has ``positions(k) -> (pos (n, 2) m, present (n,) bool)`` for the
state ``k`` and ``step(k, robot_pos (2,), robot_vel (2,), robot_cmd (2,))``
that moves it from ``k`` to ``k + 1`` (``robot_cmd`` is the velocity the robot
drives with during that step). Optional ``info``: a dict merged into the
episode's info. Replayed crowds live in :mod:`.harness`.
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np

__all__ = ["OrcaCrowd", "GoalChangingCrowd", "make_crowd"]


class OrcaCrowd:
    """ORCA humans heading for their goals at their preferred speed (they stop
    there). ``visible``: the robot is an ORCA agent too, whose position and
    velocity are overwritten with the robot's before every ORCA step."""

    def __init__(self, scn, layout, visible: bool) -> None:
        import pyrvo

        o = scn.orca
        self.dt = scn.dt
        self.goals = layout.human_goals
        self.speeds = layout.human_pref_speeds
        n = layout.num_humans
        self.sim = pyrvo.RVOSimulator(
            scn.dt, o.neighbor_dist, o.max_neighbors, o.time_horizon, o.time_horizon_obst,
            scn.human_radius + o.radius_padding, scn.human_pref_speed,
        )
        self.ids = []
        for i in range(n):
            p = layout.human_starts[i]
            self.ids.append(
                self.sim.add_agent(
                    (float(p[0]), float(p[1])), o.neighbor_dist, o.max_neighbors, o.time_horizon,
                    o.time_horizon_obst, float(layout.human_radii[i]) + o.radius_padding,
                    float(self.speeds[i]), (0.0, 0.0),
                )
            )
        self.robot_id = None
        if visible:
            p = layout.robot_start
            self.robot_id = self.sim.add_agent(
                (float(p[0]), float(p[1])), o.neighbor_dist, o.max_neighbors, o.time_horizon,
                o.time_horizon_obst, scn.robot.radius + o.radius_padding, scn.robot.max_speed, (0.0, 0.0),
            )
        self.pos = np.asarray(layout.human_starts, float).reshape(n, 2).copy()

    def positions(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.pos, np.ones(len(self.ids), bool)

    def step(self, k: int, robot_pos: np.ndarray, robot_vel: np.ndarray, robot_cmd: np.ndarray) -> None:
        sim = self.sim
        for i, aid in enumerate(self.ids):
            d = self.goals[i] - self.pos[i]
            dist = float(np.hypot(d[0], d[1]))
            if dist < 1e-6:
                pref = (0.0, 0.0)
            else:
                s = min(float(self.speeds[i]), dist / self.dt)
                pref = (float(d[0] / dist * s), float(d[1] / dist * s))
            sim.set_agent_pref_velocity(aid, pref)
        if self.robot_id is not None:
            rid = self.robot_id
            sim.set_agent_position(rid, (float(robot_pos[0]), float(robot_pos[1])))
            sim.set_agent_velocity(rid, (float(robot_vel[0]), float(robot_vel[1])))
            sim.set_agent_pref_velocity(rid, (float(robot_cmd[0]), float(robot_cmd[1])))
        sim.do_step()
        self.pos = np.array([sim.get_agent_position(aid).to_tuple() for aid in self.ids], float).reshape(-1, 2)


# A goal proposal: (rng, person i, positions (n, 2), goals (n, 2), radii (n,),
# pref speeds (n,), robot position (2,), robot goal (2,)) -> new goal (2,) or None.
GoalProposal = Callable[..., Optional[np.ndarray]]


class GoalChangingCrowd:
    """Wraps a crowd whose ``goals (n, 2)`` array it may change between steps
    (CrowdNav++'s random goal changes).

    Before the step from state ``k`` (time ``k * dt``): when ``k > 0`` and
    ``k`` is a multiple of ``interval_steps``, each person independently with
    probability ``change_prob`` gets a new goal; then each person closer to
    their goal than their own radius gets a new goal with probability
    ``end_change_prob``. New goals come from ``propose`` (``None``: keep the
    old one). ``info["goal_changes"]`` counts the changes; ``changes`` lists
    ``(k, i, reason)`` with reason ``"random"`` or ``"arrived"``.
    """

    def __init__(self, inner: Any, layout, *, interval_steps: int, change_prob: float,
                 end_change_prob: float, propose: GoalProposal, rng: np.random.Generator) -> None:
        self.inner = inner
        inner.goals = np.asarray(inner.goals, float).copy()  # never write into the layout
        self.radii = np.asarray(layout.human_radii, float)
        self.speeds = np.asarray(layout.human_pref_speeds, float)
        self.robot_goal = np.asarray(layout.robot_goal, float)
        self.interval_steps = max(1, int(interval_steps))
        self.change_prob = float(change_prob)
        self.end_change_prob = float(end_change_prob)
        self.propose = propose
        self.rng = rng
        self.changes: list[tuple[int, int, str]] = []

    @property
    def goals(self) -> np.ndarray:
        return self.inner.goals

    @property
    def info(self) -> dict[str, Any]:
        return {"goal_changes": len(self.changes)}

    def positions(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.positions(k)

    def _change(self, k: int, i: int, reason: str, pos: np.ndarray, robot_pos: np.ndarray) -> None:
        g = self.propose(self.rng, i, pos, self.inner.goals, self.radii, self.speeds, robot_pos, self.robot_goal)
        if g is not None:
            self.inner.goals[i] = np.asarray(g, float)
            self.changes.append((k, i, reason))

    def step(self, k: int, robot_pos: np.ndarray, robot_vel: np.ndarray, robot_cmd: np.ndarray) -> None:
        pos, _ = self.inner.positions(k)
        pos = np.asarray(pos, float)
        rp = np.asarray(robot_pos, float)
        n = pos.shape[0]
        if k > 0 and k % self.interval_steps == 0:
            draws = self.rng.uniform(size=n)
            for i in np.flatnonzero(draws < self.change_prob):
                self._change(k, int(i), "random", pos, rp)
        arrived = np.linalg.norm(self.inner.goals - pos, axis=1) < self.radii
        if arrived.any():
            draws = self.rng.uniform(size=n)
            for i in np.flatnonzero(arrived & (draws < self.end_change_prob)):
                self._change(k, int(i), "arrived", pos, rp)
        self.inner.step(k, robot_pos, robot_vel, robot_cmd)


def make_crowd(scn, layout, visible: bool, rng: np.random.Generator) -> Any:
    """The crowd of a non-replay episode: ``scn.make_crowd(layout, visible,
    rng)`` when the scenario defines it, else ORCA humans."""
    factory = getattr(scn, "make_crowd", None)
    if factory is not None:
        return factory(layout, visible, rng)
    return OrcaCrowd(scn, layout, visible)
