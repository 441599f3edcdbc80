"""The opt-in ``horizon_risk_weight`` term of the selection.

Reference: enumeration of every joint basis in float64 with Python loops over
the robot basis, each person's basis and ``math.exp`` sums for the prior
mixture, from the overlaps of a planner with the term off (``log Lambda`` is
tested against scipy in test_overlap.py); parity of the scripted and exported
modules with the eager plan.
"""
import itertools
import math

import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import export as E
from sigp_torch.validate import check_scene

from test_feasibility import line, small_config  # the same small planner and straight tracks


def small(**kw):
    """``test_feasibility``'s small float64 planner without the chance constraint and fallbacks."""
    return small_config(safety_horizon=0.0, evasive_moves=(), escape_headings=0, **kw)


def scene():
    """Robot walking +x to (8, 0); one person walking head-on just off its line,
    one crossing ahead from below, one standing off to the side."""
    rh = line([0.0, 0.0], [1.0, 0.0])
    peds = torch.stack((line([3.0, 0.2], [-1.0, 0.0]), line([2.0, -1.5], [0.0, 1.0]), line([6.0, 3.0], [0.0, 0.0])))
    return rh, torch.tensor([8.0, 0.0], dtype=torch.float64), peds, torch.ones(3, 8, dtype=torch.bool)


def brute_force(planner_off, gamma, rh, rg, ph, pm):
    """Best joint basis of ``log w_l + sum_i (log w_ik_i + beta log Lambda_lik_i)
    + gamma sum_i log sum_k w_ik Lambda_lik`` by enumeration."""
    beta = planner_off.config.interaction_weight
    rh1, rg1, ph1, pm1 = check_scene(rh, rg, ph, pm, planner_off.config.torch_dtype)[:4]
    with torch.no_grad():
        t = planner_off.terms(rh1, rg1, ph1, pm1, with_evasive=False)
    lw_r = t.robot.log_w[0].tolist()
    lw_p = t.peds.log_w[0].tolist()
    lam = (t.log_lambda[0] / beta).tolist()  # unweighted log Lambda, (L, n, K)
    n, k_all = len(lw_p), len(lw_p[0])
    best = (-math.inf, None, None)
    for l in range(len(lw_r)):
        extra = sum(math.log(sum(math.exp(lw_p[i][k] + lam[l][i][k]) for k in range(k_all))) for i in range(n))
        for ks in itertools.product(range(k_all), repeat=n):
            val = lw_r[l] + gamma * extra + sum(lw_p[i][ks[i]] + beta * lam[l][i][ks[i]] for i in range(n))
            if val > best[0]:
                best = (val, l, ks)
    return best


@pytest.mark.parametrize("gamma", [0.7, 3.0, 12.0])
def test_star_argmax_equals_enumeration(gamma):
    rh, rg, ph, pm = scene()
    off = SIGPPlanner(small()).eval()
    on = SIGPPlanner(small(horizon_risk_weight=gamma)).eval()
    val, l_ref, ks_ref = brute_force(off, gamma, rh, rg, ph, pm)
    with torch.no_grad():
        out = on.plan(rh, rg, ph, pm)
    assert int(out.robot_basis) == l_ref
    assert tuple(out.ped_bases.tolist()) == ks_ref
    assert float(out.score) == pytest.approx(val, rel=1e-10, abs=1e-10)


def test_the_term_changes_the_choice_and_zero_is_off():
    """On this scene the term moves the choice (so the test above can fail), and 0 is the default planner."""
    rh, rg, ph, pm = scene()
    off = SIGPPlanner(small()).eval()
    with torch.no_grad():
        base = off.plan(rh, rg, ph, pm)
        zero = SIGPPlanner(small(horizon_risk_weight=0.0)).eval().plan(rh, rg, ph, pm)
        chosen = {int(SIGPPlanner(small(horizon_risk_weight=g)).eval().plan(rh, rg, ph, pm).robot_basis)
                  for g in (0.7, 3.0, 12.0)}
    assert torch.equal(base.velocity, zero.velocity) and torch.equal(base.score, zero.score)
    assert chosen - {int(base.robot_basis)}, "the term never changed the robot basis on this scene"


