"""The gymnasium environments (sigp_torch.sim.gym_env) against the simulator's
own episodes (run_episode / run_benchmark, i.e. ``sigp simulate``)."""

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from sigp_torch.sim import episode_seed, load_scenario, make_controller, run_episode, scenario_names  # noqa: E402
from sigp_torch.sim import gym_env as G  # noqa: E402
from sigp_torch.sim.harness import run_benchmark  # noqa: E402

IDS = G.register_envs()


def _drive(env, controller, seed):
    """One episode of ``env`` with ``controller`` as the policy; returns the
    per-step transitions, the reset observation and the last step's info."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    assert info["episode_seed"] == seed and info["status"] == "running"
    controller.reset(base.episode_info)
    steps = []
    for _ in range(base.runner.max_steps + 1):  # one more than an episode can last
        action = controller.act(base.controller_observation(controller.dt, controller.history))
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            return steps, info
    raise AssertionError("the episode neither terminated nor truncated within its step limit")


def _same_metrics(info_metrics, ref):
    for k, v in ref.metrics.to_dict().items():
        if k.startswith("plan_time"):
            continue  # wall-clock times of the controller; the environment does not time the policy
        got = info_metrics[k]
        if isinstance(v, float) and math.isnan(v):
            assert math.isnan(got), k
        else:
            assert got == v, k


# ----------------------------------------------------------------------------
# Registration
# ----------------------------------------------------------------------------


def test_one_id_per_scenario_and_idempotent_registration():
    names = scenario_names()
    assert IDS == [G.env_id(n) for n in names]
    assert G.env_id("circle_crossing") == "sigp/CircleCrossing-v0"
    assert G.env_id("social_force_crossing") == "sigp/SocialForceCrossing-v0"
    assert G.env_id("replay") == "sigp/Replay-v0"
    for eid, name in zip(IDS, names):
        spec = gym.spec(eid)
        assert spec.kwargs == {"scenario": name} and spec.entry_point == G.ENTRY_POINT
    before = {eid: gym.spec(eid) for eid in IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn "Overriding environment"
        assert G.register_envs() == IDS
    assert all(gym.spec(eid) is before[eid] for eid in IDS)


def test_module_prefixed_id_imports_the_registrations():
    env = gym.make("sigp_torch.sim.gym_env:sigp/CircleCrossing-v0", max_steps=2)
    assert env.unwrapped.scenario.name == "circle_crossing"


@pytest.mark.parametrize("eid", IDS)
def test_check_env(eid):
    env = gym.make(eid, max_steps=3, render_mode="rgb_array", render_size=(64, 48))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    msgs = [str(w.message) for w in caught if "gymnasium" in (w.filename or "") or "WARN" in str(w.message)]
    assert not msgs, msgs


# ----------------------------------------------------------------------------
# Same episodes as the simulator
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["circle_crossing", "social_force_crossing", "replay"])
def test_sigp_policy_reproduces_run_episode(scenario):
    seed = episode_seed(0, 1)
    ref = run_episode(load_scenario(scenario), make_controller("sigp"), seed)
    env = gym.make(G.env_id(scenario))
    steps, info = _drive(env, make_controller("sigp"), seed)
    assert len(steps) == ref.steps > 0
    assert info["status"] == ref.status and info["step"] == ref.steps
    terminated, truncated = steps[-1][2], steps[-1][3]
    assert terminated == (ref.status in ("success", "collision"))
    assert truncated == (ref.status == "timeout")
    assert not any(t or u for _, _, t, u in steps[:-1])
    got = np.array([s[0]["robot_position"] for s in steps])
    np.testing.assert_allclose(got, ref.robot_pos[1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose([s[0]["robot_velocity"] for s in steps], ref.robot_vel[1:], rtol=0, atol=1e-9)
    res = env.unwrapped.result
    np.testing.assert_allclose(res.robot_pos, ref.robot_pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.humans_pos, ref.humans_pos, rtol=0, atol=1e-9)
    _same_metrics(info["metrics"], ref)
    assert info["unwinnable"] == ref.unwinnable and info["is_success"] == (ref.status == "success")
    # the reward: progress to the goal plus the documented end bonus
    d0 = float(np.linalg.norm(ref.robot_pos[0] - ref.goal))
    d1 = float(np.linalg.norm(ref.robot_pos[-1] - ref.goal))
    bonus = {"success": 1.0, "collision": -1.0}.get(ref.status, 0.0)
    assert sum(s[1] for s in steps) == pytest.approx(d0 - d1 + bonus, abs=1e-9)


def test_episodes_of_a_benchmark_run_are_reset_seeds():
    """``sigp simulate --seed 7``'s episodes (run_benchmark) are env.reset(seed=episode_seed(7, i))."""
    scn = load_scenario("circle_crossing")
    runs = run_benchmark(scn, ["sigp", "orca"], 2, seed=7, max_steps=12)
    env = gym.make("sigp/CircleCrossing-v0", max_steps=12)
    for planner, results in runs.items():
        for r in results:
            steps, info = _drive(env, make_controller(planner), episode_seed(7, r.index))
            assert info["status"] == r.status and len(steps) == r.steps
            np.testing.assert_allclose(env.unwrapped.result.robot_pos, r.robot_pos, rtol=0, atol=1e-9)


