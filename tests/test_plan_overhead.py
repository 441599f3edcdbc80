"""The per-plan overhead cuts keep every result: the reused ``PlannerParams``,
the evasive and escape bases conditioned in one call, the one-screen input check."""
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner, core
from sigp_torch.bases import goal_frame
from sigp_torch.fallback_bases import escape_bases_hyper, evasive_bases_hyper
from sigp_torch.scenes import random_scene
from sigp_torch.validate import check_scene


def test_params_are_reused_without_gradients_and_rebuilt_when_a_parameter_changes():
    planner = SIGPPlanner(SIGPConfig())
    with torch.no_grad():
        first = planner.params()
        assert planner.params() is first
        planner.robot_kernel.raw_noise_scale.add_(0.5)  # in place: its version changes
        second = planner.params()
        assert second is not first and not torch.equal(second.robot_hyper, first.robot_hyper)
        planner.load_state_dict(SIGPPlanner(SIGPConfig()).state_dict())
        third = planner.params()
        assert third is not second and torch.equal(third.robot_hyper, first.robot_hyper)
    fresh = planner.params()  # with gradients: built anew, differentiable
    assert fresh is not third and fresh.robot_hyper.requires_grad


def test_plans_follow_a_changed_parameter():
    cfg = SIGPConfig()
    scene = random_scene(6, cfg.history, cfg.dt, seed=3)
    planner = SIGPPlanner(cfg)
    planner.plan(*scene)
    with torch.no_grad():
        planner.crowd.raw_flex.mul_(3.0)
    want = SIGPPlanner(cfg)
    want.load_state_dict(planner.state_dict())
    a, b = planner.plan(*scene), want.plan(*scene)
    assert torch.equal(a.velocity, b.velocity) and torch.equal(a.score, b.score)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_evasive_and_escape_bases_in_one_call_equal_each_alone(dtype):
    planner = SIGPPlanner(SIGPConfig(dtype=dtype))
    p, s = planner.params(), planner.settings()
    rh = torch.tensor([[[0.0, 0.0], [0.3, 0.1]], [[1.0, 2.0], [1.0, 2.0]]], dtype=p.robot_hyper.dtype)[:, -1:]
    rg = torch.tensor([[4.0, 3.0], [1.0, 2.0]], dtype=rh.dtype)  # the second at its goal
    both = core.robot_bases_all(p, s, rh, rg, True)
    regular = core.robot_bases_all(p, s, rh, rg, False)
    frame = goal_frame(rh, rg)
    ev = evasive_bases_hyper(p.robot_hyper, rh, rg, s.dt, s.horizon, p.evasive, s.robot_goal_noise, p.robot_flex,
                             p.robot_log_flex_prior, False, frame)
    esc = escape_bases_hyper(p.robot_hyper, rh, rg, s.dt, s.horizon, s.escape_headings, s.escape_velocity,
                             s.robot_goal_noise, p.robot_flex, p.robot_log_flex_prior, False, frame)
    for name in ("mean", "cov", "var", "log_w"):
        want = torch.cat((getattr(regular, name), getattr(ev, name), getattr(esc, name)), 1)
        assert torch.equal(getattr(both, name), want), name


def test_robot_errors_still_come_before_mask_errors():
    rh = torch.tensor([[0.0, 0.0], [float("nan"), 1.0]])
    ph = torch.zeros(2, 8, 2)
    with pytest.raises(ValueError, match="robot_history: step 1 is not finite"):
        check_scene(rh, torch.zeros(2), ph, torch.ones(2, 8, dtype=torch.int64), torch.float32, local=True)
    with pytest.raises(ValueError, match="robot_goal: is not finite"):
        check_scene(rh[:1], torch.tensor([float("inf"), 0.0]), ph, torch.ones(2, 7, dtype=torch.bool),
                    torch.float32, local=True)
    with pytest.raises(ValueError, match="peds_mask: expected shape"):
        check_scene(rh[:1], torch.zeros(2), ph, torch.ones(2, 7, dtype=torch.bool), torch.float32, local=True)
