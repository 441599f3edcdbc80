"""Robot dynamics of the simulator: acceleration limit and unicycle kinematics (robot profiles)."""
import math

import numpy as np
import pytest

from sigp_torch.sim.episode import EpisodeRunner
from sigp_torch.sim.harness import run_episode
from sigp_torch.sim.scenarios import load_scenario

UNI = {"robot.kinematics": "unicycle", "robot.max_angular_speed": 1.5, "robot.max_speed": 0.8}


def _runner(overrides, seed=3):
    return EpisodeRunner(load_scenario("circle_crossing", {"num_humans": 0, **overrides}), seed)


def test_unicycle_turns_at_its_rate_and_never_moves_sideways_closed_form():
    r = _runner({**UNI, "robot.heading": 0.0})
    dt = r.dt
    start = r.robot_pos[0].copy()
    r.step(np.array([0.0, 0.6]))  # 90 deg to the left of the heading: turn at the limit, no forward speed
    assert r.robot_heading[1] == pytest.approx(1.5 * dt)
    np.testing.assert_allclose(r.robot_pos[1], start, atol=1e-12)
    r.step(np.array([0.0, 0.6]))
    h0, h1 = 1.5 * dt, 1.5 * dt + min(1.5, (math.pi / 2 - 1.5 * dt) / dt) * dt
    err = math.pi / 2 - h0
    v = 0.6 * math.cos(err)
    w = min(1.5, err / dt)
    want = start + (v / w) * np.array([math.sin(h1) - math.sin(h0), math.cos(h0) - math.cos(h1)])
    assert r.robot_heading[2] == pytest.approx(h1)
    np.testing.assert_allclose(r.robot_pos[2], want, atol=1e-12)


def test_unicycle_episode_respects_its_limits():
    scn = load_scenario("circle_crossing", UNI)
    from sigp_torch.sim import make_controller

    res = run_episode(scn, make_controller("sigp"), 11, max_steps=60)
    r = EpisodeRunner(scn, 11, max_steps=60)
    for k in range(res.steps):
        if r.done:  # the replay's path is close, not exact: it may reach the goal a step early
            break
        r.step(res.robot_vel[k + 1])  # replaying the achieved velocities reproduces the path
    steps = np.diff(res.robot_pos, axis=0)
    speed = np.hypot(steps[:, 0], steps[:, 1]) / scn.dt
    assert speed.max() <= 0.8 + 1e-9
    turn = np.abs(np.diff(r.robot_heading[: r.k + 1]))
    assert turn.max() <= 1.5 * scn.dt + 1e-9


def test_acceleration_limit_bounds_every_change_of_velocity():
    r = _runner({"robot.max_acceleration": 1.0})
    dt = r.dt
    for cmd in [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]] + [[0.3, -0.2]] * 8:
        r.step(np.array(cmd))
    dv = np.diff(r.robot_vel[: r.k + 1], axis=0)
    assert np.hypot(dv[:, 0], dv[:, 1]).max() <= 1.0 * dt + 1e-12
    np.testing.assert_allclose(r.robot_vel[1], [1.0 * dt, 0.0])  # from rest: a * dt along the command
    np.testing.assert_allclose(r.robot_vel[r.k], [0.3, -0.2], atol=1e-12)  # reached once within reach


def test_ideal_robot_is_unchanged():
    a, b = _runner({}), _runner({"robot.kinematics": "holonomic"})
    for cmd in ([1.0, 0.0], [0.0, 2.0], [-0.4, 0.3]):
        a.step(np.array(cmd))
        b.step(np.array(cmd))
    np.testing.assert_array_equal(a.robot_pos[: a.k + 1], b.robot_pos[: b.k + 1])
    np.testing.assert_allclose(a.robot_vel[2], [0.0, 1.0])  # the speed limit only


@pytest.mark.parametrize("over, needle", [({"robot.kinematics": "tank"}, "kinematics"),
                                          ({"robot.kinematics": "unicycle"}, "max_angular_speed"),
                                          ({"robot.max_acceleration": -1.0}, "max_acceleration")])
def test_bad_robot_dynamics_are_refused(over, needle):
    with pytest.raises(ValueError, match=needle):
        load_scenario("circle_crossing", over)


def test_simulate_robot_profile_sets_the_robot(tmp_path):
    import json

    from sigp_torch.sim.cli import main

    out = tmp_path / "r.json"
    assert main(["simulate", "--scenario", "circle_crossing", "--planner", "straight", "--episodes", "1",
                 "--max-steps", "8", "--robot", "differential_drive", "--json", str(out), "--no-progress"]) == 0
    data = json.loads(out.read_text())
    assert data["scenario"]["robot"]["kinematics"] == "unicycle", data["scenario"]["robot"]
    assert data["scenario"]["robot"]["max_speed"] == 0.8
    assert main(["simulate", "--robot", "nosuch", "--episodes", "1"]) == 2
