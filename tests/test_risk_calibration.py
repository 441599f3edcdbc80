"""The chance constraint's own contact model and the straight-line escape fallbacks.

References are independent of the code under test: per-step contact probabilities
from scipy's non-central chi-square with the inflated variance written out, escape
lines from their definition.
"""
import math

import numpy as np
import pytest
import torch
from scipy.stats import ncx2

from sigp_torch import SIGPPlanner
from sigp_torch import core
from sigp_torch.validate import check_scene

from test_feasibility import DT, line, small_config  # noqa: F401 - the same scene helpers


def crossing_scene(offset=1.6):
    """Robot at the origin walking +x at 1 m/s to (8, 0); one person crossing
    from below just ahead, one overtaking it from behind at 1.5 m/s."""
    rh = line([0.0, 0.0], [1.0, 0.0])
    peds = torch.stack((line([offset, -1.4], [0.0, 1.1]), line([-1.2, 0.3], [1.5, 0.0])))
    return rh, torch.tensor([8.0, 0.0], dtype=torch.float64), peds, torch.ones(2, 8, dtype=torch.bool)


def brute_force_risk(terms, radius, steps, vel_std):
    """``max_tau 1 - prod_i (1 - sum_k w_ik P(|Delta_tau| <= radius))`` per robot basis (prior weights),
    the pedestrian variance at step ``tau`` (``(tau + 1) dt`` s ahead) raised by ``(vel_std t)^2``."""
    rm, rv = terms.robot.mean[0].numpy(), terms.robot.var[0].numpy()
    pmn, pv = terms.peds.mean[0].numpy(), terms.peds.var[0].numpy()
    lw = terms.peds.log_w[0].numpy()
    out = np.zeros(rm.shape[0])
    for l in range(rm.shape[0]):
        worst = 0.0
        for tau in range(steps):
            t = (tau + 1) * DT
            free = 1.0
            for i in range(pmn.shape[0]):
                p = 0.0
                for k in range(pmn.shape[1]):
                    s = rv[l, tau] + pv[i, k, tau] + (vel_std * t) ** 2
                    g2 = float(((rm[l, tau] - pmn[i, k, tau]) ** 2).sum())
                    p += math.exp(lw[i, k]) * ncx2.cdf(radius ** 2 / s, 2, g2 / s)
                free *= 1.0 - p
            worst = max(worst, 1.0 - free)
        out[l] = worst
    return out


@pytest.mark.parametrize("vel_std,margin", [(0.0, 0.1), (0.25, 0.1), (0.4, -1.0)])
@pytest.mark.parametrize("offset", [1.2, 2.4])
def test_risk_equals_brute_force_with_its_own_margin_and_velocity_error(vel_std, margin, offset):
    cfg = small_config(risk_velocity_std=vel_std, risk_margin=margin)
    planner = SIGPPlanner(cfg)
    s = planner.settings()
    rh, rg, ph, pm = check_scene(*crossing_scene(offset), cfg.torch_dtype)[:4]
    with torch.no_grad():
        terms = planner.terms(rh, rg, ph, pm)
        risk = core.contact_risk(s, terms)[0].numpy()
        # the soft terms keep the overlap's own contact distance and variance
        plain = SIGPPlanner(small_config()).terms(rh, rg, ph, pm)
    expected_radius = cfg.robot_radius + cfg.ped_radius + (cfg.safety_margin if margin < 0 else margin)
    assert cfg.risk_contact_distance == pytest.approx(expected_radius)
    ref = brute_force_risk(terms, expected_radius, s.safety_steps, vel_std)
    assert np.allclose(risk, ref, atol=1e-8, rtol=1e-7)
    assert ref.max() > 0.01
    assert torch.allclose(terms.log_lambda, plain.log_lambda, atol=1e-12)
    out = planner.plan(*crossing_scene(offset))
    assert bool(out.feasible) == bool((ref[:cfg.num_robot_bases] <= cfg.max_collision_prob).any())
    assert float(out.risk) == pytest.approx(ref[int(out.robot_basis)], abs=1e-8)


def test_velocity_error_raises_the_risk_of_a_close_pass():
    base = small_config(risk_margin=0.1)
    grown = small_config(risk_margin=0.1, risk_velocity_std=0.3)
    # a person walking beside the robot's straight path, 1 m off it
    rh, rg = line([0.0, 0.0], [1.0, 0.0]), torch.tensor([8.0, 0.0], dtype=torch.float64)
    beside = line([1.0, 1.0], [1.0, 0.0]).unsqueeze(0)
    rh, rg, ph, pm = check_scene(rh, rg, beside, None, base.torch_dtype)[:4]
    with torch.no_grad():
        r0 = core.contact_risk(SIGPPlanner(base).settings(), SIGPPlanner(base).terms(rh, rg, ph, pm))[0]
        r1 = core.contact_risk(SIGPPlanner(grown).settings(), SIGPPlanner(grown).terms(rh, rg, ph, pm))[0]
    # a pass the basis's own variance calls clear is risky once the person's velocity is uncertain
    close_pass = (r0 <= base.max_collision_prob) & (r1 > base.max_collision_prob)
    assert bool(close_pass.any())


def test_escape_bases_are_straight_lines_at_the_escape_speed():
    cfg = small_config(escape_headings=8, escape_speed=0.75)
    planner = SIGPPlanner(cfg)
    rh, rg = line([0.0, 0.0], [1.0, 0.0]), torch.tensor([0.0, 8.0], dtype=torch.float64)  # goal to the left
    b = planner.robot_bases(rh.unsqueeze(0), rg.unsqueeze(0), with_evasive=True)
    assert b.mean.shape[1] == cfg.num_robot_bases + cfg.num_fallback_bases
    esc = b.mean[0, -8:].detach().numpy()
    cur = rh[-1].numpy()
    to_goal = math.atan2(8.0 - cur[1], 0.0 - cur[0])
    for d in range(8):
        a = to_goal + 2 * math.pi * d / 8
        t = (np.arange(cfg.horizon) + 1) * cfg.dt
        ref = cur + 0.75 * cfg.max_speed * t[:, None] * np.array([math.cos(a), math.sin(a)])
        assert np.allclose(esc[d], ref, atol=1e-9)
    assert bool(torch.isfinite(b.var).all()) and bool((b.var[0, -8:] > 0).all())


def test_escapes_are_fallbacks_only():
    cfg = small_config(escape_headings=8)
    planner = SIGPPlanner(cfg)
    # nobody near: a regular basis
    rh, rg = line([0.0, 0.0], [1.0, 0.0]), torch.tensor([8.0, 0.0], dtype=torch.float64)
    out = planner.plan(rh, rg, line([0.0, 6.0], [0.0, 1.0]).unsqueeze(0))
    assert bool(out.feasible) and int(out.robot_basis) < cfg.num_robot_bases
    # boxed in ahead and on both sides, a person closing in from behind: nothing regular is feasible,
    # the fallback is the least risky of all bases, escapes included
    peds = torch.stack((line([1.2, 0.0], [0.0, 0.0]), line([0.6, 1.0], [0.0, 0.0]), line([0.6, -1.0], [0.0, 0.0]),
                        line([-1.3, 0.0], [1.6, 0.0])))
    out = planner.plan(rh, rg, peds)
    rh_, rg_, ph_, pm_ = check_scene(rh, rg, peds, None, cfg.torch_dtype)[:4]
    with torch.no_grad():
        risk = core.contact_risk(planner.settings(), planner.terms(rh_, rg_, ph_, pm_))[0]
    assert not bool(out.feasible)
    assert float(risk[int(out.robot_basis)]) <= float(risk.min()) + 1e-3