def test_collision_terminates_with_the_penalty():
    scn = load_scenario("circle_crossing_dense")
    seed = episode_seed(0, 2)
    ref = run_episode(scn, make_controller("straight"), seed)
    assert ref.status == "collision"
    env = gym.make("sigp/CircleCrossingDense-v0")
    steps, info = _drive(env, make_controller("straight"), seed)
    assert len(steps) == ref.steps and steps[-1][2] and not steps[-1][3]
    assert info["status"] == "collision" and info["metrics"]["collision"] and not info["is_success"]
    np.testing.assert_array_equal(env.unwrapped.result.robot_pos, ref.robot_pos)
    progress = np.linalg.norm(ref.robot_pos[-2] - ref.goal) - np.linalg.norm(ref.robot_pos[-1] - ref.goal)
    assert steps[-1][1] == pytest.approx(progress - 1.0, abs=1e-12)


def test_max_steps_truncates_like_run_episode():
    scn = load_scenario("corridor")
    seed = episode_seed(3, 0)
    ref = run_episode(scn, make_controller("straight"), seed, max_steps=5)
    assert ref.status == "timeout" and ref.steps == 5
    env = gym.make("sigp/Corridor-v0", max_steps=5)
    steps, info = _drive(env, make_controller("straight"), seed)
    assert len(steps) == 5 and steps[-1][3] and not steps[-1][2] and info["status"] == "timeout"
    np.testing.assert_array_equal(env.unwrapped.result.robot_pos, ref.robot_pos)
    # stepping on after the end: same observation and flags, no motion, no reward
    obs, reward, terminated, truncated, info2 = env.step(np.ones(2))
    assert (reward, terminated, truncated, info2["step"]) == (0.0, False, True, 5)
    np.testing.assert_array_equal(obs["robot_position"], steps[-1][0]["robot_position"])


def test_episode_over_at_the_start():
    over = {"robot.goal": [0.0, -4.0]}  # the circle's robot starts at (0, -4): already at its goal
    ref = run_episode(load_scenario("circle_crossing", over), make_controller("straight"), 11)
    assert ref.status == "success" and ref.steps == 0
    env = gym.make("sigp/CircleCrossing-v0", overrides=over)
    obs, info = env.reset(seed=11)
    assert info["status"] == "success" and info["metrics"]["success"]
    obs2, reward, terminated, truncated, _ = env.step(np.array([1.0, 0.0]))
    assert (reward, terminated, truncated) == (0.0, True, False)
    np.testing.assert_array_equal(obs2["robot_position"], ref.robot_pos[0])


# ----------------------------------------------------------------------------
# Observation, action, seeds, rendering
# ----------------------------------------------------------------------------


