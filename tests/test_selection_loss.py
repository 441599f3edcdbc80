"""The selection-aware loss terms of ``JointNLL``: posterior-expected displacement and the anchor regression."""
from __future__ import annotations

import itertools
import math

import pytest
import torch

from sigp_torch import HeuristicProposer, SIGPPlanner
from sigp_torch.learn import JointNLL, LearnedProposer, anchor_displacement, anchor_regression, expected_displacement
from sigp_torch.proposer import _fan_offsets

from test_learn import tiny_config, tiny_planner, tiny_window

OBS = 4


def brute_force_intent_posterior(terms) -> dict:
    """``p(intention of crowd member i = j)`` by enumerating every joint basis (l, k_1..k_n)."""
    r, p, lam, valid = terms.robot, terms.peds, terms.log_lambda, terms.valid
    big_l, k = r.log_w.shape[-1], p.log_w.shape[-1]
    s = int(terms.ped_flex.shape[0])
    crowd = [i for i in range(valid.shape[-1]) if bool(valid[0, i])]
    lw_r, lw_p, lam_l = r.log_w[0].tolist(), p.log_w[0].tolist(), lam[0].tolist()
    mass = {(i, j): 0.0 for i in crowd for j in range(k // s)}
    z = 0.0
    for l in range(big_l):
        for ks in itertools.product(range(k), repeat=len(crowd)):
            la = lw_r[l] + sum(lw_p[i][ki] + lam_l[l][i][ki] for i, ki in zip(crowd, ks))
            w = math.exp(la)
            z += w
            for i, ki in zip(crowd, ks):
                mass[(i, ki // s)] += w
    return {key: v / z for key, v in mass.items()}


def score_of(mean: torch.Tensor, truth: torch.Tensor) -> float:
    """(ADE + FDE) / 2 of one ``(T, 2)`` mean, by an explicit loop."""
    errs = [math.hypot(float(mean[t, 0] - truth[t, 0]), float(mean[t, 1] - truth[t, 1])) for t in range(mean.shape[0])]
    return 0.5 * (sum(errs) / len(errs) + errs[-1])


def _setup():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    with torch.no_grad():
        out = JointNLL(planner)(pos, mask, am, OBS)
    return planner, pos, mask, out


def _posterior(out):
    """The joint terms, the enumerated intention posterior, ``S`` and ``I``."""
    terms = out["terms"]
    s = int(terms.ped_flex.shape[0])
    return terms, brute_force_intent_posterior(terms), s, terms.peds.mean.shape[-3] // s


def test_expected_displacement_matches_enumeration():
    planner, pos, mask, out = _setup()
    terms, post, s, n_int = _posterior(out)
    with torch.no_grad():
        value, full = expected_displacement(terms, out["crowd_future"], out["crowd_future_mask"])
    # crowd member 1 (window agent 2) misses a future step; 3 is padding
    assert full.tolist() == [[True, False, True, False]]
    for i in (0, 2):
        truth = pos[0, i + 1, OBS:]
        ref = sum(post[(i, j)] * score_of(terms.peds.mean[0, i, j * s], truth) for j in range(n_int))
        assert float(value[0, i]) == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert float(value[0, 1]) == 0.0 and float(value[0, 3]) == 0.0


def test_cold_selection_term_is_the_error_of_the_most_likely_intention():
    planner, pos, mask, out = _setup()
    terms, post, s, n_int = _posterior(out)
    with torch.no_grad():
        value, _ = expected_displacement(terms, out["crowd_future"], out["crowd_future_mask"], temperature=1e-4)
    for i in (0, 2):
        probs = [post[(i, j)] for j in range(n_int)]
        top = max(range(n_int), key=lambda j: probs[j])
        assert sorted(probs)[-1] > sorted(probs)[-2] * 1.01  # a clear winner: the limit is exact
        ref = score_of(terms.peds.mean[0, i, top * s], pos[0, i + 1, OBS:])
        assert float(value[0, i]) == pytest.approx(ref, rel=1e-6)


def test_anchor_displacement_is_the_anchor_intentions_error():
    planner, pos, mask, out = _setup()
    terms = out["terms"]
    a = planner.proposer.anchor_index
    s = int(terms.ped_flex.shape[0])
    with torch.no_grad():
        value, full = anchor_displacement(terms, out["crowd_future"], out["crowd_future_mask"], a)
    for i in (0, 2):
        ref = score_of(terms.peds.mean[0, i, a * s], pos[0, i + 1, OBS:])
        assert float(value[0, i]) == pytest.approx(ref, rel=1e-9)
    assert full.tolist() == [[True, False, True, False]]


def test_loss_adds_the_weighted_terms_and_their_gradients_reach_the_proposer():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    plain = JointNLL(planner)(pos, mask, am, OBS)
    obj = JointNLL(planner, selection_weight=3.0, selection_temperature=0.5, anchor_weight=2.0)
    out = obj(pos, mask, am, OBS)
    terms = out["terms"]
    sel, full = expected_displacement(terms, out["crowd_future"], out["crowd_future_mask"], 0.5)
    anc, _ = anchor_displacement(terms, out["crowd_future"], out["crowd_future_mask"], planner.proposer.anchor_index)
    n_full = float(full.sum())
    assert n_full == 2.0
    assert out["nll"].item() == pytest.approx(plain["nll"].item(), rel=1e-12)
    assert out["selection"].item() == pytest.approx(sel.sum().item() / n_full, rel=1e-12)
    assert out["anchor"].item() == pytest.approx(anc.sum().item() / n_full, rel=1e-12)
    assert out["loss"].item() == pytest.approx(plain["nll"].item() + 3.0 * out["selection"].item()
                                               + 2.0 * out["anchor"].item(), rel=1e-12)
    # the extra terms alone move the proposer's goal and prior outputs
    planner.zero_grad()
    (out["loss"] - out["nll"]).backward()
    g = planner.proposer.head.weight.grad
    assert g is not None and float(g.abs().sum()) > 0.0


def test_anchor_index_is_the_straight_constant_velocity_goal():
    for n in (1, 2, 5, 20, 23):
        prop = LearnedProposer(n, hidden=4, history=4, social=False)
        fan = _fan_offsets(n)
        assert fan[prop.anchor_index].tolist() == [1.0, 0.0]
    assert LearnedProposer(20, hidden=4, history=4, social=False).anchor_index == 12


def test_bad_loss_weights_are_rejected():
    planner = tiny_planner()
    with pytest.raises(ValueError, match="selection_weight"):
        JointNLL(planner, selection_weight=-1.0)
    with pytest.raises(ValueError, match="selection_weight"):
        JointNLL(planner, selection_weight=float("nan"))
    with pytest.raises(ValueError, match="selection_temperature"):
        JointNLL(planner, selection_temperature=0.0)
    with pytest.raises(ValueError, match="anchor_weight"):
        JointNLL(planner, anchor_weight=-0.5)
    heur = SIGPPlanner(tiny_config())
    assert isinstance(heur.proposer, HeuristicProposer)
    with pytest.raises(ValueError, match="anchor_index"):
        JointNLL(heur, anchor_weight=1.0)


def test_anchor_regression_is_the_full_bases_anchor_error_of_complete_agents():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    value, count = anchor_regression(planner, pos, mask, am, OBS)
    # reference: every window agent as a pedestrian, all bases, the anchor's mean
    m = planner.config.history
    hmask = mask[..., OBS - m:OBS] & am.unsqueeze(-1)
    hist = pos[:, :, OBS - m:OBS] * hmask.unsqueeze(-1).to(pos.dtype)
    with torch.no_grad():
        full_bases = planner.pedestrian_bases(hist, hmask)
    s = planner.raw_ped_flex.shape[0]
    a = planner.proposer.anchor_index
    complete = [i for i in range(pos.shape[1]) if bool(mask[0, i].all()) and bool(am[0, i])]
    assert complete == [0, 3]  # agent 1 misses a history step, 2 a future step, 4 is padding
    ref = sum(score_of(full_bases.mean[0, i, a * s], pos[0, i, OBS:]) for i in complete) / len(complete)
    assert int(count) == 2
    assert value.item() == pytest.approx(ref, rel=1e-9)
    value.backward()
    assert float(planner.proposer.head.weight.grad.abs().sum()) > 0.0
    # the regression fits the proposer only; the kernel is the likelihood's
    assert planner.ped_kernel.raw_acceleration.grad is None


def test_detached_anchor_is_moved_by_the_regression_only():
    """With ``detach_anchor`` the likelihood and selection terms do not move the
    anchor goal (its head rows get no gradient from them) but still set its prior."""
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    a = planner.proposer.anchor_index
    obj = JointNLL(planner, selection_weight=2.0, selection_temperature=0.5, anchor_weight=1.0, detach_anchor=True)
    out = obj(pos, mask, am, OBS)
    assert planner.proposer.detach_anchor is False  # switched back after the call
    planner.zero_grad()
    (out["nll"] + 2.0 * out["selection"]).backward()
    g = planner.proposer.head.weight.grad.reshape(-1, 5, planner.proposer.head.weight.shape[-1])
    assert float(g[a, :4].abs().max()) == 0.0  # goal outputs of the anchor
    assert float(g[a, 4].abs().max()) > 0.0  # its log-prior logit
    other = 1 - a if a in (0, 1) else 0
    assert float(g[other, :4].abs().max()) > 0.0
    # the anchor term is the window-wide regression, and it does move the anchor goal
    ref, _ = anchor_regression(planner, pos, mask, am, OBS)
    assert out["anchor"].item() == pytest.approx(ref.item(), rel=1e-12)
    planner.zero_grad()
    out = obj(pos, mask, am, OBS)
    out["anchor"].backward()
    g = planner.proposer.head.weight.grad.reshape(-1, 5, planner.proposer.head.weight.shape[-1])
    assert float(g[a, :4].abs().max()) > 0.0
    # same values as without detaching
    plain = JointNLL(planner, selection_weight=2.0, selection_temperature=0.5, anchor_weight=1.0)(pos, mask, am, OBS)
    assert out["nll"].item() == pytest.approx(plain["nll"].item(), rel=1e-12)
    with pytest.raises(ValueError, match="detach_anchor"):
        JointNLL(planner, detach_anchor=True)
