"""CrowdNav++ scenario: sampled attributes, goal changes, the 5 m sensor range
as a mask, reproducibility, smoke runs through the harness."""

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from sigp_torch.sim import controllers as C
from sigp_torch.sim.crowds import GoalChangingCrowd
from sigp_torch.sim.harness import run_benchmark, run_episode
from sigp_torch.sim.scenarios import BUILTIN_SCENARIOS, EpisodeLayout, Scenario, load_scenario, scenario_from_dict
from sigp_torch.sim.scenarios_reactive import CrowdNavPP


class Spy:
    """Stands still (or goes straight) and records what it sees."""

    name = "spy"

    def __init__(self, dt=None, history=4, still=True):
        self.dt, self.history, self.still = dt, history, still
        self.obs = []
        self.last_plan = None
        self.inner = C.StraightController()

    def reset(self, info):
        self.obs = []
        self.inner.reset(info)

    def act(self, obs):
        self.obs.append(obs)
        return np.zeros(2) if self.still else self.inner.act(obs)


def test_yaml_equals_builtin_and_documented_values():
    s = load_scenario("crowdnav_pp")
    assert isinstance(s, CrowdNavPP)
    assert s == scenario_from_dict(BUILTIN_SCENARIOS["crowdnav_pp"], name="crowdnav_pp")
    assert (s.num_humans, s.arena_size, s.time_limit, s.dt) == (20, 6.0, 50.0, 0.25)
    assert s.observation.sensor_range == 5.0 and not s.visible
    assert s.circle_radius == pytest.approx(6 * math.sqrt(2))
    assert s.human_radius_range == (0.3, 0.5) and s.human_pref_speed_range == (0.5, 1.5)


def test_sampled_attributes_are_within_their_ranges():
    s = load_scenario("crowdnav_pp")
    all_r, all_v = [], []
    for seed in range(30):
        lay = s.sample(np.random.default_rng(seed))
        r, v, st = lay.human_radii, lay.human_pref_speeds, lay.human_starts
        assert st.shape == (20, 2) and r.shape == (20,) and v.shape == (20,)
        assert np.all((r >= 0.3) & (r <= 0.5)) and np.all((v >= 0.5) & (v <= 1.5))
        all_r.append(r)
        all_v.append(v)
        # robot: start and goal in the 12 m x 12 m arena, at least 8 m apart
        assert np.all(np.abs(lay.robot_start) <= 6.0) and np.all(np.abs(lay.robot_goal) <= 6.0)
        assert np.hypot(*(lay.robot_start - lay.robot_goal)) >= 8.0
        # humans: on the circle up to a jitter of +-v/2 per coordinate, goal at the antipode
        dev = np.abs(np.linalg.norm(st, axis=1) - s.circle_radius)
        assert np.all(dev <= v / 2 * math.sqrt(2) + 1e-9)
        np.testing.assert_array_equal(lay.human_goals, -st)
        # clearances: radius sum + 0.25 m to the robot's start/goal and to the
        # starts and goals of the humans placed before
        for i in range(20):
            for q in (lay.robot_start, lay.robot_goal):
                assert np.hypot(*(st[i] - q)) >= r[i] + 0.3 + 0.25 - 1e-9
            for j in range(i):
                need = r[i] + r[j] + 0.25
                assert np.hypot(*(st[i] - st[j])) >= need - 1e-9
                assert np.hypot(*(st[i] + st[j])) >= need - 1e-9  # i's start vs j's goal
    all_r, all_v = np.concatenate(all_r), np.concatenate(all_v)
    # uniform: both ends of the ranges are visited
    assert all_r.min() < 0.32 and all_r.max() > 0.48 and all_v.min() < 0.55 and all_v.max() > 1.45