def test_unobserved_person_counts_for_nothing():
    rh, rg, ph, pm = scene()
    on = SIGPPlanner(small(horizon_risk_weight=3.0)).eval()
    pm_hidden = pm.clone()
    pm_hidden[2] = False
    with torch.no_grad():
        hidden = on.plan(rh, rg, ph, pm_hidden)
        removed = on.plan(rh, rg, ph[:2], pm[:2])
    assert int(hidden.robot_basis) == int(removed.robot_basis)
    assert float(hidden.score) == pytest.approx(float(removed.score), rel=1e-12, abs=1e-12)


def test_soft_plan_tends_to_the_plan():
    rh, rg, ph, pm = scene()
    on = SIGPPlanner(small(horizon_risk_weight=3.0)).eval()
    with torch.no_grad():
        hard = on.plan(rh, rg, ph, pm)
        soft = on.soft_plan(rh, rg, ph, pm, temperature=1e-3)
    torch.testing.assert_close(soft.velocity, hard.velocity, rtol=1e-6, atol=1e-8)


def test_scripted_and_exported_parity():
    on = SIGPPlanner(SIGPConfig(dtype="float64", horizon_risk_weight=4.0)).eval()
    res = E.parity(on, E.export_torchscript(on), scenes=6, seed=11, max_n=12, rtol=1e-10)
    assert res["ok"], res["mismatches"]
    gen = torch.Generator().manual_seed(3)
    module = E.export_torchscript(on)
    program = E.export_program(on).module()
    for n in (0, 3, 9):
        rh, rg, ph, pm = E.parity_scene(gen, n, dtype=torch.float64, m=8, m_r=1)
        with torch.no_grad():
            ref = on.plan(rh, rg, ph, pm)
            for run in (module, program):
                vel, mean, l_idx, k_idx, score, feasible, risk = run(rh, rg, ph, pm)[:7]
                assert int(l_idx) == int(ref.robot_basis)
                torch.testing.assert_close(vel, ref.velocity, rtol=1e-10, atol=1e-12)
                torch.testing.assert_close(score, ref.score, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("bad", [-0.5, float("inf"), float("nan")])
def test_bad_weight_names_the_field(bad):
    with pytest.raises(ValueError, match="horizon_risk_weight"):
        SIGPConfig(horizon_risk_weight=bad)


def test_training_terms_carry_the_term():
    """``learn.joint_terms`` (the training path) gives the planner's regular terms,
    the reweighted robot log-weights included; with the term off they differ from on."""
    from sigp_torch.learn import joint_terms

    rh, rg, ph, pm = scene()
    on = SIGPPlanner(small(horizon_risk_weight=3.0)).eval()
    off = SIGPPlanner(small()).eval()
    b = lambda t: t.unsqueeze(0)  # noqa: E731
    with torch.no_grad():
        tr = joint_terms(on, b(rh), b(rg), b(ph), b(pm))
        pl = on.terms(*check_scene(rh, rg, ph, pm, on.config.torch_dtype)[:4], with_evasive=False)
        tr_off = joint_terms(off, b(rh), b(rg), b(ph), b(pm))
    torch.testing.assert_close(tr.robot.log_w, pl.robot.log_w, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(tr.log_lambda, pl.log_lambda, rtol=1e-12, atol=1e-12)
    assert not torch.allclose(tr.robot.log_w, tr_off.robot.log_w)


def test_gradients_finite_with_a_hidden_person():
    """The soft plan's gradient through the term is finite for every parameter and
    the positions, with one pedestrian never observed (its row masked)."""
    rh, rg, ph, pm = scene()
    pm = pm.clone()
    pm[2] = False
    on = SIGPPlanner(small(horizon_risk_weight=3.0))
    ph = ph.clone().requires_grad_(True)
    out = on.soft_plan(rh, rg, ph, pm, temperature=0.5)
    out.velocity.sum().backward()
    assert torch.isfinite(ph.grad).all()
    grads = [p.grad for p in on.parameters() if p.requires_grad]
    assert grads and all(g is not None and torch.isfinite(g).all() for g in grads)
