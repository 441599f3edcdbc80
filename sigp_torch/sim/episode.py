"""One closed-loop episode, one step at a time: :class:`EpisodeRunner`.

The runner is *the* simulator of :func:`~sigp_torch.sim.harness.run_episode`
(which drives it with a controller) and of the gymnasium environment
:mod:`~sigp_torch.sim.gym_env` (driven by the agent's actions); see the
harness's module docstring for what one step does. Its parts:

* ``EpisodeRunner(scenario, seed, visible=..., max_steps=...)`` samples the
  layout, builds the crowd and senses state 0 (the seed's streams: layout,
  sensor, crowd; the same episode as ``run_episode(scenario, ..., seed)``);
* :meth:`EpisodeRunner.observation` is what a controller sees at the current
  state ``k`` (resampled at the controller's ``dt``, ``history`` samples);
* :meth:`EpisodeRunner.step` drives the robot with a velocity for ``dt``
  seconds (speed clipped to ``robot.max_speed``, :meth:`EpisodeRunner.limit`;
  a robot with ``max_acceleration`` or ``unicycle`` kinematics achieves what
  its dynamics allow, :meth:`EpisodeRunner._dynamics`) and moves the crowd; ``done`` turns true at a collision, at the goal or
  after ``max_steps`` steps;
* :meth:`EpisodeRunner.result` gives the :class:`EpisodeResult` (metrics,
  status, unwinnable check, the replay human's own walk) of the states so far.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from ..resample import resample_history
from .controllers import EpisodeInfo, Observation
from .crowds import make_crowd
from .metrics import EpisodeMetrics, episode_metrics, path_ratio
from .replay import human_episode, track_positions
from .scenario_base import EpisodeLayout, Scenario

__all__ = ["EpisodeResult", "EpisodeRunner", "PlanSnapshot", "ReplayCrowd", "episode_status"]


@dataclass
class PlanSnapshot:
    step: int
    time: float
    mean: np.ndarray
    var: Optional[np.ndarray]
    dt: float


@dataclass
class EpisodeResult:
    planner: str
    scenario: str
    index: int
    seed: int
    status: str  # "success" | "collision" | "timeout" | "error"
    error: Optional[str]
    dt: float
    robot_pos: np.ndarray  # (S + 1, 2)
    robot_vel: np.ndarray  # (S + 1, 2)
    humans_pos: np.ndarray  # (S + 1, n, 2)
    humans_present: np.ndarray  # (S + 1, n)
    robot_radius: float
    human_radii: np.ndarray
    goal: np.ndarray
    goal_tolerance: float
    time_limit: float
    pref_speed: float
    plan_times: np.ndarray  # (S,) seconds per controller call
    metrics: EpisodeMetrics
    plans: list[PlanSnapshot] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    traceback: Optional[str] = None
    # every planner must collide in the first second (:mod:`.unwinnable`); also metrics.unwinnable
    unwinnable: bool = False
    unwinnable_reason: Optional[str] = None
    # replay: the collision was with a person who appeared within reach (:func:`.unwinnable.check_blindside`)
    blindsided_reason: Optional[str] = None
    # replay: the replaced person's own recorded walk (the ``human`` row) at the states
    human: Optional[EpisodeMetrics] = None
    human_pos: Optional[np.ndarray] = None

    @property
    def steps(self) -> int:
        return int(self.robot_pos.shape[0] - 1)

    def summary(self) -> dict[str, Any]:
        out = {
            "index": self.index,
            "seed": self.seed,
            "status": self.status,
            **self.metrics.to_dict(),
            "unwinnable_reason": self.unwinnable_reason,
            "blindsided_reason": self.blindsided_reason,
            "error_message": self.error,
        }
        if self.info:
            out["info"] = self.info
        return out


class ReplayCrowd:
    """Recorded people following their tracks (non-reactive)."""

    def __init__(self, scn: Scenario, layout: EpisodeLayout, max_steps: int) -> None:
        times = np.arange(max_steps + 1) * scn.dt
        self.all_pos, self.all_present = track_positions(layout.tracks or [], times)

    def positions(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.all_pos[k], self.all_present[k]

    def step(self, k, robot_pos, robot_vel, robot_cmd) -> None:
        pass


def episode_status(metrics: EpisodeMetrics) -> str:
    """``"error"``, ``"collision"``, ``"success"`` or ``"timeout"``."""
    if metrics.error:
        return "error"
    if metrics.collision:
        return "collision"
    if metrics.success:
        return "success"
    return "timeout"


class EpisodeRunner:
    """The episode of ``scenario`` seeded with ``seed``, at state ``k`` (see
    the module docstring). ``visible`` overrides the scenario's setting;
    ``max_steps`` caps the number of steps (the time limit still applies).

    Logs (states ``0 .. max_steps``; rows past ``k`` are not written yet):
    ``robot_pos``, ``robot_vel`` (the velocity driven into each state),
    ``humans_pos``/``present`` (ground truth) and ``meas``/``meas_ok`` (the
    sensor's measurements and their mask).
    """

    def __init__(self, scenario: Scenario, seed: int, *, visible: Optional[bool] = None,
                 max_steps: Optional[int] = None) -> None:
        scn = self.scenario = scenario
        self.seed = int(seed)
        self.visible = scn.visible if visible is None else bool(visible)
        ss = np.random.SeedSequence(int(seed))
        # spawn(3)[:2] equals spawn(2): adding the crowd's stream left episodes unchanged
        layout_rng, self._sensor_rng, crowd_rng = (np.random.default_rng(s) for s in ss.spawn(3))
        layout = self.layout = scn.sample(layout_rng)
        self.dt = dt = scn.dt
        limit_steps = int(math.ceil(layout.time_limit / dt - 1e-9))
        self.max_steps = S = limit_steps if max_steps is None else min(limit_steps, int(max_steps))
        n = self.num_humans = layout.num_humans
        if layout.tracks is not None:
            self.crowd: Any = ReplayCrowd(scn, layout, S)
        else:
            self.crowd = make_crowd(scn, layout, self.visible, crowd_rng)
        self.robot_pos = np.zeros((S + 1, 2))
        self.robot_vel = np.zeros((S + 1, 2))
        self.humans_pos = np.zeros((S + 1, n, 2))
        self.present = np.zeros((S + 1, n), bool)
        self.meas = np.zeros((S + 1, n, 2))
        self.meas_ok = np.zeros((S + 1, n), bool)
        self.robot_pos[0] = layout.robot_start
        # a unicycle's heading (rad) per state; holonomic robots keep the direction of travel here too
        self.robot_heading = np.zeros(S + 1)
        to_goal = layout.robot_goal - layout.robot_start
        h0 = scn.robot.heading if scn.robot.heading is not None else math.atan2(to_goal[1], to_goal[0])
        self.robot_heading[0] = h0
        self._log_humans(0)
        self.info = EpisodeInfo(
            scenario=scn.name,
            seed=self.seed,
            sim_dt=dt,
            time_limit=layout.time_limit,
            robot_start=layout.robot_start.copy(),
            robot_goal=layout.robot_goal.copy(),
            robot_radius=scn.robot.radius,
            max_speed=scn.robot.max_speed,
            pref_speed=scn.robot.preferred_speed,
            human_radius=scn.human_radius,
            goal_tolerance=scn.tolerance,
        )
        self.k = 0
        self.terminal = self._terminal(0)  # a collision or the goal at state k

    @property
    def done(self) -> bool:
        """No more steps: a collision or the goal at state ``k``, or ``k == max_steps``."""
        return self.terminal or self.k >= self.max_steps

    @property
    def time(self) -> float:
        return self.k * self.dt

    def _log_humans(self, k: int) -> None:
        obs_cfg = self.scenario.observation
        n = self.num_humans
        rng = self._sensor_rng
        hp, pr = self.crowd.positions(k)
        self.humans_pos[k] = hp
        self.present[k] = pr
        noise = rng.normal(0.0, obs_cfg.noise_std, size=(n, 2)) if obs_cfg.noise_std > 0 else 0.0
        drop = rng.uniform(size=n) < obs_cfg.drop_prob if obs_cfg.drop_prob > 0 else np.zeros(n, bool)
        self.meas[k] = np.where(pr[:, None], hp + noise, 0.0)
        self.meas_ok[k] = pr & ~drop
        if obs_cfg.sensor_range is not None:  # out of range: masked (robot_pos[k] is set first)
            self.meas_ok[k] &= np.linalg.norm(hp - self.robot_pos[k], axis=1) <= obs_cfg.sensor_range

    def _terminal(self, k: int) -> bool:
        pr = self.present[k]
        rp = self.robot_pos[k]
        if pr.any():
            d = np.linalg.norm(self.humans_pos[k, pr] - rp, axis=1)
            if np.any(d < self.scenario.robot.radius + self.layout.human_radii[pr]):
                return True
        return bool(np.hypot(*(rp - self.layout.robot_goal)) < self.scenario.tolerance)

    def observation(self, dt: Optional[float] = None, history: int = 1) -> Observation:
        """What a controller sees at state ``k``: ``history`` samples ``dt``
        apart (``None``: the simulator's dt) of the robot's exact positions and
        of the sensor's measurements; people without a measurement in the
        window are left out."""
        k, sim_dt, lay = self.k, self.dt, self.layout
        c_dt = dt or sim_dt
        m = max(1, int(history or 1))
        rh, _ = resample_history(self.robot_pos[: k + 1, None, :], None, sim_dt, k, c_dt, m, pad_first=True)
        ph, pm = resample_history(self.meas[: k + 1], self.meas_ok[: k + 1], sim_dt, k, c_dt, m)
        sel = self.present[k] & pm.any(axis=1)
        return Observation(
            time=k * sim_dt,
            dt=c_dt,
            robot_history=rh[0],
            robot_velocity=self.robot_vel[k].copy(),
            robot_goal=lay.robot_goal.copy(),
            peds_history=ph[sel],
            peds_mask=pm[sel],
            peds_ids=np.flatnonzero(sel),
            peds_radius=lay.human_radii[sel],
        )

    def limit(self, velocity: np.ndarray) -> np.ndarray:
        """``velocity`` scaled down to the robot's maximum speed (direction kept)."""
        v = velocity
        speed = float(np.hypot(v[0], v[1]))
        if speed > self.scenario.robot.max_speed:
            v = v * (self.scenario.robot.max_speed / speed)
        return v

    def _dynamics(self, v: np.ndarray) -> tuple[np.ndarray, float]:
        """The velocity the robot achieves over the step when commanded ``v`` (speed-limited),
        and its heading after it: the acceleration bound (``robot.max_acceleration``), then for
        a unicycle the tracking of ``sigp_torch.robots.unicycle_command`` (turn at most
        ``max_angular_speed``, drive along the heading), integrated exactly on the arc."""
        r = self.scenario.robot
        k, dt = self.k, self.dt
        cur = self.robot_vel[k]
        if r.max_acceleration is not None:
            change = v - cur
            size = float(np.hypot(change[0], change[1]))
            cap = r.max_acceleration * dt
            if size > cap:
                v = cur + change * (cap / size)
        head = float(self.robot_heading[k])
        if r.kinematics != "unicycle":
            speed = float(np.hypot(v[0], v[1]))
            return v, (math.atan2(v[1], v[0]) if speed > 1e-9 else head)
        import torch

        from ..robots import unicycle_command

        lin, ang = unicycle_command(torch.tensor(v, dtype=torch.float64), torch.tensor(head, dtype=torch.float64),
                                    float(r.max_speed), float(r.max_angular_speed), dt)
        return self._arc(head, float(lin), float(ang))

    def _arc(self, head: float, lin: float, ang: float) -> tuple[np.ndarray, float]:
        """Mean velocity over the step and the heading after it, driving ``lin`` m/s
        while turning ``ang`` rad/s from ``head`` (exact on the arc)."""
        dt = self.dt
        new = head + ang * dt
        if abs(ang) > 1e-9:
            disp = (lin / ang) * np.array([math.sin(new) - math.sin(head), math.cos(head) - math.cos(new)])
        else:
            disp = lin * dt * np.array([math.cos(head), math.sin(head)])
        return disp / dt, new

    def step_unicycle(self, linear: float, angular: float) -> bool:
        """Drive a unicycle robot directly with ``(v, omega)`` (m/s, rad/s) for one step:
        ``v`` clipped to ``[0, max_speed]`` and its change to ``max_acceleration * dt``,
        ``omega`` to ``+-max_angular_speed``; returns :attr:`done`."""
        r = self.scenario.robot
        if r.kinematics != "unicycle":
            raise ValueError("step_unicycle: the scenario's robot is not a unicycle (robot.kinematics)")
        if self.done:
            raise RuntimeError("EpisodeRunner.step_unicycle: the episode is over (done)")
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError(f"(v, omega) must be finite, got ({linear!r}, {angular!r})")
        k = self.k
        head = float(self.robot_heading[k])
        lin = min(max(float(linear), 0.0), float(r.max_speed))
        if r.max_acceleration is not None:
            cur = float(np.hypot(*self.robot_vel[k]))
            cap = r.max_acceleration * self.dt
            lin = min(max(lin, cur - cap), cur + cap)
        w = float(r.max_angular_speed)
        v, heading = self._arc(head, lin, min(max(float(angular), -w), w))
        return self._advance(v, heading)

    def step(self, command: Any) -> bool:
        """Drive with the velocity ``command`` (2,) m/s (speed-limited by
        :meth:`limit`) from state ``k`` to ``k + 1``; returns :attr:`done`."""
        if self.done:
            raise RuntimeError("EpisodeRunner.step: the episode is over (done)")
        try:
            v = np.asarray(command, float)
        except (TypeError, ValueError):
            raise ValueError(f"command must be a finite velocity of shape (2,), got {command!r}") from None
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            raise ValueError(f"command must be a finite velocity of shape (2,), got {v!r}")
        v, heading = self._dynamics(self.limit(v))
        return self._advance(v, heading)

    def _advance(self, v: np.ndarray, heading: float) -> bool:
        """Move the robot with the achieved velocity ``v`` (and ``heading``), then the crowd."""
        k, dt = self.k, self.dt
        self.crowd.step(k, self.robot_pos[k], self.robot_vel[k], v)
        self.robot_pos[k + 1] = self.robot_pos[k] + v * dt
        self.robot_vel[k + 1] = v
        self.robot_heading[k + 1] = heading
        self._log_humans(k + 1)
        self.k = k + 1
        self.terminal = self._terminal(k + 1)
        return self.done

    def result(self, planner: str = "", *, index: int = 0, error: Optional[str] = None,
               traceback: Optional[str] = None, plan_times: Optional[np.ndarray] = None,
               plans: Optional[list[PlanSnapshot]] = None) -> EpisodeResult:
        """The episode's result over states ``0 .. k``. ``error``: the
        controller failed at state ``k`` (status ``"error"``; ``plan_times``
        then has one more entry, that call's). ``plan_times`` (at least ``k``
        or ``k + 1`` entries) default to NaN (not measured)."""
        scn, lay, dt = self.scenario, self.layout, self.dt
        last = self.k
        n_pt = last if error is None else last + 1
        pt = np.full(n_pt, math.nan) if plan_times is None else np.asarray(plan_times, float)[:n_pt]
        sl = slice(0, last + 1)
        rr, tol = scn.robot.radius, scn.tolerance
        metrics = episode_metrics(
            self.robot_pos[sl], self.humans_pos[sl], dt, lay.robot_goal,
            robot_radius=rr, human_radii=lay.human_radii, pref_speed=scn.robot.preferred_speed,
            goal_tolerance=tol, time_limit=lay.time_limit, present=self.present[sl],
            plan_times=pt, error=error is not None,
        )
        from .unwinnable import check_blindside, check_layout  # noqa: PLC0415 (lazy: python -m ...unwinnable)

        reach = check_layout(scn, lay, visible=self.visible)
        metrics.unwinnable = reach.unwinnable
        blind = check_blindside(scn, lay, self.robot_pos[sl], metrics.end_step,
                                metrics.collision and not reach.unwinnable)
        metrics.blindsided = blind.unwinnable
        human = human_pos = None
        if lay.reference is not None:
            human, human_pos, ref_length = human_episode(scn, lay)
            human.unwinnable = reach.unwinnable
            metrics.path_ratio = path_ratio(metrics, ref_length)
        return EpisodeResult(
            planner=planner,
            scenario=scn.name,
            index=index,
            seed=self.seed,
            status=episode_status(metrics),
            error=error,
            dt=dt,
            robot_pos=self.robot_pos[sl].copy(),
            robot_vel=self.robot_vel[sl].copy(),
            humans_pos=self.humans_pos[sl].copy(),
            humans_present=self.present[sl].copy(),
            robot_radius=rr,
            human_radii=lay.human_radii.copy(),
            goal=lay.robot_goal.copy(),
            goal_tolerance=tol,
            time_limit=lay.time_limit,
            pref_speed=scn.robot.preferred_speed,
            plan_times=pt.copy(),
            metrics=metrics,
            plans=list(plans or []),
            info={**lay.info, **getattr(self.crowd, "info", {}), "visible": self.visible and lay.tracks is None},
            traceback=traceback,
            unwinnable=reach.unwinnable,
            unwinnable_reason=reach.reason,
            blindsided_reason=blind.reason,
            human=human,
            human_pos=human_pos,
        )
