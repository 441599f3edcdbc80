"""Social force crowd: forces against hand-computed values, integration,
reactions to the robot, the social force scenarios (YAML, validation,
reproducibility, smoke runs through the harness)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sigp_torch.sim import controllers as C
from sigp_torch.sim.harness import run_benchmark, run_episode
from sigp_torch.sim.scenarios import BUILTIN_SCENARIOS, load_scenario, scenario_from_dict
from sigp_torch.sim.scenarios_reactive import SocialForceCorridor, SocialForceCrossing
from sigp_torch.sim.social_force import SocialForceConfig, SocialForceCrowd, accelerations

# Deliberately not the defaults, so that a default cannot hide a wrong formula.
CFG = SocialForceConfig(tau=0.5, ped_strength=2.0, ped_range=0.4, robot_strength=3.0, robot_range=0.7,
                        wall_strength=4.0, wall_range=0.25, anisotropy=0.5, max_speed_factor=1.3, substep=0.05)


def _layout(starts, goals, speeds, radii):
    n = len(starts)
    return SimpleNamespace(
        num_humans=n, human_starts=np.array(starts, float).reshape(n, 2),
        human_goals=np.array(goals, float).reshape(n, 2), human_pref_speeds=np.array(speeds, float),
        human_radii=np.array(radii, float),
    )


# ----------------------------------------------------------------------------
# Forces: an independent closed-form check
# ----------------------------------------------------------------------------


def test_three_people_forces_match_hand_computation():
    # person 0 at the origin walks east (goal (10, 0)) at 1 m/s, prefers 1.2 m/s;
    # person 1 stands 1 m ahead of it and wants to go west; person 2 is 1.5 m to
    # the south of person 0 and stands at its own goal.
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -1.5]])
    vel = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    goals = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, -1.5]])
    v0 = np.array([1.2, 0.8, 1.0])
    r = np.array([0.3, 0.4, 0.25])
    A, B, lam = 2.0, 0.4, 0.5
    side = lam + (1 - lam) * 0.5  # someone exactly to the side (cos phi = 0)

    # person 0: goal term (1.2 - 1) / 0.5 = 0.4 east; person 1 ahead (full weight)
    # pushes west; person 2 to the side pushes north.
    f0 = np.array([0.4, 0.0])
    f0 += A * math.exp((0.3 + 0.4 - 1.0) / B) * np.array([-1.0, 0.0])
    f0 += A * math.exp((0.3 + 0.25 - 1.5) / B) * side * np.array([0.0, 1.0])
    # person 1: goal term (-0.8 - 0) / 0.5 west; person 0 ahead of it (it faces
    # west) pushes east; person 2 is at (-1, -1.5) from it, ahead-left.
    d12 = math.sqrt(1.0 + 1.5**2)
    cos12 = 1.0 / d12  # e_1 = (-1, 0) against the direction (-1, -1.5) / d12
    f1 = np.array([-1.6, 0.0])
    f1 += A * math.exp((0.4 + 0.3 - 1.0) / B) * np.array([1.0, 0.0])
    f1 += A * math.exp((0.4 + 0.25 - d12) / B) * (lam + (1 - lam) * 0.5 * (1 + cos12)) * np.array([1.0, 1.5]) / d12
    # person 2: at its goal (no goal term, no preferred direction: weight `side`).
    f2 = A * math.exp((0.25 + 0.3 - 1.5) / B) * side * np.array([0.0, -1.0])
    d21 = d12
    f2 = f2 + A * math.exp((0.25 + 0.4 - d21) / B) * side * np.array([-1.0, -1.5]) / d21

    got = accelerations(pos, vel, goals, v0, r, CFG)
    np.testing.assert_allclose(got, np.vstack([f0, f1, f2]), rtol=1e-12, atol=1e-12)


def test_robot_and_wall_forces_match_hand_computation():
    pos = np.array([[0.0, 0.0]])
    vel = np.array([[1.2, 0.0]])  # at its preferred speed: no goal term
    goals = np.array([[10.0, 0.0]])
    v0, r = np.array([1.2]), np.array([0.3])
    # The robot (radius 0.35) 1 m to the north-east, i.e. ahead at 45 degrees.
    rp = np.array([1.0, 1.0]) / math.sqrt(2.0)
    cos_phi = 1.0 / math.sqrt(2.0)
    f_robot = 3.0 * math.exp((0.3 + 0.35 - 1.0) / 0.7) * (0.5 + 0.5 * 0.5 * (1 + cos_phi))
    f_robot = f_robot * -rp  # pointing away from the robot
    # A wall along y = -2 (nearest point (0, -2)) and a short one whose nearest
    # point is its end (2, 1): distance sqrt(5), pushing along (-2, -1) / sqrt(5).
    walls = np.array([[[-5.0, -2.0], [5.0, -2.0]], [[2.0, 1.0], [6.0, 1.0]]])
    f_wall = 4.0 * math.exp((0.3 - 2.0) / 0.25) * np.array([0.0, 1.0])
    f_wall += 4.0 * math.exp((0.3 - math.sqrt(5.0)) / 0.25) * np.array([-2.0, -1.0]) / math.sqrt(5.0)
    got = accelerations(pos, vel, goals, v0, r, CFG, robot_pos=rp, robot_radius=0.35, walls=walls)
    np.testing.assert_allclose(got[0], f_robot + f_wall, rtol=1e-12, atol=1e-14)
    # invisible robot, no walls: nothing but the (zero) goal term
    np.testing.assert_allclose(accelerations(pos, vel, goals, v0, r, CFG), [[0.0, 0.0]], atol=1e-15)


def test_arrival_slows_down_and_coincident_people_give_no_nan():
    # 0.3 m from the goal: desired speed 0.3 / tau = 0.6 < 1.2
    a = accelerations(np.array([[0.0, 0.0]]), np.zeros((1, 2)), np.array([[0.3, 0.0]]),
                      np.array([1.2]), np.array([0.3]), CFG)
    np.testing.assert_allclose(a, [[0.6 / 0.5, 0.0]])
    same = np.zeros((2, 2))
    a = accelerations(same, np.zeros((2, 2)), same, np.ones(2), np.full(2, 0.3), CFG,
                      robot_pos=np.zeros(2), robot_radius=0.3)
    assert np.all(np.isfinite(a))


def test_integration_is_semi_implicit_euler_with_substeps():
    # One person alone, starting at rest (velocity overwritten), far from its goal:
    # dv/dt = (v0 - v) / tau, so with substep h, v_m = v0 (1 - (1 - h / tau)^m).
    lay = _layout([[0.0, 0.0]], [[100.0, 0.0]], [1.0], [0.3])
    crowd = SocialForceCrowd(CFG, lay, dt=0.25, visible=False, robot_radius=0.3)
    assert crowd.substeps == 5
    crowd.vel = np.zeros((1, 2))
    h, q = 0.05, 1 - 0.05 / 0.5
    z = np.zeros(2)
    crowd.step(0, z, z, z)
    v = 1.0 * (1 - q ** np.arange(1, 6))
    assert crowd.vel[0, 0] == pytest.approx(v[-1], rel=1e-12)
    assert crowd.pos[0, 0] == pytest.approx(h * v.sum(), rel=1e-12)
    assert crowd.pos[0, 1] == 0.0
    # the continuous solution v0 (1 - exp(-t / tau)) to O(h)
    assert crowd.vel[0, 0] == pytest.approx(1 - math.exp(-0.25 / 0.5), abs=0.02)


def test_speed_cap():
    # Two people squeezed together are pushed apart hard, but never faster than 1.3 v0.
    lay = _layout([[0.0, 0.0], [0.05, 0.0]], [[0.0, 0.0], [0.05, 0.0]], [1.0, 0.5], [0.3, 0.3])
    crowd = SocialForceCrowd(SocialForceConfig(ped_strength=50.0), lay, 0.25, False, 0.3)
    z = np.zeros(2)
    crowd.step(0, z, z, z)
    speed = np.linalg.norm(crowd.vel, axis=1)
    np.testing.assert_allclose(speed, [1.3, 0.65], rtol=1e-12)


# ----------------------------------------------------------------------------
# Reactions to the robot
# ----------------------------------------------------------------------------


def _walk(lay, visible, robot=np.zeros(2), steps=60):
    crowd = SocialForceCrowd(SocialForceConfig(), lay, 0.25, visible, 0.3)
    out = [crowd.pos.copy()]
    z = np.zeros(2)
    for k in range(steps):
        crowd.step(k, robot, z, z)
        out.append(crowd.pos.copy())
    return np.array(out)


def test_person_walking_at_the_robot_deviates_one_far_away_does_not():
    # Person 0 walks south straight at a robot standing at the origin (10 cm
    # lateral offset); person 1 walks the same way 10 m to the east.
    lay = _layout([[0.1, 5.0], [10.0, 5.0]], [[0.1, -10.0], [10.0, -10.0]], [1.2, 1.2], [0.3, 0.3])
    seen = _walk(lay, visible=True)
    blind = _walk(lay, visible=False)
    # without the robot both walk a straight line (they are 9.9 m apart: a
    # repulsion of order 5 exp(-18.6) m/s^2)
    assert np.abs(blind[:, 0, 0] - 0.1).max() < 1e-4
    d_blind = np.linalg.norm(blind[:, 0], axis=1).min()
    assert d_blind < 0.2  # it would walk into the robot
    # with the robot: it steps aside by more than half a metre and keeps clear
    assert np.abs(seen[:, 0, 0] - 0.1).max() > 0.5
    assert np.linalg.norm(seen[:, 0], axis=1).min() > 0.6  # radius sum
    assert seen[-1, 0, 1] < -5.0  # and walks on past the robot
    # the far person is not affected by the robot (10 m away)
    np.testing.assert_allclose(seen[:, 1], blind[:, 1], atol=1e-4)


def test_visible_flag_changes_the_crowd_in_the_harness():
    s = load_scenario("social_force_crossing")
    a = run_episode(s, C.StraightController(), 5, max_steps=30)
    b = run_episode(s, C.StraightController(), 5, max_steps=30, visible=False)
    np.testing.assert_array_equal(a.humans_pos[0], b.humans_pos[0])
    n = min(a.steps, b.steps)
    assert np.abs(a.humans_pos[:n + 1] - b.humans_pos[:n + 1]).max() > 0.1
    assert a.info["visible"] and not b.info["visible"]


# ----------------------------------------------------------------------------
# Scenarios
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["social_force_crossing", "social_force_corridor"])
def test_yaml_equals_builtin(name):
    s = load_scenario(name)
    assert s == scenario_from_dict(BUILTIN_SCENARIOS[name], name=name)
    assert isinstance(s, (SocialForceCrossing, SocialForceCorridor)) and s.visible


def test_crossing_layout():
    s = load_scenario("social_force_crossing")
    assert s.crossing_length == 10.0 and s.num_humans == 13
    for seed in range(20):
        lay = s.sample(np.random.default_rng(seed))
        np.testing.assert_allclose(lay.robot_start, [0, -5]) and np.testing.assert_allclose(lay.robot_goal, [0, 5])
        roles = np.array(lay.info["roles"])
        assert (roles == "east").sum() == 5 and (roles == "west").sum() == 5 and (roles == "head_on").sum() == 3
        st, gl = lay.human_starts, lay.human_goals
        east, west, head = roles == "east", roles == "west", roles == "head_on"
        assert np.all(st[east, 0] <= -0.5) and np.all(gl[east, 0] == 10.0)
        assert np.all(st[west, 0] >= 0.5) and np.all(gl[west, 0] == -10.0)
        np.testing.assert_array_equal(st[~head, 1], gl[~head, 1])  # perpendicular to the robot's path
        assert np.all(np.abs(st[~head, 1]) <= 2.5)
        assert np.all(np.abs(st[head, 0]) <= 1.0) and np.all(gl[head, 1] == -10.0)
        assert np.all((lay.human_pref_speeds >= 1.0) & (lay.human_pref_speeds <= 1.4))
        d = np.linalg.norm(st[:, None] - st[None], axis=-1) + np.eye(len(st)) * 99
        assert d.min() >= 0.8 - 1e-9
        assert min(np.linalg.norm(st - lay.robot_start, axis=1).min(),
                   np.linalg.norm(st - lay.robot_goal, axis=1).min()) >= 1.0


@pytest.mark.parametrize("text, key", [
    ("social_force:\n  tau: -1\n", "social_force.tau"),
    ("social_force:\n  anisotropy: 2\n", "social_force.anisotropy"),
    ("social_force:\n  max_speed_factor: 0.5\n", "social_force.max_speed_factor"),
    ("social_force:\n  bogus: 1\n", "social_force.bogus"),
    ("num_head_on: 40\n", "num_head_on"),
    ("flow_start: [3, 1]\n", "flow_start"),
    ("flow_start: [1, 2, 3]\n", "flow_start"),
    ("band_half_width: 0\n", "band_half_width"),
    ("pref_speed_spread: 5\n", "pref_speed_spread"),
    ("observation:\n  sensor_range: -1\n", "observation.sensor_range"),
])
def test_bad_values_name_the_key(tmp_path, text, key):
    p = tmp_path / "s.yaml"
    p.write_text("kind: social_force_crossing\n" + text)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as err:
        load_scenario(p)
    assert "\n" not in str(err.value)
    p.write_text("kind: social_force_corridor\nsocial_force:\n  wall_range: 0\n")
    with pytest.raises(ValueError, match=r"social_force\.wall_range"):
        load_scenario(p)


@pytest.mark.parametrize("name", ["social_force_crossing", "social_force_corridor"])
def test_episodes_reproducible_from_the_seed(name):
    s = load_scenario(name)
    a = run_episode(s, C.StraightController(), 11, max_steps=20)
    b = run_episode(s, C.StraightController(), 11, max_steps=20)
    np.testing.assert_array_equal(a.humans_pos, b.humans_pos)
    np.testing.assert_array_equal(a.robot_pos, b.robot_pos)
    c = run_episode(s, C.StraightController(), 12, max_steps=20)
    assert not np.array_equal(a.humans_pos[0], c.humans_pos[0])
    assert np.all(np.isfinite(a.humans_pos))


def test_corridor_walls_keep_people_inside():
    s = load_scenario("social_force_corridor", {"visible": False})
    r = run_episode(s, C.StraightController(), 2, max_steps=60)
    free = run_episode(load_scenario("social_force_corridor", {"visible": False, "walls": False}),
                       C.StraightController(), 2, max_steps=60)
    n = min(r.steps, free.steps)
    # with walls people stay within the corridor up to a small overlap of their body
    assert np.abs(r.humans_pos[:, :, 1]).max() < 1.5
    assert np.abs(free.humans_pos[:n + 1, :, 1]).max() > np.abs(r.humans_pos[:n + 1, :, 1]).max()


def _sigp_available():
    try:
        import sigp_torch

        return hasattr(sigp_torch, "SIGPPlanner") and hasattr(sigp_torch, "SIGPConfig")
    except Exception:
        return False


@pytest.mark.parametrize("name", ["social_force_crossing", "social_force_corridor"])
@pytest.mark.parametrize("planner", ["straight", "sigp"])
def test_two_episode_smoke_through_the_harness(name, planner):
    if planner == "sigp" and not _sigp_available():
        pytest.skip("sigp_torch.SIGPPlanner not available")
    s = load_scenario(name)
    res = run_benchmark(s, [planner], 2, seed=7, max_steps=None if planner == "straight" else 6)
    for r in res[planner]:
        assert r.status in ("success", "collision", "timeout"), r.error
        assert np.all(np.isfinite(r.robot_pos)) and np.all(np.isfinite(r.humans_pos))
        assert np.all(np.linalg.norm(np.diff(r.robot_pos, axis=0), axis=1) <= s.robot.max_speed * s.dt + 1e-9)