def test_goal_changes_happen_during_an_episode():
    s = load_scenario("crowdnav_pp")
    r = run_episode(s, Spy(), 3, max_steps=100)  # a robot that stands still for 25 s
    assert r.steps == 100 or r.status == "collision"
    assert r.info["goal_changes"] > 0
    # and directly: the crowd's record of who changed when
    lay = s.sample(np.random.default_rng(0))
    crowd = s.make_crowd(lay, False, np.random.default_rng(1))
    goals0 = crowd.goals.copy()
    z = np.zeros(2)
    for k in range(101):
        crowd.step(k, lay.robot_start, z, z)
    random_steps = {k for k, _, why in crowd.changes if why == "random"}
    assert random_steps and random_steps <= {20, 40, 60, 80, 100}  # every 5 s at 0.25 s steps
    n_random = sum(why == "random" for _, _, why in crowd.changes)
    assert 25 <= n_random <= 75  # 5 rounds x 20 humans x 0.5 = 50 expected
    changed = sorted({i for _, i, _ in crowd.changes})
    assert not np.allclose(crowd.goals[changed], goals0[changed])
    np.testing.assert_array_equal(lay.human_goals, -lay.human_starts)  # the layout is untouched
    # new goals lie on the circle up to the +-v/2 jitter
    dev = np.abs(np.linalg.norm(crowd.goals[changed], axis=1) - s.circle_radius)
    assert np.all(dev <= lay.human_pref_speeds[changed] / 2 * math.sqrt(2) + 1e-9)


class _StubCrowd:
    def __init__(self, pos, goals):
        self.pos, self.goals = np.asarray(pos, float), np.asarray(goals, float)

    def positions(self, k):
        return self.pos, np.ones(len(self.pos), bool)

    def step(self, k, robot_pos, robot_vel, robot_cmd):
        pass


def test_goal_changing_rules():
    # person 0 stands 0.1 m from its goal (radius 0.3: arrived); person 1 is far from its goal
    lay = EpisodeLayout(np.zeros(2), np.ones(2), np.zeros((2, 2)), np.zeros((2, 2)),
                        np.array([0.3, 0.3]), np.ones(2), 10.0)
    inner = _StubCrowd([[0.0, 0.0], [5.0, 0.0]], [[0.1, 0.0], [-5.0, 0.0]])
    calls = []

    def propose(rng, i, pos, goals, radii, speeds, rp, rg):
        calls.append(i)
        return np.array([100.0 + i, 0.0])

    crowd = GoalChangingCrowd(inner, lay, interval_steps=4, change_prob=1.0, end_change_prob=1.0,
                              propose=propose, rng=np.random.default_rng(0))
    z = np.zeros(2)
    crowd.step(0, z, z, z)  # k = 0: no random round; person 0 has arrived
    assert crowd.changes == [(0, 0, "arrived")]
    for k in (1, 2, 3):
        crowd.step(k, z, z, z)
    assert len(crowd.changes) == 1
    crowd.step(4, z, z, z)  # the random round at k = 4 changes everybody (probability 1)
    assert crowd.changes[1:] == [(4, 0, "random"), (4, 1, "random")]
    assert crowd.info == {"goal_changes": 3}
    never = GoalChangingCrowd(_StubCrowd([[0.0, 0.0]], [[0.0, 0.0]]), lay, interval_steps=1, change_prob=0.0,
                              end_change_prob=0.0, propose=propose, rng=np.random.default_rng(0))
    for k in range(5):
        never.step(k, z, z, z)
    assert never.changes == []


@dataclass(frozen=True)
class _Fixed(Scenario):
    """Robot at the origin; A stands 3 m away, B 7 m away, W walks from
    (8, 2) to (-8, 2) (in range while |x| <= sqrt(21) = 4.58 m)."""

    kind: ClassVar[str] = "fixed_test"

    def sample(self, rng):
        starts = np.array([[3.0, 0.0], [7.0, 0.0], [8.0, 2.0]])
        goals = np.array([[3.0, 0.0], [7.0, 0.0], [-8.0, 2.0]])
        return EpisodeLayout(np.zeros(2), np.array([0.0, -9.0]), starts, goals, np.full(3, 0.3),
                             np.array([1.0, 1.0, 1.0]), 30.0)


def test_sensor_range_masks_people_beyond_5_m():
    from sigp_torch.sim.scenario_blocks import ObservationConfig

    s = _Fixed(name="fixed", num_humans=3, observation=ObservationConfig(sensor_range=5.0))
    spy = Spy(history=4)
    r = run_episode(s, spy, 0, max_steps=60)
    o = spy.obs[0]
    assert o.peds_ids.tolist() == [0]  # B (7 m) and W (8.2 m) are not observed at all
    assert o.peds_mask[0, -1]
    m = 4
    saw_walker = False
    for k, o in enumerate(spy.obs):
        assert np.all(np.isfinite(o.peds_history)) and o.peds_mask.dtype == bool
        assert np.all(o.peds_history[~o.peds_mask] == 0.0)
        assert 1 not in o.peds_ids.tolist()  # B never comes within 5 m
        for row, pid in enumerate(o.peds_ids):
            for j in range(m):
                t = k - (m - 1 - j)
                inside = t >= 0 and np.hypot(*r.humans_pos[t, pid]) <= 5.0
                assert o.peds_mask[row, j] == inside, (k, pid, j)
            if pid == 2:
                saw_walker = True
        # anyone within 5 m now is observed now
        near = np.flatnonzero(np.linalg.norm(r.humans_pos[k], axis=1) <= 5.0)
        assert set(near.tolist()) <= set(o.peds_ids.tolist())
    assert saw_walker
    # the walker is tracked with masked entries while it leaves the range
    partial = [o for o in spy.obs if 2 in o.peds_ids.tolist() and not o.peds_mask[list(o.peds_ids).index(2)].all()]
    assert partial


