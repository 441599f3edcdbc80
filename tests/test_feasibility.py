"""Chance-constrained selection, evasive fallbacks and the differentiable plan.

References are independent of the code under test: per-step contact
probabilities from scipy's non-central chi-square, the feasible argmax by
enumerating every joint basis, gradients by central finite differences.
"""
import itertools
import math

import numpy as np
import pytest
import torch
from scipy.stats import ncx2

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import core
from sigp_torch.validate import check_scene

DT = 0.4


def line(start, vel, m=8, dt=DT):
    t = (torch.arange(m, dtype=torch.float64) - (m - 1)) * dt
    return torch.tensor(start, dtype=torch.float64) + t[:, None] * torch.tensor(vel, dtype=torch.float64)


def small_config(**kw):
    base = dict(dtype="float64", pointwise_method="exact", robot_speeds=(0.5, 1.0), robot_laterals=(-1.0, 0.0, 1.0),
                robot_flex_scales=(0.25,), ped_intents=((1.0, 0.0), (1.0, 0.5, -1.0)), ped_flex_scales=(0.3, 1.0))
    base.update(kw)
    return SIGPConfig(**base)


def crossing_scene(offset=1.6):
    """Robot at the origin walking +x at 1 m/s to (8, 0); one person crossing
    from below just ahead, one walking towards the robot off to the side."""
    rh = line([0.0, 0.0], [1.0, 0.0])
    peds = torch.stack((line([offset, -1.4], [0.0, 1.1]), line([4.0, 1.2], [-1.0, 0.0])))
    return rh, torch.tensor([8.0, 0.0], dtype=torch.float64), peds, torch.ones(2, 8, dtype=torch.bool)


def brute_force_risk(terms, radius, steps, weights="prior"):
    """``max_tau 1 - prod_i (1 - sum_k w_ik P(|Delta| <= radius))`` per robot basis, with scipy."""
    rm = terms.robot.mean[0].numpy()
    rv = terms.robot.var[0].numpy()
    pmn = terms.peds.mean[0].numpy()
    pv = terms.peds.var[0].numpy()
    lw = terms.peds.log_w[0].numpy()
    lam = terms.log_lambda[0].numpy()
    n_l, n, k = rm.shape[0], pmn.shape[0], pmn.shape[1]
    out = np.zeros(n_l)
    for l in range(n_l):
        worst = 0.0
        for tau in range(steps):
            free = 1.0
            for i in range(n):
                w = np.exp(lw[i]) if weights == "prior" else np.exp(lw[i] + lam[l, i] - np.logaddexp.reduce(lw[i] + lam[l, i]))
                p = 0.0
                for kk in range(k):
                    s = rv[l, tau] + pv[i, kk, tau]
                    g2 = float(((rm[l, tau] - pmn[i, kk, tau]) ** 2).sum())
                    p += w[kk] * ncx2.cdf(radius ** 2 / s, 2, g2 / s)
                free *= 1.0 - p
            worst = max(worst, 1.0 - free)
        out[l] = worst
    return out


def brute_force_safety(terms, radius, steps):
    """``sum_tau sum_i log sum_k w_ik P(|Delta| > radius)`` per robot basis (prior
    weights), with scipy's survival function (accurate where contact is near-certain)."""
    rm, rv = terms.robot.mean[0].numpy(), terms.robot.var[0].numpy()
    pmn, pv = terms.peds.mean[0].numpy(), terms.peds.var[0].numpy()
    lw = terms.peds.log_w[0].numpy()
    out = np.zeros(rm.shape[0])
    for l in range(rm.shape[0]):
        total = 0.0
        for tau in range(steps):
            for i in range(pmn.shape[0]):
                terms_k = []
                for kk in range(pmn.shape[1]):
                    s = rv[l, tau] + pv[i, kk, tau]
                    g2 = float(((rm[l, tau] - pmn[i, kk, tau]) ** 2).sum())
                    terms_k.append(lw[i, kk] + max(ncx2.logsf(radius ** 2 / s, 2, g2 / s), -100.0))
                total += np.logaddexp.reduce(terms_k)
        out[l] = total
    return out


