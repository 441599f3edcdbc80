"""GP bases conditioned once per shared factor (``posterior.gp_condition_shared``).

The intentions of one pedestrian share its conditioning times, noises and
mask, and a robot speed's laterals share theirs: the bases factorise each
shared kernel matrix once. Each basis must equal the per-trajectory
conditioning (``gp_condition_hyper``, itself checked against scipy in
test_posterior.py) of that intention alone, as the bases were built before;
on CPU the results are bit-identical (same factor, same batched products).
"""
import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.bases import (expand_flexibility, future_times, goal_frame, history_times, last_observed,
                              pedestrian_bases_hyper, robot_bases_hyper)
from sigp_torch.kernels import TimeKernel
from sigp_torch.posterior import gp_condition_hyper, gp_condition_shared

DTYPES = [torch.float32, torch.float64]


def close(a, b, dtype):
    if dtype == torch.float64:
        return torch.allclose(a, b, rtol=1e-12, atol=1e-12)
    return torch.allclose(a, b, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("masked", [True, False])
def test_shared_conditioning_equals_each_trajectory_alone(rng, dtype, masked):
    hyper = TimeKernel().to(dtype).hyper().detach()
    b, r, c, t = 3, 5, 7, 6
    t_c = torch.tensor(np.sort(rng.uniform(0.0, 3.0, (b, c)), -1), dtype=dtype)
    y = torch.tensor(rng.normal(size=(b, r, c, 2)), dtype=dtype)
    noise = torch.tensor(rng.uniform(0.01, 0.3, (b, c)), dtype=dtype)
    mask = torch.tensor(rng.random((b, c)) < 0.7) if masked else None
    w = torch.tensor(rng.random((b, c)) < 0.5)
    t_p = torch.tensor(np.sort(rng.uniform(3.0, 6.0, t)), dtype=dtype)
    mean, cov, ll = gp_condition_shared(hyper, t_c, y, noise, mask, w, t_p)
    assert mean.shape == (b, r, t, 2) and cov.shape == (b, t, t) and ll.shape == (b, r)
    full = torch.ones(b, c, dtype=torch.bool) if mask is None else mask
    for j in range(r):
        m1, c1, l1 = gp_condition_hyper(hyper, t_c, y[:, j], noise, full, w, t_p.expand(b, t))
        assert close(mean[:, j], m1, dtype) and close(cov, c1, dtype) and close(ll[:, j], l1, dtype)
    # no weighted points: log-likelihood 0; without the covariance: the same means
    m2, c2, l2 = gp_condition_shared(hyper, t_c, y, noise, mask, None, t_p, False, False)
    assert torch.equal(m2, mean) and c2.numel() == 0 and bool((l2 == 0).all())


def _pedestrian_bases_one_by_one(hyper, history, mask, dt, horizon, goals, goal_noise, flex, log_flex_prior,
                                 log_prior):
    """Each intention conditioned alone (the construction before the shared factor)."""
    dtype = history.dtype
    m = history.shape[-2]
    ref = last_observed(history, mask)
    centred = history - ref.unsqueeze(-2)
    t_hist = history_times(m, dt, dtype, history.device)
    t_fut = future_times(m, horizon, dt, dtype, history.device)
    n_int = goals.shape[-2]
    bshape = list(mask.shape[:-1]) + [n_int]
    t_cond = torch.cat((t_fut[-1:], t_hist)).expand(bshape + [m + 1])
    y_cond = torch.cat(((goals - ref.unsqueeze(-2)).unsqueeze(-2), centred.unsqueeze(-3).expand(bshape + [m, 2])), -2)
    n_cond = torch.cat((torch.full(bshape + [1], goal_noise ** 2, dtype=dtype),
                        hyper[3].expand(mask.shape).unsqueeze(-2).expand(bshape + [m])), -1)
    c_mask = torch.cat((torch.ones(bshape + [1], dtype=torch.bool), mask.unsqueeze(-2).expand(bshape + [m])), -1)
    weighted = torch.cat((torch.zeros(bshape + [1], dtype=torch.bool), torch.ones(bshape + [m], dtype=torch.bool)), -1)
    mean, cov, loglik = gp_condition_hyper(hyper, t_cond, y_cond, n_cond, c_mask, weighted,
                                           t_fut.expand(bshape + [horizon]))
    return expand_flexibility(mean + ref.unsqueeze(-2).unsqueeze(-2), cov, loglik + log_prior, flex, log_flex_prior)


@pytest.mark.parametrize("dtype", DTYPES)
def test_pedestrian_bases_equal_each_intention_conditioned_alone(rng, dtype):
    hyper = TimeKernel().to(dtype).hyper().detach()
    b, n, m, i, horizon = 2, 5, 8, 6, 12
    hist = torch.tensor(rng.normal(size=(b, n, m, 2)).cumsum(-2) * 0.3, dtype=dtype)
    mask = torch.tensor(rng.random((b, n, m)) < 0.8)
    mask[0, 1] = False  # never seen: finite dummy bases
    goals = torch.tensor(rng.normal(size=(b, n, i, 2)) * 3.0, dtype=dtype)
    log_prior = torch.tensor(rng.normal(size=(b, n, i)), dtype=dtype)
    flex = torch.tensor([0.1, 0.3, 1.0], dtype=dtype)
    lfp = torch.log_softmax(torch.tensor([0.2, 0.0, -0.5], dtype=dtype), -1)
    got = pedestrian_bases_hyper(hyper, hist, mask, 0.4, horizon, goals, 0.5, flex, lfp, log_prior)
    want = _pedestrian_bases_one_by_one(hyper, hist, mask, 0.4, horizon, goals, 0.5, flex, lfp, log_prior)
    for a, w in zip(got, want):
        assert a.shape == w.shape and close(a, w, dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_robot_bases_equal_each_intention_conditioned_alone(rng, dtype):
    hyper = TimeKernel().to(dtype).hyper().detach()
    hist = torch.tensor([[0.0, -0.4], [0.05, 0.0]], dtype=dtype).expand(3, 2, 2).clone()
    goal = torch.tensor([[0.0, 9.0], [1.0, 1.0], [0.05, 0.0]], dtype=dtype)  # far, near, at the goal
    speeds = torch.tensor([0.25, 0.5, 1.0], dtype=dtype)
    laterals = torch.tensor([-1.0, 0.0, 0.7, 2.0], dtype=dtype)
    flex = torch.tensor([0.25, 0.6], dtype=dtype)
    lfp = torch.log_softmax(torch.zeros(2, dtype=dtype), -1)
    got = robot_bases_hyper(hyper, hist, goal, 0.4, 12, 1.0, speeds, laterals, 0.1, 0.3, flex, lfp, 6.0)
    # the same with each lateral alone: every speed's factor is the same for any lateral
    for q in range(laterals.shape[0]):
        one = robot_bases_hyper(hyper, hist, goal, 0.4, 12, 1.0, speeds, laterals[q:q + 1], 0.1, 0.3, flex, lfp, 6.0)
        sel = torch.tensor([(p * laterals.shape[0] + q) * 2 + s for p in range(3) for s in range(2)])
        for a, w in ((got.mean, one.mean), (got.cov, one.cov), (got.var, one.var)):
            assert close(a.index_select(1, sel), w, dtype)
        assert close(got.intent_loglik.reshape(3, 3, 4)[..., q], one.intent_loglik, dtype)
    # a frame given is the frame computed
    again = robot_bases_hyper(hyper, hist, goal, 0.4, 12, 1.0, speeds, laterals, 0.1, 0.3, flex, lfp, 6.0,
                              frame=goal_frame(hist, goal))
    assert all(torch.equal(a, w) for a, w in zip(got, again))


def test_planner_bases_are_finite_with_gradients():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    hist = torch.tensor([[[0.0, 2.0], [0.1, 2.0], [0.2, 2.0]]], dtype=torch.float64, requires_grad=True)
    mask = torch.ones(1, 3, dtype=torch.bool)
    bases = planner.pedestrian_bases(hist.unsqueeze(0), mask.unsqueeze(0))
    (bases.mean.sum() + bases.cov.sum() + bases.log_w.sum()).backward()
    assert bool(torch.isfinite(hist.grad).all()) and float(hist.grad.abs().sum()) > 0
