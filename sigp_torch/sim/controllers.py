"""Robot controllers for the simulation harness.

Protocol (duck-typed, see :class:`Controller`):

* attributes ``dt`` (seconds between the history samples it wants; ``None``
  for the simulator's dt) and ``history`` (number of samples, the last one
  is the current time), read after each :meth:`reset`;
* ``reset(info: EpisodeInfo)`` once per episode;
* ``act(obs: Observation) -> velocity (2,)`` once per simulation step;
* optional ``last_plan``: a :class:`Plan` (the chosen robot trajectory, for
  plots), or ``None``.

Controllers see positions only (the humans' goals never): the robot's own
exact history, its current velocity and goal, and the humans' measured
positions with a mask.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Optional, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Observation",
    "EpisodeInfo",
    "Plan",
    "Controller",
    "StraightController",
    "OrcaController",
    "SIGPController",
    "PLANNERS",
    "planner_names",
    "make_controller",
    "estimate_current",
]


@dataclass
class EpisodeInfo:
    """What a controller may know about an episode before it starts."""

    scenario: str
    seed: int
    sim_dt: float
    time_limit: float
    robot_start: np.ndarray
    robot_goal: np.ndarray
    robot_radius: float
    max_speed: float
    pref_speed: float
    human_radius: float
    goal_tolerance: float


@dataclass
class Observation:
    """What the controller sees at one step.

    ``robot_history (m, 2)``: oldest first, the last row is the current
    position, samples ``dt`` apart (before the episode start the first position
    is repeated). ``peds_history (n, m, 2)`` with ``peds_mask (n, m)`` (True =
    measured; unmeasured entries hold 0). ``peds_ids (n,)`` are stable
    identities within the episode.
    """

    time: float
    dt: float
    robot_history: np.ndarray
    robot_velocity: np.ndarray
    robot_goal: np.ndarray
    peds_history: np.ndarray
    peds_mask: np.ndarray
    peds_ids: np.ndarray
    peds_radius: np.ndarray

    @property
    def robot_position(self) -> np.ndarray:
        return self.robot_history[-1]


@dataclass
class Plan:
    """A controller's chosen robot trajectory at one step (for plots)."""

    mean: np.ndarray  # (T, 2), world coordinates, times t + dt .. t + T dt
    var: Optional[np.ndarray] = None  # (T,) marginal variance per coordinate
    dt: float = 0.0


@runtime_checkable
class Controller(Protocol):
    name: str
    dt: Optional[float]
    history: int
    last_plan: Optional[Plan]

    def reset(self, info: EpisodeInfo) -> None: ...

    def act(self, obs: Observation) -> np.ndarray: ...


def _towards(pos: np.ndarray, goal: np.ndarray, speed: float, dt: float) -> np.ndarray:
    """Velocity towards ``goal`` at ``speed``, slowed so one step of ``dt``
    does not overshoot."""
    d = goal - pos
    dist = float(np.hypot(d[0], d[1]))
    if dist < 1e-9:
        return np.zeros(2)
    return d / dist * min(speed, dist / dt)


