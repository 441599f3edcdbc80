"""Closed-loop harness: resampling, determinism, visibility, sensing, errors, smoke runs."""

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from sigp_torch.sim import controllers as C
from sigp_torch.sim.harness import episode_seed, resample_history, run_benchmark, run_episode, summarise
from sigp_torch.sim.scenarios import CircleCrossing, EpisodeLayout, load_scenario

SCENARIOS = ["circle_crossing", "circle_crossing_dense", "square_crossing", "corridor", "replay"]


# ----------------------------------------------------------------------------
# Resampling the fine log at the controller's dt
# ----------------------------------------------------------------------------


def test_resample_linear_between_sim_steps():
    # One agent at x = j for log entry j (times j * 0.25 s).
    K = 9
    log = np.zeros((K, 1, 2))
    log[:, 0, 0] = np.arange(K)
    vals, mask = resample_history(log, None, 0.25, 8, 0.4, 4)
    # query times 0.8, 1.2, 1.6, 2.0 s -> entries 3.2, 4.8, 6.4, 8
    np.testing.assert_allclose(vals[0, :, 0], [3.2, 4.8, 6.4, 8.0])
    assert mask.all()


def test_resample_with_dropped_entries_and_before_start():
    K = 9
    log = np.zeros((K, 1, 2))
    log[:, 0, 0] = np.arange(K)
    ok = np.ones((K, 1), bool)
    ok[5] = False  # 4.8 lies between 4 and 5, nearer 5 -> unmeasured
    vals, mask = resample_history(log, ok, 0.25, 8, 0.4, 4)
    assert mask[0].tolist() == [True, False, True, True]
    assert vals[0, 1, 0] == 0.0
    ok = np.ones((K, 1), bool)
    ok[4] = False  # 4.8: nearer entry 5 is measured -> 5
    vals, mask = resample_history(log, ok, 0.25, 8, 0.4, 4)
    assert mask[0].all() and vals[0, 1, 0] == pytest.approx(5.0)
    # At t = 0.5 s (entry 2): query -0.7, -0.3, 0.1, 0.5 s
    vals, mask = resample_history(log[:3], None, 0.25, 2, 0.4, 4)
    assert mask[0].tolist() == [False, False, True, True]
    np.testing.assert_allclose(vals[0, :, 0], [0.0, 0.0, 0.4, 2.0])
    vals, mask = resample_history(log[:3], None, 0.25, 2, 0.4, 4, pad_first=True)
    assert mask.all()
    np.testing.assert_allclose(vals[0, :, 0], [0.0, 0.0, 0.4, 2.0])  # padded with entry 0 (x = 0)


# ----------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------


class Spy:
    """Records observations; goes straight to the goal (or stands still)."""

    name = "spy"

    def __init__(self, dt=0.4, history=8, still=False, fail_at=None, bad_at=None):
        self.dt, self.history, self.still = dt, history, still
        self.fail_at, self.bad_at = fail_at, bad_at
        self.obs = []
        self.last_plan = None
        self.inner = C.StraightController()

    def reset(self, info):
        self.info = info
        self.obs = []
        self.inner.reset(info)

    def act(self, obs):
        self.obs.append(obs)
        k = len(self.obs) - 1
        if self.fail_at is not None and k == self.fail_at:
            raise RuntimeError("boom at step %d" % k)
        if self.bad_at is not None and k == self.bad_at:
            return np.array([np.nan, 0.0])
        self.last_plan = C.Plan(mean=np.tile(obs.robot_position, (3, 1)), var=np.full(3, 0.01), dt=0.4)
        return np.zeros(2) if self.still else self.inner.act(obs)


@dataclass(frozen=True)
class OneWalker(CircleCrossing):
    """A fixed layout: one person walking from (-3, 0.1) to (3, 0.1) through the
    robot's start (0, 0); the robot's goal is far away."""

    kind: ClassVar[str] = "circle_crossing"

    def sample(self, rng):
        return EpisodeLayout(
            robot_start=np.array([0.0, 0.0]),
            robot_goal=np.array([0.0, 20.0]),
            human_starts=np.array([[-3.0, 0.1]]),
            human_goals=np.array([[3.0, 0.1]]),
            human_radii=np.array([0.3]),
            human_pref_speeds=np.array([1.0]),
            time_limit=self.time_limit,
        )


def _one_walker(**kw):
    return OneWalker(name="one_walker", time_limit=10.0, num_humans=1, **kw)


# ----------------------------------------------------------------------------
# Behaviour
# ----------------------------------------------------------------------------


def test_visible_humans_avoid_the_robot_invisible_do_not():
    inv = run_episode(_one_walker(), Spy(still=True), 0, visible=False)
    vis = run_episode(_one_walker(), Spy(still=True), 0, visible=True)
    assert inv.status == "collision"
    assert vis.status == "timeout" and vis.metrics.min_gap > 0
    # the walker got past the standing robot
    assert vis.humans_pos[-1, 0, 0] > 2.0
    assert np.allclose(vis.robot_pos, 0.0)


