"""Gymnasium environments over the simulator (issue 13).

A thin layer over :class:`~sigp_torch.sim.episode.EpisodeRunner`, the same
step-wise simulator that :func:`~sigp_torch.sim.harness.run_episode` (``sigp
simulate``) drives: one id per scenario (:func:`~sigp_torch.sim.scenario_names`),
``sigp/<CamelCase name>-v0`` (:func:`env_id`: ``circle_crossing`` ->
``sigp/CircleCrossing-v0``, ``social_force_crossing`` ->
``sigp/SocialForceCrossing-v0``, ``replay`` -> ``sigp/Replay-v0``).

Registration: gymnasium 1.x loads no plugins from entry points (its
``registration.py`` has no entry-point loading), so importing this module
registers the ids (:func:`register_envs`, idempotent)::

    import gymnasium as gym
    import sigp_torch.sim.gym_env  # noqa: F401  (registers sigp/...)
    env = gym.make("sigp/CircleCrossing-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=sigp_torch.sim.episode_seed(0, 0))

or, without the import, ``gym.make("sigp_torch.sim.gym_env:sigp/CircleCrossing-v0")``.

Keyword arguments (``gym.make(id, ...)``): ``overrides`` (dotted scenario keys,
as ``sigp simulate --set``), ``visible``, ``max_steps`` (cap on the steps; the
scenario's time limit still applies), ``max_people``, ``render_mode``
(``"rgb_array"``), ``render_size`` (width, height in pixels).

Seeds: ``reset(seed=s)`` plays the episode that ``run_episode(scenario,
controller, s)`` plays (with ``s = episode_seed(run_seed, index)``: episode
``index`` of ``sigp simulate --seed run_seed``); ``reset()`` without a seed
draws the episode seed from the environment's ``np_random``.

Observation (a ``Dict``; all float64 except the masks; metres, m/s, world frame):

* ``robot_position`` (2,), ``robot_velocity`` (2,) (the velocity driven
  during the last step; 0 at the start), ``goal`` (2,);
* ``people_position`` (N, 2): the sensor's measurements now (the scenario's
  ``observation`` block: noise, dropped measurements, sensor range), 0 in
  empty slots; ``people_mask`` (N,) int8: 1 = measured now;
* ``people_velocity`` (N, 2): the finite difference of this and the previous
  step's measurements of that person, 0 where either is missing;
  ``people_velocity_mask`` (N,) int8: 1 where the velocity is such a difference.

``N = max_people`` slots (default: the scenario's ``num_humans``; replay
scenarios, whose number of recorded people varies, :data:`REPLAY_MAX_PEOPLE`).
With at most ``N`` people in the episode, person ``i`` has slot ``i``;
otherwise the slots hold the measured people nearest the robot (at most ``N``)
in index order. ``info["people_ids"]`` (N,) names each slot's person (-1:
empty). The position/velocity bounds (:data:`BOUND`) are finite stand-ins for
"unbounded"; values are never clipped.

Robot profiles: ``robot="differential_drive"`` (``configs/robots``, or a YAML
path) gives the robot that profile's body and dynamics (as ``sigp simulate
--robot``). A ``unicycle`` robot takes ``(v, omega)`` actions (``Box([0,
-w_max], [v_max, w_max])``, m/s and rad/s, clipped like the simulator's
:meth:`~sigp_torch.sim.episode.EpisodeRunner.step_unicycle`) and its
observation gains ``robot_heading`` (1,) rad.

Action: the robot's velocity (2,) m/s, float64, ``Box(-v_max, v_max)``; like
every controller's command its speed is scaled down to ``robot.max_speed``
(:meth:`~sigp_torch.sim.episode.EpisodeRunner.limit`). An action of another
shape or with a non-finite entry raises ``ValueError``.

Reward per step: the progress towards the goal (metres: distance before minus
distance after), plus 1 at a success and minus 1 at a collision.

Termination follows the simulator's statuses: ``success`` and ``collision``
terminate, ``timeout`` (the time limit or ``max_steps``) truncates. ``info``:
``status`` (``"running"`` until the end), ``step``, ``time`` (s),
``episode_seed``, ``people_ids``; at the end also ``metrics``
(:class:`~sigp_torch.sim.metrics.EpisodeMetrics` as a dict), ``unwinnable``
and ``is_success``. The whole :class:`~sigp_torch.sim.episode.EpisodeResult`
is ``env.unwrapped.result`` then. ``step`` after the end returns the final
observation with reward 0 and the same flags (the robot does not move); an
episode already over at the start (0 steps, as in ``run_episode``) reports its
status in ``reset``'s info.

Controllers as policies: ``env.unwrapped.episode_info`` is the
:class:`~sigp_torch.sim.controllers.EpisodeInfo` for ``controller.reset`` and
``env.unwrapped.controller_observation(controller.dt, controller.history)`` the
:class:`~sigp_torch.sim.controllers.Observation` for ``controller.act``.
"""