@pytest.mark.parametrize("weights", ["prior", "conditional"])
@pytest.mark.parametrize("offset", [1.2, 1.6, 2.4])
def test_feasibility_equals_brute_force_contact_probabilities(weights, offset):
    cfg = small_config(risk_weights=weights)
    planner = SIGPPlanner(cfg)
    rh, rg, ph, pm = check_scene(*crossing_scene(offset), cfg.torch_dtype)[:4]
    with torch.no_grad():
        terms = planner.terms(rh, rg, ph, pm)
        risk = core.contact_risk(planner.settings(), terms)[0].numpy()
    ref = brute_force_risk(terms, cfg.contact_distance, planner.settings().safety_steps, weights)
    assert np.allclose(risk, ref, atol=1e-8, rtol=1e-7)
    assert ref.max() > 0.01  # the scene has real contact risk
    out = planner.plan(*crossing_scene(offset))
    feasible = ref[:cfg.num_robot_bases] <= cfg.max_collision_prob
    assert bool(out.feasible) == bool(feasible.any())
    assert float(out.risk) == pytest.approx(ref[int(out.robot_basis)], abs=1e-8)


@pytest.mark.parametrize("offset", [1.2, 1.6, 2.4, 3.5])
def test_star_argmax_over_the_feasible_set_equals_enumeration(offset):
    cfg = small_config()
    planner = SIGPPlanner(cfg)
    rh, rg, ph, pm = crossing_scene(offset)
    out = planner.plan(rh, rg, ph, pm)
    rh_, rg_, ph_, pm_ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:4]
    with torch.no_grad():
        terms = planner.terms(rh_, rg_, ph_, pm_)
    risk = brute_force_risk(terms, cfg.contact_distance, planner.settings().safety_steps)
    lw_r = terms.robot.log_w[0].numpy()
    lw_p = terms.peds.log_w[0].numpy()
    lam = terms.log_lambda[0].numpy()
    n_reg = cfg.num_robot_bases
    feasible = [l for l in range(n_reg) if risk[l] <= cfg.max_collision_prob]

    def alpha(l, ks):
        return lw_r[l] + sum(lw_p[i, k] + lam[l, i, k] for i, k in enumerate(ks))

    if feasible:
        cands = feasible
    else:  # the safest of all bases over the window, evasive included (near-ties by score)
        safety = brute_force_safety(terms, cfg.contact_distance, planner.settings().safety_steps)
        least = [l for l in range(len(risk)) if risk[l] <= risk.min() + 1e-3]
        best_safety = max(safety[l] for l in least)
        cands = [l for l in least if safety[l] >= best_safety - 1e-6]  # allowed_bases: ties within 1e-6 nats
    joint = [(alpha(l, ks), l) for l in cands for ks in itertools.product(range(lw_p.shape[1]), repeat=2)]
    best, best_l = max(joint)
    assert float(out.score) == pytest.approx(best, abs=1e-9)
    assert int(out.robot_basis) in cands
    assert bool(out.feasible) == bool(feasible)