def test_observation_is_the_sensed_crowd():
    # noise, drops and a sensor range: the observation holds the measurements, masked
    over = {"observation.noise_std": 0.05, "observation.drop_prob": 0.3, "observation.sensor_range": 3.0}
    env = gym.make("sigp/CircleCrossing-v0", overrides=over, max_steps=30)
    seed = episode_seed(0, 4)
    obs_list = [env.reset(seed=seed)[0]]
    for _ in range(30):
        obs, _, t, u, _ = env.step(np.array([0.2, 0.6]))
        obs_list.append(obs)
        if t or u:
            break
    r = env.unwrapped.runner
    dt = r.dt
    for k, obs in enumerate(obs_list):
        assert obs in env.observation_space
        assert all(obs[key].dtype == env.observation_space[key].dtype for key in obs)
        truth = r.humans_pos[k]
        mask = obs["people_mask"].astype(bool)
        dist = np.linalg.norm(truth - r.robot_pos[k], axis=1)
        assert not mask[dist > 3.0].any()  # beyond the sensor's range: never measured
        err = obs["people_position"][mask] - truth[mask]
        assert np.abs(err).max(initial=0.0) < 0.05 * 6  # measured with the configured noise
        assert np.all(obs["people_position"][~mask] == 0.0)
        vm = obs["people_velocity_mask"].astype(bool)
        if k == 0:
            assert not vm.any()
        else:
            prev = obs_list[k - 1]
            assert np.array_equal(vm, mask & prev["people_mask"].astype(bool))
            fd = (obs["people_position"] - prev["people_position"]) / dt
            np.testing.assert_allclose(obs["people_velocity"][vm], fd[vm], atol=1e-12)
            assert np.all(obs["people_velocity"][~vm] == 0.0)
    assert 0 < np.mean([o["people_mask"].mean() for o in obs_list]) < 1


def test_replay_slots_hold_the_nearest_measured_people():
    env = gym.make("sigp/Replay-v0", max_people=3, max_steps=8)
    assert env.observation_space["people_position"].shape == (3, 2)
    seed = episode_seed(0, 2)
    obs, info = env.reset(seed=seed)
    r = env.unwrapped.runner
    assert r.num_humans > 3
    for _ in range(8):
        k = r.k
        present = np.flatnonzero(r.present[k])
        d = np.linalg.norm(r.humans_pos[k, present] - r.robot_pos[k], axis=1)
        want = np.sort(present[np.argsort(d, kind="stable")[:3]])
        ids = info["people_ids"]
        assert list(ids[ids >= 0]) == list(want)
        np.testing.assert_allclose(obs["people_position"][: len(want)], r.humans_pos[k, want], atol=1e-12)
        obs, _, t, u, info = env.step(np.zeros(2))
        if t or u:
            break
    default = gym.make("sigp/Replay-v0")
    assert default.observation_space["people_mask"].n == G.REPLAY_MAX_PEOPLE


def test_action_is_speed_limited_like_the_simulator():
    env = gym.make("sigp/CircleCrossing-v0")
    obs0, _ = env.reset(seed=5)
    vmax = env.unwrapped.scenario.robot.max_speed
    dt = env.unwrapped.scenario.dt
    obs, *_ = env.step(np.array([3.0, 4.0]))  # speed 5: scaled to vmax along (0.6, 0.8)
    np.testing.assert_allclose(obs["robot_velocity"], [0.6 * vmax, 0.8 * vmax], rtol=1e-15)
    np.testing.assert_allclose(obs["robot_position"], obs0["robot_position"] + np.array([0.6, 0.8]) * vmax * dt)
    obs2, *_ = env.step([0.1, -0.2])  # below the limit: as given (a list is fine)
    np.testing.assert_array_equal(obs2["robot_velocity"], [0.1, -0.2])


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 2)), np.array(0.5), [np.nan, 0.0],
                                    np.array([0.0, np.inf]), "fast"])