def test_observation_contents_and_padding():
    spy = Spy(dt=0.4, history=8)
    s = load_scenario("circle_crossing")
    r = run_episode(s, spy, 5, max_steps=12)
    o0 = spy.obs[0]
    assert o0.robot_history.shape == (8, 2)
    np.testing.assert_allclose(o0.robot_history, np.tile(r.robot_pos[0], (8, 1)))  # padded
    assert o0.peds_history.shape == (5, 8, 2) and o0.peds_mask.shape == (5, 8)
    assert o0.peds_mask[:, -1].all() and not o0.peds_mask[:, :-1].any()  # only "now" exists
    assert np.all(o0.peds_history[~o0.peds_mask] == 0.0)
    # humans' goals are never part of the observation
    names = {f.name for f in dataclasses.fields(o0)}
    assert not any("goal" in n and "robot" not in n for n in names)
    # after 12 steps (3 s) at sim dt 0.25 the last 8 samples at 0.4 s reach back 2.8 s
    o = spy.obs[-1]
    k = len(spy.obs) - 1
    t = k * 0.25 - np.arange(7, -1, -1) * 0.4
    exp_x = np.interp(t, np.arange(k + 1) * 0.25, r.robot_pos[: k + 1, 0])
    np.testing.assert_allclose(o.robot_history[:, 0], exp_x, atol=1e-12)
    np.testing.assert_allclose(o.peds_history[:, -1], r.humans_pos[k], atol=1e-12)


def test_noise_and_dropped_observations_are_masked_never_nan():
    s = load_scenario("circle_crossing", {"observation.noise_std": 0.1, "observation.drop_prob": 0.4})
    spy = Spy()
    r = run_episode(s, spy, 3, max_steps=30)
    masks = np.concatenate([o.peds_mask.ravel() for o in spy.obs[5:]])
    assert 0.4 < 1 - masks.mean() < 0.85  # dropped + (interpolation needs both neighbours)
    for o in spy.obs:
        assert np.all(np.isfinite(o.peds_history))
        assert np.all(o.peds_history[~o.peds_mask] == 0.0)
    # the measurements are noisy, the ground truth is not: straight ignores people,
    # so the world is the same as without noise
    clean = run_episode(load_scenario("circle_crossing"), Spy(), 3, max_steps=30)
    np.testing.assert_array_equal(r.humans_pos, clean.humans_pos)
    o = spy.obs[-1]
    k = len(spy.obs) - 1
    seen = o.peds_mask[:, -1]
    err = o.peds_history[seen, -1] - r.humans_pos[k, o.peds_ids[seen]]
    assert 0 < np.abs(err).max() < 0.6


def test_sensor_range_limits_people():
    s = load_scenario("circle_crossing", {"observation.sensor_range": 0.5})
    spy = Spy()
    run_episode(s, spy, 0, max_steps=3)
    assert spy.obs[0].peds_history.shape[0] == 0


def test_controller_errors_are_recorded_and_the_run_goes_on():
    s = load_scenario("circle_crossing")
    r = run_episode(s, Spy(fail_at=3), 0)
    assert r.status == "error" and "boom at step 3" in r.error and r.steps == 3
    assert r.metrics.error and not r.metrics.timeout
    r = run_episode(s, Spy(bad_at=1), 0)
    assert r.status == "error" and "invalid velocity" in r.error
    res = run_benchmark(s, ["straight"], 2, controllers={"straight": Spy(fail_at=2)})
    assert [x.status for x in res["straight"]] == ["error", "error"]
    assert summarise(res)["straight"]["error_count"] == 2


def test_determinism_and_same_episodes_across_planners():
    s = load_scenario("circle_crossing")
    a = run_benchmark(s, ["orca", "straight"], 3, seed=11)
    b = run_benchmark(s, ["orca", "straight"], 3, seed=11)
    for p in a:
        for x, y in zip(a[p], b[p]):
            np.testing.assert_array_equal(x.robot_pos, y.robot_pos)
            np.testing.assert_array_equal(x.humans_pos, y.humans_pos)
            assert x.status == y.status
    for x, y in zip(a["orca"], a["straight"]):  # same seeded layout for both planners
        np.testing.assert_array_equal(x.humans_pos[0], y.humans_pos[0])
        assert x.seed == y.seed
    c = run_benchmark(s, ["orca"], 3, seed=12)
    assert not np.array_equal(a["orca"][0].humans_pos[0], c["orca"][0].humans_pos[0])
    assert episode_seed(0, 1) != episode_seed(1, 0)


def test_workers_give_the_same_results():
    s = load_scenario("circle_crossing")
    serial = run_benchmark(s, ["orca"], 2, seed=4, max_steps=20)
    par = run_benchmark(s, ["orca"], 2, seed=4, max_steps=20, workers=2)
    for x, y in zip(serial["orca"], par["orca"]):
        np.testing.assert_array_equal(x.robot_pos, y.robot_pos)