def test_fallback_only_when_nothing_is_feasible():
    cfg = small_config()
    planner = SIGPPlanner(cfg)
    # nobody near: feasible, a regular basis that moves
    rh = line([0.0, 0.0], [1.0, 0.0])
    far = line([0.0, 9.0], [1.0, 0.0]).unsqueeze(0)
    out = planner.plan(rh, torch.tensor([8.0, 0.0], dtype=torch.float64), far)
    assert bool(out.feasible) and int(out.robot_basis) < cfg.num_robot_bases
    assert float(out.velocity.norm()) > 0.4
    # walled in by people walking into the robot: nothing regular is feasible
    wall = torch.stack([line([0.9, y], [-1.0, 0.0]) for y in (-1.0, -0.5, 0.0, 0.5, 1.0)])
    out = planner.plan(rh, torch.tensor([8.0, 0.0], dtype=torch.float64), wall)
    assert not bool(out.feasible)
    rh_, rg_, ph_, pm_ = check_scene(rh, torch.tensor([8.0, 0.0], dtype=torch.float64), wall, None,
                                     cfg.torch_dtype)[:4]
    with torch.no_grad():
        terms = planner.terms(rh_, rg_, ph_, pm_)
        risk = core.contact_risk(planner.settings(), terms)[0]
    safety = brute_force_safety(terms, cfg.contact_distance, planner.settings().safety_steps)
    least = risk.numpy() <= float(risk.min()) + 1e-3  # the least risky bases at their worst step ...
    assert bool(least[int(out.robot_basis)])
    assert safety[int(out.robot_basis)] >= safety[least].max() - 1e-5  # ... and of those the safest over the window
    assert safety[cfg.num_robot_bases:].max() > safety[:cfg.num_robot_bases].max()  # evasion helps here
    assert int(out.robot_basis) >= cfg.num_robot_bases  # so an evasive basis is taken
    assert float(out.risk) == pytest.approx(float(risk[int(out.robot_basis)]), abs=1e-9)


@pytest.mark.parametrize("case", ["standing-ahead", "cut-in-side", "from-behind"])
def test_people_standing_cutting_in_and_from_behind(case):
    """Default planner: the plan is feasible with risk within the bound and the
    robot keeps moving, or (nothing feasible) it takes the least risky basis."""
    cfg = SIGPConfig(dtype="float64")
    planner = SIGPPlanner(cfg)
    rh = line([0.0, 0.0], [1.0, 0.0])
    goal = torch.tensor([8.0, 0.0], dtype=torch.float64)
    person = {"standing-ahead": line([1.6, 0.0], [0.0, 0.0]),
              "cut-in-side": line([1.3, -1.3], [0.0, 1.4]),
              "from-behind": line([-1.2, 0.15], [1.8, 0.0])}[case].unsqueeze(0)
    out = planner.plan(rh, goal, person)
    rh_, rg_, ph_, pm_ = check_scene(rh, goal, person, None, cfg.torch_dtype)[:4]
    with torch.no_grad():
        terms = planner.terms(rh_, rg_, ph_, pm_)
        risk = core.contact_risk(planner.settings(), terms)[0]
        safety = core.window_log_free(planner.settings(), terms)[0].sum(-1)
    if bool(out.feasible):
        assert float(out.risk) <= cfg.max_collision_prob + 1e-12
        assert int(out.robot_basis) < cfg.num_robot_bases and float(out.velocity.norm()) > 0.1
    else:
        least = risk <= risk.min() + 1e-3
        assert bool(least[int(out.robot_basis)])
        assert float(safety[int(out.robot_basis)]) >= float(safety[least].max()) - 1e-6
    # the basis straight at the person (full speed, no lateral offset) would be riskier
    if case == "standing-ahead":
        assert bool(out.feasible)
        straight = [i for i, (sp, la) in enumerate(itertools.product(cfg.robot_speeds, cfg.robot_laterals))
                    if sp == 1.0 and abs(la) < 0.3]
        assert float(risk[straight].min()) > cfg.max_collision_prob


def test_no_freeze_while_a_regular_basis_is_feasible():
    planner = SIGPPlanner(SIGPConfig())
    gen = torch.Generator().manual_seed(0)
    from sigp_torch.export import parity_scene

    seen = 0
    for _ in range(60):
        rh, rg, ph, pm = parity_scene(gen, int(torch.randint(0, 12, (1,), generator=gen)))
        if float((rg - rh[-1]).norm()) < 2.0:
            continue
        out = planner.plan(rh, rg, ph, pm)
        if bool(out.feasible):
            seen += 1
            assert int(out.robot_basis) < planner.config.num_robot_bases
            assert float(out.velocity.norm()) > 0.1 * planner.config.max_speed
    assert seen > 20


