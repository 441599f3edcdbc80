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

The simulator side of these steps (the observation, the speed limit, crowd,
robot, sensor and the end) is :class:`~sigp_torch.sim.episode.EpisodeRunner`,
one step at a time: :func:`run_episode` drives it with a controller, the
gymnasium environment (:mod:`~sigp_torch.sim.gym_env`) with the agent's actions.
"""

from __future__ import annotations

import time
import traceback
from typing import Any, Callable, Optional, Sequence

import numpy as np

from .controllers import Plan, make_controller
from .episode import EpisodeResult, EpisodeRunner, PlanSnapshot
from .metrics import EpisodeMetrics, aggregate
from ..resample import resample_history  # noqa: F401  (re-exported: sim.resample_history)
from .scenario_base import Scenario
from .seeding import episode_seed

__all__ = [
    "EpisodeResult",
    "PlanSnapshot",
    "episode_seed",
    "resample_history",
    "run_episode",
    "run_benchmark",
    "BenchmarkInterrupted",
    "summarise",
    "human_results",
    "HUMAN_ROW",
]


# ----------------------------------------------------------------------------
# Episodes (the step-wise simulator is :class:`.episode.EpisodeRunner`)
# ----------------------------------------------------------------------------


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
    runner = EpisodeRunner(scenario, seed, visible=visible, max_steps=max_steps)
    name = planner_name or getattr(controller, "name", type(controller).__name__)
    plan_times = np.zeros(runner.max_steps)
    plans: list[PlanSnapshot] = []
    error: Optional[str] = None
    tb: Optional[str] = None
    try:
        controller.reset(runner.info)
        c_dt = getattr(controller, "dt", None) or runner.dt
        m = max(1, int(getattr(controller, "history", 1) or 1))
    except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
        error, tb = f"{type(exc).__name__}: {exc}", traceback.format_exc()
    if error is None:
        while not runner.done:
            k = runner.k
            obs = runner.observation(c_dt, m)
            t0 = time.perf_counter()
            try:
                v = np.asarray(controller.act(obs), float).reshape(-1)
                if v.shape != (2,) or not np.all(np.isfinite(v)):
                    raise ValueError(f"controller returned an invalid velocity {v!r}")
            except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
                plan_times[k] = time.perf_counter() - t0
                error, tb = f"{type(exc).__name__}: {exc}", traceback.format_exc()
                break
            plan_times[k] = time.perf_counter() - t0
            if record_plans:
                lp = getattr(controller, "last_plan", None)
                if isinstance(lp, Plan):
                    plans.append(PlanSnapshot(k, k * runner.dt, np.asarray(lp.mean, float),
                                              None if lp.var is None else np.asarray(lp.var, float), lp.dt))
            runner.step(v)
    return runner.result(name, index=index, error=error, traceback=tb, plan_times=plan_times, plans=plans)


# ----------------------------------------------------------------------------
# Benchmarks (several planners, same episodes, optional worker processes)
# ----------------------------------------------------------------------------

_WORKER_CONTROLLERS: dict[tuple, Any] = {}


class BenchmarkInterrupted(KeyboardInterrupt):
    """:func:`run_benchmark` was stopped by a ``KeyboardInterrupt`` (Ctrl-C,
    or a signal handler raising one: ``signum`` is taken from that exception
    when it has the attribute, else SIGINT). The worker processes are gone by
    the time it is raised. ``results`` holds the finished episodes (planner ->
    results sorted by index, as :func:`run_benchmark` returns them; the
    episodes that were running are dropped), ``done`` / ``total`` count the
    (planner, episode) runs and ``episodes`` is the number requested."""

    def __init__(self, results: dict, done: int, total: int, episodes: int, signum: int) -> None:
        super().__init__(f"stopped after {done} of {total} episode runs")
        self.results, self.done, self.total, self.episodes, self.signum = results, done, total, episodes, signum


def _worker_init(threads: int) -> None:
    import os
    import signal

    # Ctrl-C reaches the whole process group: the parent stops the run and ends
    # the workers (run_benchmark), so workers ignore SIGINT (SIGTERM keeps its
    # default action). They start with SIGINT blocked (inherited, see
    # _submit_all), so no Ctrl-C lands while they start up either.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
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


def _submit_all(pool: Any, tasks: list) -> dict:
    """Submit every task; SIGINT stays blocked (not lost: it is delivered
    after) while the pool spawns its workers, which inherit the mask."""
    import signal
    import threading

    block = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if block:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        return {pool.submit(_task, t): (t[1], t[3]) for t in tasks}
    finally:
        if block:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _stop_pool(pool: Any, futs: dict) -> None:
    """Cancel what is queued and end the worker processes now (SIGTERM, then
    SIGKILL after 5 s); the running episodes are lost."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for f in futs:
        f.cancel()
    for proc in procs:
        try:
            proc.terminate()
        except (OSError, ValueError):  # already gone / closed
            pass
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + 5.0
    for proc in procs:
        try:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        except (OSError, ValueError):
            pass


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
    ``checkpoint``, ``peds_radius``). Controllers are built first (in this process), so a
    planner that cannot be built stops the run before any episode. With
    ``workers > 1`` episodes run in ``spawn``-ed processes (one torch thread
    each). ``controllers`` may pass ready-made controller objects by name
    (serial runs only).

    A ``KeyboardInterrupt`` (Ctrl-C; ``sigp simulate`` raises one for SIGTERM
    too) stops the run at once: queued episodes are cancelled, the workers
    are ended (an exception from an episode does the same) and
    :class:`BenchmarkInterrupted` is raised with the finished episodes.
    """
    import signal

    results: dict[str, list[Optional[EpisodeResult]]] = {p: [None] * episodes for p in planners}
    total = len(planners) * episodes

    def finished() -> dict[str, list[EpisodeResult]]:
        return {p: [r for r in rs if r is not None] for p, rs in results.items()}

    try:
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
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                       initargs=(1,))
            futs: dict = {}
            try:
                futs = _submit_all(pool, tasks)
                for f in as_completed(futs):
                    p, i = futs[f]
                    results[p][i] = f.result()
                    done += 1
                    if progress:
                        progress(done, total)
                pool.shutdown(wait=True)
            except BaseException:
                _stop_pool(pool, futs)
                raise
    except BenchmarkInterrupted:
        raise
    except KeyboardInterrupt as exc:
        out = finished()
        raise BenchmarkInterrupted(out, sum(map(len, out.values())), total, episodes,
                                   int(getattr(exc, "signum", signal.SIGINT))) from None
    return finished()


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
