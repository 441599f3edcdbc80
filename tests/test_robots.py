"""Robot profiles (sigp_torch.robots), SIGPPlanner.for_robot and the export of a robot's planner."""
import math

import pytest
import torch
import yaml

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.export import export_torchscript, load_planner_for_export
from sigp_torch.parity import parity
from sigp_torch.resources import bundled
from sigp_torch.robots import (RobotProfile, config_for_robot, limit_acceleration, load_robot_profile,
                               robot_command, robot_profile_names, unicycle_command)

SHIPPED = ("default", "differential_drive", "large_omni")


def _yaml(name):
    return yaml.safe_load((bundled("configs", "robots") / f"{name}.yaml").read_text())


def test_shipped_profiles_load_with_their_yaml_values():
    assert set(SHIPPED) <= set(robot_profile_names())
    for name in SHIPPED:
        raw = _yaml(name)
        prof = load_robot_profile(name)
        for key, value in raw.items():
            assert getattr(prof, key) == value, (name, key)
        cfg = config_for_robot(prof)
        assert (cfg.robot_radius, cfg.max_speed, cfg.safety_margin) == (raw["radius"], raw["max_speed"],
                                                                         raw["safety_margin"])


def test_default_profile_is_the_default_config_robot():
    # the robot the simulator's scenarios and SIGPConfig() describe
    cfg, prof = SIGPConfig(), load_robot_profile(None)
    assert (prof.radius, prof.max_speed, prof.safety_margin) == (cfg.robot_radius, cfg.max_speed, cfg.safety_margin)


@pytest.mark.parametrize("fields, needle", [
    ({"kinematics": "tank"}, "kinematics"),
    ({"radius": -0.1}, "radius"),
    ({"max_speed": float("nan")}, "max_speed"),
    ({"max_acceleration": 0.0}, "max_acceleration"),
    ({"kinematics": "unicycle"}, "max_angular_speed"),
    ({"wheels": 4}, "unknown field"),
])
def test_bad_profiles_are_one_line_errors_naming_the_field(fields, needle):
    with pytest.raises(ValueError, match=needle) as err:
        RobotProfile.from_dict({"name": "x", **fields})
    assert "\n" not in str(err.value)