def test_constraint_off_is_the_unconstrained_star():
    from sigp_torch.select import argmax_star

    planner = SIGPPlanner(small_config(safety_horizon=0.0))
    rh, rg, ph, pm = crossing_scene(1.2)
    out = planner.plan(rh, rg, ph, pm)
    with torch.no_grad():
        t = planner.terms(*check_scene(rh, rg, ph, pm, torch.float64)[:4], with_evasive=False)
    l_idx, k_idx, score = argmax_star(t.robot.log_w, t.peds.log_w, t.log_lambda, t.valid)
    assert int(out.robot_basis) == int(l_idx[0]) and float(out.score) == pytest.approx(float(score[0]), abs=1e-12)
    assert bool(out.feasible) and float(out.risk) == 0.0


def test_bad_constraint_config():
    with pytest.raises(ValueError, match="max_collision_prob"):
        SIGPConfig(max_collision_prob=0.0)
    with pytest.raises(ValueError, match="safety_horizon"):
        SIGPConfig(safety_horizon=-1.0)
    with pytest.raises(ValueError, match="risk_weights"):
        SIGPConfig(risk_weights="posterior")
    with pytest.raises(ValueError, match="evasive_moves"):
        SIGPConfig(evasive_moves=((0.0, 1.0),))


# ------------------------------------------------------------ soft_plan
def close_ahead_scene():
    rh = line([0.0, 0.0], [1.0, 0.0])
    peds = torch.stack((line([2.2, -0.9], [0.0, 0.8]), line([3.5, 0.4], [-0.7, 0.0])))
    return rh, torch.tensor([8.0, 0.0], dtype=torch.float64), peds, torch.ones(2, 8, dtype=torch.bool)


def test_soft_plan_tends_to_plan():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    for scene in (close_ahead_scene(), crossing_scene(1.6)):
        hard = planner.plan(*scene)
        soft = planner.soft_plan(*scene, temperature=1e-4)
        assert torch.allclose(soft.velocity.detach(), hard.velocity, atol=1e-6)
        warm = planner.soft_plan(*scene, temperature=1.0)
        assert float(warm.velocity.detach().norm()) <= planner.config.max_speed + 1e-9


def test_soft_plan_gradient_matches_finite_differences():
    planner = SIGPPlanner(SIGPConfig(dtype="float64", pointwise_method="exact"))
    rh, rg, ph, pm = close_ahead_scene()
    c = torch.tensor([0.3, 1.0], dtype=torch.float64)

    def f(peds):
        return (planner.soft_plan(rh, rg, peds, pm, temperature=0.5).velocity * c).sum()

    x = ph.clone().requires_grad_(True)
    f(x).backward()
    grad = x.grad
    assert float(grad.abs().max()) > 1e-4  # the command reacts to the people
    h = 1e-6
    num = torch.zeros_like(ph)
    with torch.no_grad():
        for idx in itertools.product(range(ph.shape[0]), range(ph.shape[1] - 4, ph.shape[1]), range(2)):
            e = torch.zeros_like(ph)
            e[idx] = h
            num[idx] = (f(ph + e) - f(ph - e)) / (2 * h)
    sel = num != 0
    assert bool(sel.any())
    rel = float(((grad - num).abs()[sel] / num.abs()[sel].clamp_min(1e-3)).max())
    assert rel <= 1e-4, rel


def test_soft_plan_gradients_reach_every_parameter_finite():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    rh, rg, ph, pm = close_ahead_scene()
    ph = ph.clone()
    ph[1, -1] = rh[-1] + torch.tensor([0.35, 0.0], dtype=torch.float64)  # in contact now: coincident-ish means
    ph = ph.requires_grad_(True)
    rh = rh.clone().requires_grad_(True)
    out = planner.soft_plan(rh, rg, ph, pm, temperature=0.3)
    (out.velocity.sum() + out.score).backward()
    for name, p in planner.named_parameters():
        assert p.grad is not None, name
        assert bool(torch.isfinite(p.grad).all()), name
    assert bool(torch.isfinite(ph.grad).all()) and bool(torch.isfinite(rh.grad).all())
    assert float(rh.grad.abs().sum()) > 0


def test_soft_plan_bad_temperature():
    with pytest.raises(ValueError, match="temperature"):
        SIGPPlanner().soft_plan(*close_ahead_scene(), temperature=0.0)