def test_crowdnav_pp_observations_respect_the_sensor_range():
    s = load_scenario("crowdnav_pp")
    spy = Spy(dt=0.25, history=4)
    r = run_episode(s, spy, 5, max_steps=40)
    for k, o in enumerate(spy.obs):
        for row, pid in enumerate(o.peds_ids):
            for j in np.flatnonzero(o.peds_mask[row]):
                t = k - (4 - 1 - j)
                assert np.hypot(*(r.humans_pos[t, pid] - r.robot_pos[t])) <= 5.0
        d = np.linalg.norm(r.humans_pos[k] - r.robot_pos[k], axis=1)
        assert set(np.flatnonzero(d <= 5.0).tolist()) <= set(o.peds_ids.tolist())
        if k == 0:  # one sample so far: observed = within 5 m, and that is not everybody
            assert o.peds_ids.tolist() == np.flatnonzero(d <= 5.0).tolist() and len(o.peds_ids) < 20


def test_episodes_reproducible_from_the_seed():
    s = load_scenario("crowdnav_pp")
    a = run_episode(s, C.StraightController(), 21, max_steps=60)
    b = run_episode(s, C.StraightController(), 21, max_steps=60)
    np.testing.assert_array_equal(a.humans_pos, b.humans_pos)
    np.testing.assert_array_equal(a.human_radii, b.human_radii)
    assert a.info == b.info and a.status == b.status
    c = run_episode(s, C.StraightController(), 22, max_steps=60)
    assert not np.array_equal(a.human_radii, c.human_radii)


@pytest.mark.parametrize("text, key", [
    ("human_radius_range: [0.5, 0.3]\n", "human_radius_range"),
    ("human_pref_speed_range: [0, 1]\n", "human_pref_speed_range"),
    ("goal_change_prob: 1.5\n", "goal_change_prob"),
    ("end_goal_change_prob: -0.1\n", "end_goal_change_prob"),
    ("goal_change_interval: 0\n", "goal_change_interval"),
    ("robot_min_travel: 20\n", "robot_min_travel"),
    ("human_policy: rvo\n", "human_policy"),
    ("arena_size: -6\n", "arena_size"),
    ("human_radius_range: 0.4\n", "human_radius_range"),
])
def test_bad_values_name_the_key(tmp_path, text, key):
    p = tmp_path / "s.yaml"
    p.write_text("kind: crowdnav_pp\n" + text)
    with pytest.raises(ValueError, match=key) as err:
        load_scenario(p)
    assert "\n" not in str(err.value)


def test_social_force_humans_option():
    s = load_scenario("crowdnav_pp", {"human_policy": "social_force"})
    r = run_episode(s, C.StraightController(), 1, max_steps=30)
    assert r.status in ("success", "collision", "timeout") and np.all(np.isfinite(r.humans_pos))


def _sigp_available():
    try:
        import sigp_torch

        return hasattr(sigp_torch, "SIGPPlanner") and hasattr(sigp_torch, "SIGPConfig")
    except Exception:
        return False


@pytest.mark.parametrize("planner", ["straight", "sigp"])
def test_two_episode_smoke_through_the_harness(planner):
    if planner == "sigp" and not _sigp_available():
        pytest.skip("sigp_torch.SIGPPlanner not available")
    s = load_scenario("crowdnav_pp")
    res = run_benchmark(s, [planner], 2, seed=7, max_steps=None if planner == "straight" else 6)
    for r in res[planner]:
        assert r.status in ("success", "collision", "timeout"), r.error
        assert np.all(np.isfinite(r.robot_pos)) and "goal_changes" in r.info