def test_bad_action_is_a_one_line_value_error(action):
    env = gym.make("sigp/CircleCrossing-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError) as exc:
        env.step(action)
    msg = str(exc.value)
    assert msg.startswith("action") and "\n" not in msg
    assert env.unwrapped.runner.k == 0  # nothing moved


def test_bad_constructor_arguments():
    for kw, word in (({"max_people": 0}, "max_people"), ({"max_steps": -1}, "max_steps"),
                     ({"render_mode": "ansi"}, "render_mode")):
        with pytest.raises(ValueError, match=word):
            G.CrowdNavEnv("circle_crossing", **kw)
    with pytest.raises(ValueError, match="options"):
        G.CrowdNavEnv("circle_crossing").reset(seed=0, options={"x": 1})


def test_seeds_reproduce_and_unseeded_resets_follow_np_random():
    env = gym.make("sigp/SquareCrossing-v0")
    o1, i1 = env.reset(seed=42)
    o2, i2 = env.reset()
    o3, _ = env.reset(seed=42)
    o4, i4 = env.reset()
    assert i1["episode_seed"] == 42 and i2["episode_seed"] == i4["episode_seed"] != 42
    for a, b in ((o1, o3), (o2, o4)):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    ref = run_episode(load_scenario("square_crossing"), make_controller("straight"), i2["episode_seed"], max_steps=0)
    np.testing.assert_array_equal(o2["people_position"], ref.humans_pos[0])


def test_render_rgb_array():
    env = gym.make("sigp/SocialForceCrossing-v0", render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=1)
    first = env.render()
    for _ in range(4):
        env.step(np.array([0.5, 0.0]))
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 1 and not np.array_equal(img, first)  # something drawn, and it moved
    quiet = gym.make("sigp/SocialForceCrossing-v0")
    quiet.reset(seed=1)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.unwrapped.render() is None


def test_runner_rejects_bad_commands_and_steps_past_the_end():
    from sigp_torch.sim.episode import EpisodeRunner

    runner = EpisodeRunner(load_scenario("circle_crossing"), 3, max_steps=1)
    for bad in (np.zeros(3), [np.nan, 0.0], "x"):
        with pytest.raises(ValueError, match="^command"):
            runner.step(bad)
    assert runner.k == 0 and not runner.done
    assert runner.step([0.0, 1.0]) and runner.done and runner.result().status == "timeout"
    with pytest.raises(RuntimeError, match="over"):
        runner.step([0.0, 1.0])


def test_unicycle_profile_env_takes_v_omega_and_passes_check_env():
    import math

    from gymnasium.utils.env_checker import check_env

    from sigp_torch.sim.gym_env import CrowdNavEnv

    env = CrowdNavEnv("circle_crossing", robot="differential_drive", max_steps=20)
    check_env(env, skip_render_check=True)
    assert env.action_space.low.tolist() == [0.0, -1.5] and env.action_space.high.tolist() == [0.8, 1.5]
    obs, _ = env.reset(seed=3)
    h0 = float(obs["robot_heading"][0])
    p0 = obs["robot_position"].copy()
    obs, *_ = env.step([0.5, 1.0])  # from rest: 0.5 m/s is capped at max_acceleration * dt; turn 1 rad/s
    dt = env.scenario.dt
    lin = min(0.5, 1.0 * dt)
    want = p0 + (lin / 1.0) * np.array([math.sin(h0 + dt) - math.sin(h0), math.cos(h0) - math.cos(h0 + dt)])
    np.testing.assert_allclose(obs["robot_position"], want, atol=1e-12)
    assert float(obs["robot_heading"][0]) == pytest.approx(h0 + 1.0 * dt)
    obs, *_ = env.step([5.0, -9.0])  # clipped to the profile: omega to -1.5 rad/s, v by the acceleration
    assert float(obs["robot_heading"][0]) == pytest.approx(h0 + 1.0 * dt - 1.5 * dt)
    speed = float(np.hypot(*obs["robot_velocity"]))  # the mean velocity over the arc: at most 2 a dt
    assert lin < speed <= 2 * 1.0 * dt + 1e-9