from __future__ import annotations

from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .controllers import EpisodeInfo, Observation
from .episode import EpisodeResult, EpisodeRunner
from .scenarios import Scenario, load_scenario, scenario_names

__all__ = ["CrowdNavEnv", "env_id", "register_envs", "REPLAY_MAX_PEOPLE", "BOUND", "ENTRY_POINT"]

ENTRY_POINT = "sigp_torch.sim.gym_env:CrowdNavEnv"
REPLAY_MAX_PEOPLE = 80  # the vendored ETH/UCY episodes have at most 74 people present at once
BOUND = 1e6  # |position| (m) and |velocity| (m/s) bound of the observation space


def env_id(scenario_name: str) -> str:
    """``sigp/<CamelCase>-v0`` for a scenario name (``circle_crossing`` -> ``sigp/CircleCrossing-v0``)."""
    parts = str(scenario_name).replace("-", "_").split("_")
    return "sigp/" + "".join(p[:1].upper() + p[1:] for p in parts if p) + "-v0"


def register_envs() -> list[str]:
    """Register one id per scenario (idempotent); returns the ids."""
    ids = []
    for name in scenario_names():
        eid = env_id(name)
        spec = gym.envs.registration.registry.get(eid)
        if spec is None or spec.entry_point != ENTRY_POINT or spec.kwargs != {"scenario": name}:
            gym.register(id=eid, entry_point=ENTRY_POINT, kwargs={"scenario": name})
        ids.append(eid)
    return ids