def test_profile_from_a_yaml_path_and_missing_names(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("kinematics: unicycle\nradius: 0.2\nmax_speed: 0.5\nmax_angular_speed: 1.0\n")
    prof = load_robot_profile(p)
    assert prof.name == "mine" and prof.max_speed == 0.5 and prof.kinematics == "unicycle"
    with pytest.raises(ValueError, match="no such shipped profile"):
        load_robot_profile("nosuch")
    (tmp_path / "bad.yaml").write_text("radius: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_robot_profile(tmp_path / "bad.yaml")


def test_unicycle_command_closed_forms():
    period, w_max, v_max = 0.4, 1.5, 0.8
    vel = torch.tensor([[0.6, 0.0], [0.0, 0.6], [-0.6, 0.0], [0.3, 0.3], [0.0, 0.0], [2.0, 0.0]], dtype=torch.float64)
    heading = torch.zeros(6, dtype=torch.float64)
    v, w = unicycle_command(vel, heading, v_max, w_max, period)
    # straight ahead; 90 deg left (turn at the limit, no forward speed); behind: no backwards driving;
    # 45 deg: cos(pi/4) of the speed, turn pi/4 / 0.4 = 1.96 -> clamped; standing: (0, 0); speed cap
    want_v = [0.6, 0.0, 0.0, math.hypot(0.3, 0.3) * math.cos(math.pi / 4), 0.0, v_max]
    want_w = [0.0, w_max, w_max, w_max, 0.0, 0.0]
    assert torch.allclose(v, torch.tensor(want_v, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(w.abs(), torch.tensor(want_w, dtype=torch.float64), atol=1e-12)
    assert float(w[1]) > 0  # left turn is positive
    v, w = unicycle_command(torch.tensor([0.5, 0.1], dtype=torch.float64), torch.tensor(0.0, dtype=torch.float64),
                            v_max, w_max, period)
    err = math.atan2(0.1, 0.5)
    assert math.isclose(float(w), err / period, rel_tol=1e-12)
    assert math.isclose(float(v), math.hypot(0.5, 0.1) * math.cos(err), rel_tol=1e-12)


def test_limit_acceleration_bounds_the_change_and_keeps_its_direction():
    gen = torch.Generator().manual_seed(3)
    cur = torch.randn(200, 2, generator=gen, dtype=torch.float64)
    want = torch.randn(200, 2, generator=gen, dtype=torch.float64)
    got = limit_acceleration(want, cur, 1.0, 0.4)
    change, asked = got - cur, want - cur
    assert bool((change.norm(dim=-1) <= 0.4 + 1e-12).all())
    small = asked.norm(dim=-1) <= 0.4
    assert torch.allclose(got[small], want[small])
    cos = (change * asked).sum(-1) / (change.norm(dim=-1) * asked.norm(dim=-1))
    assert torch.allclose(cos, torch.ones_like(cos))


def test_commands_have_finite_gradients_at_rest():
    vel = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    rh = torch.zeros(2, 2, dtype=torch.float64, requires_grad=True)
    out = robot_command(vel, rh, None, "unicycle", 0.8, 1.0, 1.5, 0.4)
    out.sum().backward()
    assert torch.isfinite(vel.grad).all() and torch.isfinite(rh.grad).all()


def test_for_robot_plan_returns_the_profiles_command():
    planner = SIGPPlanner.for_robot("differential_drive")
    rh = torch.tensor([[0.0, -0.4], [0.0, 0.0]])
    goal = torch.tensor([5.0, 0.0])
    peds = torch.zeros(0, 8, 2)
    out = planner.plan(rh, goal, peds)
    prof = load_robot_profile("differential_drive")
    assert planner.config.max_speed == prof.max_speed and planner.config.robot_radius == prof.radius
    v, w = (float(x) for x in out.command)
    # by hand: the acceleration limit from the last velocity (0, 1), then the heading error from +y
    want = out.velocity.double()
    cur = torch.tensor([0.0, 1.0], dtype=torch.float64)
    step = want - cur
    cap = prof.max_acceleration * planner.config.dt
    if float(step.norm()) > cap:
        want = cur + step * cap / step.norm()
    err = math.atan2(float(want[1]), float(want[0])) - math.pi / 2
    assert w == pytest.approx(max(-prof.max_angular_speed, min(prof.max_angular_speed, err / planner.config.dt)),
                              rel=1e-5)
    assert v == pytest.approx(min(prof.max_speed, float(want.norm()) * max(math.cos(err), 0.0)), rel=1e-5)
    assert w < 0  # the goal is to the right of the heading
    assert SIGPPlanner(SIGPConfig()).plan(rh, goal, peds).command is None


def test_default_export_is_the_default_robot_with_the_default_crowd_model():
    planner = load_planner_for_export()
    raw = _yaml("default")
    cfg = planner.config
    assert (cfg.max_speed, cfg.robot_radius, cfg.safety_margin) == (raw["max_speed"], raw["radius"],
                                                                     raw["safety_margin"])
    module = export_torchscript(planner)
    assert (module.max_speed, module.robot_radius, module.safety_margin) == (raw["max_speed"], raw["radius"],
                                                                              raw["safety_margin"])
    # the crowd model is the shipped checkpoint's, not the heuristic priors
    assert not torch.allclose(module.ped_flex, SIGPPlanner(SIGPConfig()).ped_flex().detach())


@pytest.mark.slow
@pytest.mark.parametrize("profile", SHIPPED)
def test_export_of_each_profile_has_parity_with_for_robot(profile):
    planner = SIGPPlanner.for_robot(profile, checkpoint="default")
    module = export_torchscript(planner)
    assert module.kinematics == load_robot_profile(profile).kinematics
    res = parity(planner, module, scenes=1000, seed=11, max_n=8)
    assert res["ok"], res["mismatches"]
    assert "command" in res["max_rel_err"]


def test_scripted_module_records_no_autograd_history_unless_asked():
    module = export_torchscript(SIGPPlanner(SIGPConfig(dtype="float64")))
    rh = torch.tensor([[0.0, -0.4], [0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    goal = torch.tensor([0.0, 5.0], dtype=torch.float64)
    peds = torch.tensor([[[1.0, 2.0], [1.0, 1.6]]], dtype=torch.float64, requires_grad=True)
    vel = module(rh, goal, peds, None)[0]
    assert not vel.requires_grad and vel.grad_fn is None
    vel_b = module.plan_batch(rh[None], goal[None], peds[None], None, None)[0]
    assert not vel_b.requires_grad
    module.differentiable = True
    vel = module(rh, goal, peds, None)[0]
    assert vel.requires_grad


def test_plan_batch_commands_equal_single_plans():
    planner = SIGPPlanner.for_robot("differential_drive", dtype="float64")
    rh = torch.tensor([[[0.0, -0.4], [0.0, 0.0]], [[1.0, 1.0], [1.3, 1.2]]], dtype=torch.float64)
    goal = torch.tensor([[5.0, 0.0], [-3.0, 4.0]], dtype=torch.float64)
    peds = torch.zeros(2, 0, 8, 2, dtype=torch.float64)
    heading = torch.tensor([0.3, -2.0], dtype=torch.float64)
    batch = planner.plan_batch(rh, goal, peds, robot_heading=heading)
    assert batch.command.shape == (2, 2)
    for b in range(2):
        one = planner.plan(rh[b], goal[b], peds[b], robot_heading=heading[b])
        torch.testing.assert_close(batch.command[b], one.command, rtol=1e-10, atol=1e-12)