def test_plan_snapshots_recorded():
    r = run_episode(load_scenario("circle_crossing"), Spy(), 0, max_steps=5)
    assert len(r.plans) == 5 and r.plans[0].mean.shape == (3, 2)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("planner", ["straight", "orca"])
def test_smoke_every_scenario_with_baselines(scenario, planner):
    s = load_scenario(scenario)
    if scenario == "replay":
        from pathlib import Path

        if not Path(s.resolved_data_dir).is_dir():
            pytest.skip("ETH/UCY data not available")
    res = run_benchmark(s, [planner], 1, seed=0, max_steps=8)
    r = res[planner][0]
    assert r.status in ("success", "collision", "timeout"), r.error
    assert r.robot_pos.shape[0] <= 9 and np.all(np.isfinite(r.robot_pos))
    assert np.all(np.linalg.norm(np.diff(r.robot_pos, axis=0), axis=1) <= s.robot.max_speed * s.dt + 1e-9)


def test_replay_humans_follow_their_tracks(tmp_path):
    from test_sim_scenarios import _write_scene  # noqa: PLC0415

    _write_scene(tmp_path)
    s = load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 6.0, "min_path_length": 10.0})
    r = run_episode(s, Spy(), 0, max_steps=12)
    # ped 2 stands at (5, 3) until frame 100 (4 s); ped 3 appears at 2 s at (30, -2)
    i2 = 0
    assert np.allclose(r.humans_pos[:, i2], [5.0, 3.0])
    assert r.humans_present[:8, 1].tolist() == [False] * 8 and r.humans_present[8:, 1].all()
    np.testing.assert_allclose(r.humans_pos[8, 1], [30.0, -2.0])
    # 2.25 s: 0.625 of a 0.4 s frame after 2.0 s... the track moves -0.5 m per frame
    np.testing.assert_allclose(r.humans_pos[9, 1], [30.0 - 0.5 * 0.625, -2.0])
    np.testing.assert_allclose(r.robot_pos[0], [0.0, 0.0])


def _sigp_available():
    try:
        import sigp_torch

        return hasattr(sigp_torch, "SIGPPlanner") and hasattr(sigp_torch, "SIGPConfig")
    except Exception:
        return False


@pytest.mark.skipif(not _sigp_available(), reason="sigp_torch.SIGPPlanner not available")
@pytest.mark.parametrize("planner", ["sigp", "sigp-paper", "predict-then-act"])
def test_smoke_sigp_planners(planner):
    s = load_scenario("circle_crossing")
    res = run_benchmark(s, [planner], 1, seed=0, max_steps=6)
    r = res[planner][0]
    assert r.status in ("success", "collision", "timeout"), r.error
    assert r.plans and r.plans[0].mean.ndim == 2 and r.plans[0].var is not None
    assert np.isfinite(r.metrics.plan_time_median)
    ctrl = C.make_controller(planner)
    ctrl.reset(C.EpisodeInfo("x", 0, 0.25, 10.0, np.zeros(2), np.ones(2), 0.3, 1.0, 1.0, 0.3, 0.3))
    if planner == "sigp-paper":
        assert (ctrl.config.overlap, ctrl.config.selection) == ("paper-joint", "sampled")
        assert ctrl.config.interaction_weight == 1.0
    if planner == "predict-then-act":
        assert ctrl.config.ped_intents == ((1.0, 0.0),) and ctrl.config.ped_flex_scales == (0.3,)
        assert ctrl.config.num_ped_bases == 1


@pytest.mark.skipif(not _sigp_available(), reason="sigp_torch.SIGPPlanner not available")
def test_sampled_selection_does_not_depend_on_earlier_episodes():
    # sigp-paper samples joint bases: episode 1 must be the same whether or not
    # episode 0 ran before it in the same process (worker scheduling).
    s = load_scenario("circle_crossing")
    a = run_benchmark(s, ["sigp-paper"], 2, seed=3, max_steps=5)
    b = run_episode(s, C.make_controller("sigp-paper"), episode_seed(3, 1), index=1, max_steps=5)
    np.testing.assert_array_equal(a["sigp-paper"][1].robot_pos, b.robot_pos)


@pytest.mark.skipif(not _sigp_available(), reason="sigp_torch.SIGPPlanner not available")
def test_sigp_on_replay_smoke():
    s = load_scenario("replay")
    from pathlib import Path

    if not Path(s.resolved_data_dir).is_dir():
        pytest.skip("ETH/UCY data not available")
    r = run_benchmark(s, ["sigp"], 1, seed=0, max_steps=5)["sigp"][0]
    assert r.status in ("success", "collision", "timeout"), r.error


def test_unknown_planner_lists_valid_names():
    with pytest.raises(ValueError, match="predict-then-act"):
        C.make_controller("teleport")
