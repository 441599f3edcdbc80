"""Closed-loop episodes: an ORCA (``pyrvo``) or replayed crowd and a robot
driven by a controller.

One simulation step of ``dt`` seconds at state ``k`` (time ``k * dt``):

1. the controller gets an :class:`~sigp_torch.sim.controllers.Observation`
   built from the logs up to ``k`` (resampled at the controller's own ``dt``)
   and returns a velocity, clipped to the robot's maximum speed;
2. the crowd moves to ``k + 1``: ORCA humans head for their goals at their
   preferred speed (and stop there). In the *visible* setting the robot is an
   ORCA agent too, whose position and velocity are overwritten with the
   robot's before every ORCA step, so humans avoid it; in the *invisible*
   setting it is not in the ORCA simulation at all. Scenarios with a
   ``make_crowd`` method bring their own crowd (social force humans that the
   visible robot repels, goal-changing crowds; see :mod:`.crowds`). Replayed
   humans follow their recorded tracks;
3. the robot moves (holonomic): ``p_{k+1} = p_k + v dt``;
4. the sensor measures the humans at ``k + 1`` (Gaussian noise, dropped
   measurements and people beyond ``observation.sensor_range`` from the
   robot as a mask); people with no measurement in the controller's history
   window are left out of the observation;
5. the episode ends at a collision (checked first), at the goal, at the
   time limit, or when the controller raises (recorded as an error).

Every episode is checked for being *unwinnable* (a collision every planner
must suffer in the first second, :func:`.unwinnable.check_layout`, from the
layout alone); summaries report those apart. Replay episodes also carry the
replaced person's own recorded walk (``EpisodeResult.human``), the ``human``
row of :func:`summarise` and the reference of the path length ratio.

Seeds: episode ``i`` of a run with seed ``s`` uses
:func:`episode_seed(s, i) <episode_seed>`, so every planner meets the same
episodes. The layout, the sensor and the crowd (goal changes) draw from
separate streams of it.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

from .controllers import EpisodeInfo, Observation, Plan, make_controller
from .crowds import make_crowd
from .metrics import EpisodeMetrics, aggregate, episode_metrics, path_ratio
from .replay import human_episode, track_positions
from ..resample import resample_history  # noqa: F401  (re-exported: sim.resample_history)
from .scenarios import EpisodeLayout, Scenario

__all__ = [
    "EpisodeResult",
    "PlanSnapshot",
    "episode_seed",
    "resample_history",
    "run_episode",
    "run_benchmark",
    "summarise",
    "human_results",
    "HUMAN_ROW",
]


def episode_seed(run_seed: int, index: int) -> int:
    """A 63-bit seed for episode ``index`` of a run seeded with ``run_seed``."""
    state = np.random.SeedSequence([int(run_seed) & 0xFFFFFFFF, int(index)]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))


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
            "error_message": self.error,
        }
        if self.info:
            out["info"] = self.info
        return out


# ----------------------------------------------------------------------------
# Crowds
# ----------------------------------------------------------------------------


class _ReplayCrowd:
    def __init__(self, scn: Scenario, layout: EpisodeLayout, max_steps: int) -> None:
        times = np.arange(max_steps + 1) * scn.dt
        self.all_pos, self.all_present = track_positions(layout.tracks or [], times)

    def positions(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.all_pos[k], self.all_present[k]

    def step(self, k, robot_pos, robot_vel, robot_cmd) -> None:
        pass


# ----------------------------------------------------------------------------
# Episodes
# ----------------------------------------------------------------------------


def _status(metrics: EpisodeMetrics) -> str:
    if metrics.error:
        return "error"
    if metrics.collision:
        return "collision"
    if metrics.success:
        return "success"
    return "timeout"


def run_episode(
    scenario: Scenario,
    controller: Any,
    seed: int,
    *,
    index: int = 0,
    visible: Optional[bool] = None,
    max_steps: Optional[int] = None,
    record_plans: bool = True,
    planner_name: Optional[str] = None,
) -> EpisodeResult:
    """Run one episode of ``scenario`` with ``controller`` (see the module
    docstring). ``visible`` overrides the scenario's setting; ``max_steps``
    caps the number of steps (the time limit still applies)."""
    scn = scenario
    visible = scn.visible if visible is None else bool(visible)
    ss = np.random.SeedSequence(int(seed))
    # spawn(3)[:2] equals spawn(2): adding the crowd's stream left episodes unchanged
    layout_rng, sensor_rng, crowd_rng = (np.random.default_rng(s) for s in ss.spawn(3))
    layout = scn.sample(layout_rng)
    dt = scn.dt
    limit_steps = int(math.ceil(layout.time_limit / dt - 1e-9))
    S_max = limit_steps if max_steps is None else min(limit_steps, int(max_steps))
    n = layout.num_humans
    name = planner_name or getattr(controller, "name", type(controller).__name__)

    if layout.tracks is not None:
        crowd = _ReplayCrowd(scn, layout, S_max)
    else:
        crowd = make_crowd(scn, layout, visible, crowd_rng)
    tol = scn.tolerance
    rr = scn.robot.radius
    obs_cfg = scn.observation

    robot_pos = np.zeros((S_max + 1, 2))
    robot_vel = np.zeros((S_max + 1, 2))
    humans_pos = np.zeros((S_max + 1, n, 2))
    present = np.zeros((S_max + 1, n), bool)
    meas = np.zeros((S_max + 1, n, 2))
    meas_ok = np.zeros((S_max + 1, n), bool)
    plan_times = np.zeros(S_max)
    plans: list[PlanSnapshot] = []

    def log_humans(k: int) -> None:
        hp, pr = crowd.positions(k)
        humans_pos[k] = hp
        present[k] = pr
        noise = sensor_rng.normal(0.0, obs_cfg.noise_std, size=(n, 2)) if obs_cfg.noise_std > 0 else 0.0
        drop = sensor_rng.uniform(size=n) < obs_cfg.drop_prob if obs_cfg.drop_prob > 0 else np.zeros(n, bool)
        meas[k] = np.where(pr[:, None], hp + noise, 0.0)
        meas_ok[k] = pr & ~drop
        if obs_cfg.sensor_range is not None:  # out of range: masked (robot_pos[k] is set first)
            meas_ok[k] &= np.linalg.norm(hp - robot_pos[k], axis=1) <= obs_cfg.sensor_range

    robot_pos[0] = layout.robot_start
    log_humans(0)
    info = EpisodeInfo(
        scenario=scn.name,
        seed=int(seed),
        sim_dt=dt,
        time_limit=layout.time_limit,
        robot_start=layout.robot_start.copy(),
        robot_goal=layout.robot_goal.copy(),
        robot_radius=rr,
        max_speed=scn.robot.max_speed,
        pref_speed=scn.robot.preferred_speed,
        human_radius=scn.human_radius,
        goal_tolerance=tol,
    )
    error: Optional[str] = None
    tb: Optional[str] = None
    last = 0

    def terminal(k: int) -> bool:
        pr = present[k]
        if pr.any():
            d = np.linalg.norm(humans_pos[k, pr] - robot_pos[k], axis=1)
            if np.any(d < rr + layout.human_radii[pr]):
                return True
        return bool(np.hypot(*(robot_pos[k] - layout.robot_goal)) < tol)

    try:
        controller.reset(info)
        c_dt = getattr(controller, "dt", None) or dt
        m = max(1, int(getattr(controller, "history", 1) or 1))
    except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
        error, tb = f"{type(exc).__name__}: {exc}", traceback.format_exc()
        c_dt, m = dt, 1

    if error is None and not terminal(0):
        for k in range(S_max):
            rh, _ = resample_history(robot_pos[: k + 1, None, :], None, dt, k, c_dt, m, pad_first=True)
            ph, pm = resample_history(meas[: k + 1], meas_ok[: k + 1], dt, k, c_dt, m)
            sel = present[k] & pm.any(axis=1)
            obs = Observation(
                time=k * dt,
                dt=c_dt,
                robot_history=rh[0],
                robot_velocity=robot_vel[k].copy(),
                robot_goal=layout.robot_goal.copy(),
                peds_history=ph[sel],
                peds_mask=pm[sel],
                peds_ids=np.flatnonzero(sel),
                peds_radius=layout.human_radii[sel],
            )
            t0 = time.perf_counter()
            try:
                v = np.asarray(controller.act(obs), float).reshape(-1)
                if v.shape != (2,) or not np.all(np.isfinite(v)):
                    raise ValueError(f"controller returned an invalid velocity {v!r}")
            except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
                plan_times[k] = time.perf_counter() - t0
                error, tb = f"{type(exc).__name__}: {exc}", traceback.format_exc()
                last = k
                break
            plan_times[k] = time.perf_counter() - t0
            speed = float(np.hypot(v[0], v[1]))
            if speed > scn.robot.max_speed:
                v = v * (scn.robot.max_speed / speed)
            if record_plans:
                lp = getattr(controller, "last_plan", None)
                if isinstance(lp, Plan):
                    plans.append(PlanSnapshot(k, k * dt, np.asarray(lp.mean, float),
                                              None if lp.var is None else np.asarray(lp.var, float), lp.dt))
            crowd.step(k, robot_pos[k], robot_vel[k], v)
            robot_pos[k + 1] = robot_pos[k] + v * dt
            robot_vel[k + 1] = v
            log_humans(k + 1)
            last = k + 1
            if terminal(k + 1):
                break

    sl = slice(0, last + 1)
    metrics = episode_metrics(
        robot_pos[sl], humans_pos[sl], dt, layout.robot_goal,
        robot_radius=rr, human_radii=layout.human_radii, pref_speed=scn.robot.preferred_speed,
        goal_tolerance=tol, time_limit=layout.time_limit, present=present[sl],
        plan_times=plan_times[:last] if error is None else plan_times[: last + 1],
        error=error is not None,
    )
    from .unwinnable import check_layout  # noqa: PLC0415 (lazy: python -m sigp_torch.sim.unwinnable)

    reach = check_layout(scn, layout, visible=visible)
    metrics.unwinnable = reach.unwinnable
    human = human_pos = None
    if layout.reference is not None:
        human, human_pos, ref_length = human_episode(scn, layout)
        human.unwinnable = reach.unwinnable
        metrics.path_ratio = path_ratio(metrics, ref_length)
    return EpisodeResult(
        planner=name,
        scenario=scn.name,
        index=index,
        seed=int(seed),
        status=_status(metrics),
        error=error,
        dt=dt,
        robot_pos=robot_pos[sl].copy(),
        robot_vel=robot_vel[sl].copy(),
        humans_pos=humans_pos[sl].copy(),
        humans_present=present[sl].copy(),
        robot_radius=rr,
        human_radii=layout.human_radii.copy(),
        goal=layout.robot_goal.copy(),
        goal_tolerance=tol,
        time_limit=layout.time_limit,
        pref_speed=scn.robot.preferred_speed,
        plan_times=plan_times[:last].copy() if error is None else plan_times[: last + 1].copy(),
        metrics=metrics,
        plans=plans,
        info={**layout.info, **getattr(crowd, "info", {}), "visible": visible and layout.tracks is None},
        traceback=tb,
        unwinnable=reach.unwinnable,
        unwinnable_reason=reach.reason,
        human=human,
        human_pos=human_pos,
    )


# ----------------------------------------------------------------------------
# Benchmarks (several planners, same episodes, optional worker processes)
# ----------------------------------------------------------------------------

_WORKER_CONTROLLERS: dict[tuple, Any] = {}


def _worker_init(threads: int) -> None:
    import os

    # Each worker process gets one intra-op thread (set before torch loads).
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(max(1, threads))
    import sys

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(max(1, threads))


def _task(args: tuple) -> EpisodeResult:
    scenario, planner, options, index, seed, visible, max_steps, record_plans = args
    key = (planner, repr(sorted(options.items())))
    ctrl = _WORKER_CONTROLLERS.get(key)
    if ctrl is None:
        ctrl = make_controller(planner, **options)
        _WORKER_CONTROLLERS[key] = ctrl
    return run_episode(
        scenario, ctrl, seed, index=index, visible=visible, max_steps=max_steps,
        record_plans=record_plans, planner_name=planner,
    )


def run_benchmark(
    scenario: Scenario,
    planners: Sequence[str],
    episodes: int,
    seed: int = 0,
    *,
    visible: Optional[bool] = None,
    max_steps: Optional[int] = None,
    workers: int = 1,
    planner_options: Optional[dict[str, Any]] = None,
    progress: Optional[Callable[[int, int], None]] = None,
    record_plans: bool = True,
    controllers: Optional[dict[str, Any]] = None,
) -> dict[str, list[EpisodeResult]]:
    """Run every planner on the same ``episodes`` seeded episodes.

    ``planner_options`` go to :func:`make_controller` (``sigp_overrides``,
    ``checkpoint``). Controllers are built first (in this process), so a
    planner that cannot be built stops the run before any episode. With
    ``workers > 1`` episodes run in ``spawn``-ed processes (one torch thread
    each). ``controllers`` may pass ready-made controller objects by name
    (serial runs only).
    """
    options = dict(planner_options or {})
    built = dict(controllers or {})
    for p in planners:
        if p not in built:
            built[p] = make_controller(p, **options)
    tasks = [
        (scenario, p, options, i, episode_seed(seed, i), visible, max_steps, record_plans)
        for i in range(episodes)
        for p in planners
    ]
    results: dict[str, list[Optional[EpisodeResult]]] = {p: [None] * episodes for p in planners}
    total = len(tasks)
    done = 0
    if progress:
        progress(0, total)
    if workers <= 1 or total <= 1:
        for t in tasks:
            _, p, _, i, s, _, _, _ = t
            results[p][i] = run_episode(
                scenario, built[p], s, index=i, visible=visible, max_steps=max_steps,
                record_plans=record_plans, planner_name=p,
            )
            done += 1
            if progress:
                progress(done, total)
    else:
        if controllers:
            raise ValueError("ready-made controllers cannot be sent to worker processes")
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(1,)) as pool:
            futs = {pool.submit(_task, t): (t[1], t[3]) for t in tasks}
            for f in as_completed(futs):
                p, i = futs[f]
                results[p][i] = f.result()
                done += 1
                if progress:
                    progress(done, total)
    return {p: [r for r in rs if r is not None] for p, rs in results.items()}


HUMAN_ROW = "human"


def human_results(results: dict[str, list[EpisodeResult]]) -> list[tuple[int, EpisodeMetrics]]:
    """The replaced person's metrics per episode index (replay runs; empty
    otherwise), from whichever planner ran that episode."""
    by_index: dict[int, EpisodeMetrics] = {}
    for rs in results.values():
        for r in rs:
            if r.human is not None:
                by_index.setdefault(r.index, r.human)
    return sorted(by_index.items())


def summarise(results: dict[str, list[EpisodeResult]], method: str = "t") -> dict[str, dict[str, Any]]:
    """Aggregate metrics per planner (see :func:`~sigp_torch.sim.metrics.aggregate`).

    Replay runs get one more row, ``human`` (:data:`HUMAN_ROW`, after the
    planners): the replaced people's own recorded walks on the same episodes
    (:func:`~sigp_torch.sim.replay.human_episode`; no planning time).
    """
    out = {
        p: aggregate([r.metrics for r in rs], plan_times=[r.plan_times for r in rs], method=method)
        for p, rs in results.items()
    }
    humans = human_results(results)
    if humans and HUMAN_ROW not in out:
        out[HUMAN_ROW] = aggregate([m for _, m in humans], plan_times=[np.zeros(0)], method=method)
    return out