def estimate_current(
    history: np.ndarray, mask: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Current positions and velocities from masked histories.

    For each person: the last measured position extrapolated to the current
    sample with the finite-difference velocity of the last two measurements
    (zero velocity with only one). Returns ``pos (n, 2)``, ``vel (n, 2)`` and
    ``valid (n,)`` (False when nothing was measured).
    """
    n, m = mask.shape
    pos = np.zeros((n, 2))
    vel = np.zeros((n, 2))
    valid = mask.any(axis=1)
    for i in np.flatnonzero(valid):
        idx = np.flatnonzero(mask[i])
        j = idx[-1]
        if idx.size >= 2:
            j0 = idx[-2]
            vel[i] = (history[i, j] - history[i, j0]) / ((j - j0) * dt)
        pos[i] = history[i, j] + vel[i] * (m - 1 - j) * dt
    return pos, vel, valid


# ----------------------------------------------------------------------------
# Baselines
# ----------------------------------------------------------------------------


class StraightController:
    """Straight to the goal at maximum speed, ignoring everybody."""

    name = "straight"

    def __init__(self) -> None:
        self.dt: Optional[float] = None
        self.history = 1
        self.last_plan: Optional[Plan] = None
        self._info: Optional[EpisodeInfo] = None

    def reset(self, info: EpisodeInfo) -> None:
        self._info = info
        self.last_plan = None

    def act(self, obs: Observation) -> np.ndarray:
        info = self._info
        assert info is not None, "reset() first"
        return _towards(obs.robot_position, obs.robot_goal, info.max_speed, info.sim_dt)


class OrcaController:
    """The robot as an ORCA agent: each step a fresh ORCA simulation holds the
    robot (current position and velocity, preferred velocity towards its goal)
    and every observed person (estimated position and velocity, preferred
    velocity = the estimated velocity); one ORCA step gives the command."""

    name = "orca"

    def __init__(
        self,
        neighbor_dist: float = 10.0,
        max_neighbors: int = 10,
        time_horizon: float = 5.0,
        time_horizon_obst: float = 5.0,
        radius_padding: float = 0.01,
    ) -> None:
        self.params = (neighbor_dist, max_neighbors, time_horizon, time_horizon_obst)
        self.radius_padding = radius_padding
        self.dt: Optional[float] = None
        self.history = 3
        self.last_plan: Optional[Plan] = None
        self._info: Optional[EpisodeInfo] = None

    def reset(self, info: EpisodeInfo) -> None:
        self._info = info
        self.dt = info.sim_dt
        self.last_plan = None

    def act(self, obs: Observation) -> np.ndarray:
        import pyrvo

        info = self._info
        assert info is not None, "reset() first"
        nd, mn, th, tho = self.params
        sim = pyrvo.RVOSimulator(
            info.sim_dt, nd, mn, th, tho, info.robot_radius + self.radius_padding, info.max_speed
        )
        p = obs.robot_position
        rid = sim.add_agent(
            (float(p[0]), float(p[1])), nd, mn, th, tho,
            info.robot_radius + self.radius_padding, info.max_speed,
            (float(obs.robot_velocity[0]), float(obs.robot_velocity[1])),
        )
        sim.set_agent_pref_velocity(rid, tuple(_towards(p, obs.robot_goal, info.pref_speed, info.sim_dt)))
        pos, vel, valid = estimate_current(obs.peds_history, obs.peds_mask, obs.dt)
        for i in np.flatnonzero(valid):
            speed = float(np.hypot(*vel[i]))
            aid = sim.add_agent(
                (float(pos[i, 0]), float(pos[i, 1])), nd, mn, th, tho,
                float(obs.peds_radius[i]) + self.radius_padding, speed * 1.5 + 1.0,
                (float(vel[i, 0]), float(vel[i, 1])),
            )
            sim.set_agent_pref_velocity(aid, (float(vel[i, 0]), float(vel[i, 1])))
        sim.do_step()
        return np.asarray(sim.get_agent_velocity(rid).to_tuple(), float)


# ----------------------------------------------------------------------------
# sIGP
# ----------------------------------------------------------------------------


SIGP_VARIANTS: dict[str, dict[str, Any]] = {
    "sigp": {},
    # the paper as written: whole-trajectory overlap, 500 sampled joint bases, beta = 1,
    # no chance constraint (this project's addition) and so no evasive fallbacks
    "sigp-paper": {"overlap": "paper-joint", "selection": "sampled", "interaction_weight": 1.0,
                   "safety_horizon": 0.0},
    # one constant-velocity basis per person (the widest flexibility of the default set):
    # the robot's bases are scored against fixed predictions, nothing shapes the crowd's bases
    "predict-then-act": {"ped_intents": ((1.0, 0.0),), "ped_flex_scales": (0.3,)},
}


def _import_sigp():
    try:
        import sigp_torch

        SIGPPlanner = sigp_torch.SIGPPlanner
        SIGPConfig = sigp_torch.SIGPConfig
    except (ImportError, AttributeError) as exc:
        raise RuntimeError(
            f"the sIGP planners need sigp_torch.SIGPPlanner and sigp_torch.SIGPConfig ({exc})"
        ) from exc
    return SIGPPlanner, SIGPConfig


class SIGPController:
    """Wraps ``sigp_torch.SIGPPlanner``; ``variant`` is one of
    :data:`SIGP_VARIANTS` (``sigp``, ``sigp-paper``, ``predict-then-act``).

    The config is ``SIGPConfig(robot_radius=..., ped_radius=..., max_speed=...)``
    taken from the scenario, then ``overrides``, then the variant's changes
    (``dataclasses.replace``). With ``checkpoint`` (a path, or a shipped
    checkpoint's name such as ``"default"``), ``sigp`` and ``sigp-paper`` take the checkpoint's
    learned crowd model (``checkpoint.load_crowd_model``: pedestrian kernel,
    flexibility scales, intention proposer) and the navigation settings tuned
    with it on that robot side; every field of ``overrides`` and of the variant
    keeps its value over both. ``predict-then-act`` keeps
    its single constant-velocity basis per person (the decoupled baseline).
    ``peds_radius`` (default): the planner is given each person's own radius
    (``Observation.peds_radius``, as CrowdNav's observable state has it); False:
    everybody has the scenario's ``human_radius``.
    """

    def __init__(
        self,
        variant: str = "sigp",
        overrides: Optional[dict[str, Any]] = None,
        checkpoint: Optional[str] = None,
        name: Optional[str] = None,
        peds_radius: bool = True,
    ) -> None:
        if variant not in SIGP_VARIANTS:
            raise ValueError(f"unknown sIGP variant {variant!r}; valid: {', '.join(SIGP_VARIANTS)}")
        self.variant = variant
        self.name = name or variant
        self.overrides = dict(overrides or {})
        self.peds_radius = bool(peds_radius)
        self.SIGPPlanner, self.SIGPConfig = _import_sigp()
        known = {f.name for f in dataclasses.fields(self.SIGPConfig)}
        unknown = sorted(set(self.overrides) - known)
        if unknown:
            raise ValueError(f"unknown SIGPConfig field(s) {unknown}; valid: {', '.join(sorted(known))}")
        self.SIGPConfig(**self.overrides)  # bad values fail here, before any episode
        if variant == "predict-then-act":
            checkpoint = None
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        if self.checkpoint is not None:
            from sigp_torch.checkpoint import read_checkpoint

            read_checkpoint(self.checkpoint)  # a bad file fails here, before any episode
        self._planners: dict[str, Any] = {}
        self.planner: Any = None
        self.config: Any = None
        self.dt: Optional[float] = None
        self.history = 1
        self.last_plan: Optional[Plan] = None

    def _build(self, info: EpisodeInfo):
        scen = {"robot_radius": info.robot_radius, "ped_radius": info.human_radius, "max_speed": info.max_speed}
        variant = SIGP_VARIANTS[self.variant]
        cfg = dataclasses.replace(self.SIGPConfig(**{**scen, **self.overrides}), **variant)
        key = repr(cfg)
        if key not in self._planners:
            if self.checkpoint is None:
                planner = self.SIGPPlanner(cfg)
            else:
                from sigp_torch.checkpoint import load_crowd_model

                # the checkpoint's crowd model and the navigation settings tuned with it; what the
                # user (--sigp) or the variant sets keeps its value
                planner = load_crowd_model(self.checkpoint, config=cfg, **{**self.overrides, **variant})
            planner.eval()
            self._planners[key] = (planner, planner.config)
        return self._planners[key]

    def reset(self, info: EpisodeInfo) -> None:
        import torch

        self.planner, self.config = self._build(info)
        self.dt = float(self.config.dt)
        self.history = int(self.config.history)
        self.last_plan = None
        seed = int(info.seed) % (2**63)
        torch.manual_seed(seed)
        # Episodes must not depend on which episodes ran before in this process
        # (worker scheduling): reseed the planner's own sampling generator.
        gen = getattr(self.planner, "_generator", None)
        if isinstance(gen, torch.Generator):
            base = int(getattr(self.config, "seed", 0))
            gen.manual_seed((base * 1_000_003 + seed) % (2**63))

    def act(self, obs: Observation) -> np.ndarray:
        import torch

        dt = getattr(self.config, "torch_dtype", torch.float32)
        m = obs.robot_history.shape[0]
        rh = torch.as_tensor(obs.robot_history, dtype=dt)
        goal = torch.as_tensor(obs.robot_goal, dtype=dt)
        ph = torch.as_tensor(obs.peds_history, dtype=dt).reshape(-1, m, 2)
        pm = torch.as_tensor(obs.peds_mask, dtype=torch.bool).reshape(-1, m)
        radius = torch.as_tensor(obs.peds_radius, dtype=dt).reshape(-1) if self.peds_radius else None
        with torch.no_grad():
            out = self.planner.plan(rh, goal, ph, pm, peds_radius=radius)
        v = out.velocity.detach().to("cpu", torch.float64).numpy().reshape(2)
        mean = getattr(out, "robot_mean", None)
        var = getattr(out, "robot_var", None)
        if mean is not None:
            self.last_plan = Plan(
                mean=mean.detach().to("cpu", torch.float64).numpy().reshape(-1, 2),
                var=None if var is None else var.detach().to("cpu", torch.float64).numpy().reshape(-1),
                dt=self.dt or 0.0,
            )
        return v


# ----------------------------------------------------------------------------
# Registry
# ----------------------------------------------------------------------------

PLANNERS: dict[str, Callable[..., Any]] = {
    "sigp": lambda **kw: SIGPController("sigp", **kw),
    "sigp-paper": lambda **kw: SIGPController("sigp-paper", **kw),
    "predict-then-act": lambda **kw: SIGPController("predict-then-act", **kw),
    "orca": lambda **kw: OrcaController(),
    "straight": lambda **kw: StraightController(),
}


def planner_names() -> list[str]:
    return list(PLANNERS)


def make_controller(
    name: str, *, sigp_overrides: Optional[dict[str, Any]] = None, checkpoint: Optional[str] = None,
    peds_radius: bool = True,
) -> Any:
    """Build a controller by name (see :data:`PLANNERS`). ``sigp_overrides``
    (SIGPConfig fields), ``checkpoint`` and ``peds_radius`` (``SIGPController``)
    apply to the sIGP planners only."""
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}; valid: {', '.join(PLANNERS)}")
    if name in SIGP_VARIANTS:
        return PLANNERS[name](overrides=sigp_overrides, checkpoint=checkpoint, peds_radius=peds_radius)
    return PLANNERS[name]()