class CrowdNavEnv(gym.Env):
    """The robot of one scenario among its crowd (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: Union[str, Scenario] = "circle_crossing",
        *,
        overrides: Optional[dict[str, Any]] = None,
        visible: Optional[bool] = None,
        max_steps: Optional[int] = None,
        max_people: Optional[int] = None,
        render_mode: Optional[str] = None,
        render_size: tuple[int, int] = (480, 480),
        robot: Optional[str] = None,
    ) -> None:
        if robot is not None:  # a robot profile's body and dynamics (configs/robots; overrides still win)
            from ..robots import simulator_overrides

            overrides = {**simulator_overrides(robot)[0], **(overrides or {})}
        if isinstance(scenario, Scenario):
            if overrides:
                raise ValueError("overrides: only with a scenario name or path, not a Scenario object")
            scn = scenario
        else:
            scn = load_scenario(scenario, overrides)
        if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 0):
            raise ValueError(f"max_steps must be an integer >= 0 or None, got {max_steps!r}")
        if max_people is None:
            max_people = REPLAY_MAX_PEOPLE if not scn.reactive else scn.num_humans
        elif isinstance(max_people, bool) or int(max_people) != max_people or max_people < 1:
            raise ValueError(f"max_people must be an integer >= 1 or None, got {max_people!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        w, h = (int(x) for x in render_size)
        if w < 16 or h < 16:
            raise ValueError(f"render_size must be (width, height) of at least 16 pixels, got {render_size!r}")
        self.scenario = scn
        self.visible = visible
        self.max_steps = None if max_steps is None else int(max_steps)
        self.max_people = N = max(1, int(max_people))
        self.render_mode = render_mode
        self.render_size = (w, h)
        self.metadata = {**self.metadata, "render_fps": 1.0 / scn.dt}
        vmax = float(scn.robot.max_speed)
        self.unicycle = scn.robot.kinematics == "unicycle"
        if self.unicycle:  # (v, omega): forward speed (m/s) and turn rate (rad/s)
            w = float(scn.robot.max_angular_speed)
            self.action_space = spaces.Box(np.array([0.0, -w]), np.array([vmax, w]), dtype=np.float64)
        else:
            self.action_space = spaces.Box(-vmax, vmax, shape=(2,), dtype=np.float64)

        def box(*shape: int) -> spaces.Box:
            return spaces.Box(-BOUND, BOUND, shape=shape, dtype=np.float64)

        self.observation_space = spaces.Dict({
            "robot_position": box(2),
            "robot_velocity": box(2),
            "goal": box(2),
            "people_position": box(N, 2),
            "people_velocity": box(N, 2),
            "people_mask": spaces.MultiBinary(N),
            "people_velocity_mask": spaces.MultiBinary(N),
            **({"robot_heading": spaces.Box(-BOUND, BOUND, shape=(1,), dtype=np.float64)} if self.unicycle else {}),
        })
        self.runner: Optional[EpisodeRunner] = None
        self.result: Optional[EpisodeResult] = None
        self._view: Optional[tuple[float, float, float, float]] = None

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"options: none are supported, got {sorted(options)}")
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(2**63 - 1))
        self.runner = EpisodeRunner(self.scenario, ep_seed, visible=self.visible, max_steps=self.max_steps)
        self.result = None
        self._view = None
        if self.runner.done:
            self.result = self.runner.result("gym")
        return self._observation(), self._info()

    def step(self, action: Any):
        r = self.runner
        if r is None:
            raise RuntimeError("step() before reset()")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a velocity of shape (2,) (m/s), got {action!r}") from None
        what = "(v, omega) in m/s and rad/s" if self.unicycle else "a velocity in m/s"
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) ({what}), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        reward = 0.0
        if not r.done:
            before = float(np.hypot(*(r.robot_pos[r.k] - r.layout.robot_goal)))
            if self.unicycle:
                r.step_unicycle(float(a[0]), float(a[1]))
            else:
                r.step(a)
            after = float(np.hypot(*(r.robot_pos[r.k] - r.layout.robot_goal)))
            reward = before - after
            if r.done:
                self.result = r.result("gym")
                reward += {"success": 1.0, "collision": -1.0}.get(self.result.status, 0.0)
        status = self.result.status if self.result is not None else "running"
        terminated = status in ("success", "collision")
        truncated = status == "timeout"
        return self._observation(), float(reward), terminated, truncated, self._info()

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode (make the environment with render_mode='rgb_array')")
            return None
        if self.runner is None:
            raise RuntimeError("render() before reset()")
        return self._draw()

    def close(self) -> None:
        self.runner = None

    # --------------------------------------------------------- controllers

    @property
    def episode_info(self) -> EpisodeInfo:
        """What a controller's ``reset`` gets for the current episode."""
        if self.runner is None:
            raise RuntimeError("episode_info before reset()")
        return self.runner.info

    def controller_observation(self, dt: Optional[float] = None, history: int = 1) -> Observation:
        """What a controller's ``act`` gets now (``dt``/``history``: the
        controller's, read after its ``reset``)."""
        if self.runner is None:
            raise RuntimeError("controller_observation before reset()")
        return self.runner.observation(dt, history)

    # ------------------------------------------------------------ internals

    def _slots(self) -> np.ndarray:
        """Person index per slot (-1: empty)."""
        r, N = self.runner, self.max_people
        ids = np.full(N, -1, np.int64)
        if r.num_humans <= N:
            ids[: r.num_humans] = np.arange(r.num_humans)
            return ids
        k = r.k
        cand = np.flatnonzero(r.meas_ok[k])
        if cand.size > N:
            d = np.linalg.norm(r.meas[k, cand] - r.robot_pos[k], axis=1)
            cand = np.sort(cand[np.argsort(d, kind="stable")[:N]])
        ids[: cand.size] = cand
        return ids

    def _observation(self) -> dict[str, np.ndarray]:
        r, N = self.runner, self.max_people
        k = r.k
        ok = r.meas_ok[k]
        if k > 0:
            vok = ok & r.meas_ok[k - 1]
            vel = np.where(vok[:, None], (r.meas[k] - r.meas[k - 1]) / r.dt, 0.0)
        else:
            vok = np.zeros_like(ok)
            vel = np.zeros((r.num_humans, 2))
        ids = self._slots()
        used = ids >= 0
        j = ids[used]
        pos_s = np.zeros((N, 2))
        vel_s = np.zeros((N, 2))
        mask = np.zeros(N, np.int8)
        vmask = np.zeros(N, np.int8)
        pos_s[used] = np.where(ok[j][:, None], r.meas[k, j], 0.0)
        vel_s[used] = vel[j]
        mask[used] = ok[j]
        vmask[used] = vok[j]
        return {
            "robot_position": r.robot_pos[k].copy(),
            "robot_velocity": r.robot_vel[k].copy(),
            "goal": np.array(r.layout.robot_goal, np.float64),
            "people_position": pos_s,
            "people_velocity": vel_s,
            "people_mask": mask,
            "people_velocity_mask": vmask,
            **({"robot_heading": np.array([r.robot_heading[k]], np.float64)} if self.unicycle else {}),
        }

    def _info(self) -> dict[str, Any]:
        r = self.runner
        res = self.result
        info: dict[str, Any] = {
            "status": "running" if res is None else res.status,
            "step": int(r.k),
            "time": float(r.time),
            "episode_seed": int(r.seed),
            "people_ids": self._slots(),
        }
        if res is not None:
            info["metrics"] = res.metrics.to_dict()
            info["unwinnable"] = bool(res.unwinnable)
            info["is_success"] = res.status == "success"
        return info

    def _view_box(self) -> tuple[float, float, float, float]:
        if self._view is None:
            lay = self.runner.layout
            pts = [lay.robot_start.reshape(1, 2), lay.robot_goal.reshape(1, 2)]
            if lay.tracks is not None:
                pts += [xy for _, xy in lay.tracks]
            else:
                pts += [lay.human_starts.reshape(-1, 2), lay.human_goals.reshape(-1, 2)]
            p = np.concatenate(pts, axis=0)
            lo, hi = p.min(axis=0) - 1.0, p.max(axis=0) + 1.0
            centre, half = (lo + hi) / 2, float(max(hi - lo)) / 2
            w, h = self.render_size
            hx, hy = half * max(1.0, w / h), half * max(1.0, h / w)
            self._view = (centre[0] - hx, centre[0] + hx, centre[1] - hy, centre[1] + hy)
        return self._view

    def _draw(self) -> np.ndarray:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        r, lay, scn = self.runner, self.runner.layout, self.scenario
        k = r.k
        w, h = self.render_size
        dpi = 100
        fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        x0, x1, y0, y1 = self._view_box()
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.add_patch(Circle(tuple(lay.robot_goal), scn.tolerance, color="tab:green", alpha=0.3))
        ax.plot(*lay.robot_goal, marker="*", color="tab:green", ms=10)
        for i in np.flatnonzero(r.present[k]):
            ax.add_patch(Circle(tuple(r.humans_pos[k, i]), float(lay.human_radii[i]), color="tab:orange", alpha=0.6))
        ok = r.meas_ok[k]
        if ok.any():
            ax.plot(r.meas[k, ok, 0], r.meas[k, ok, 1], "k+", ms=5)
        ax.plot(r.robot_pos[: k + 1, 0], r.robot_pos[: k + 1, 1], color="tab:blue", lw=1.2)
        ax.add_patch(Circle(tuple(r.robot_pos[k]), scn.robot.radius, color="tab:blue", alpha=0.8))
        status = "" if self.result is None else f"  {self.result.status}"
        ax.text(0.01, 0.99, f"{scn.name}  t = {r.time:.2f} s{status}", transform=ax.transAxes,
                va="top", ha="left", fontsize=9)
        canvas.draw()
        img = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        return img


register_envs()
