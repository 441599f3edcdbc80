"""GP posterior (sigp_torch.gp_condition + TimeKernel) against a dense float64
numpy/scipy reference, and gradients through the whole differentiable chain.

The reference builds the kernel from its documented formula,
``k(s, t) = pos^2 + vel^2 s t + acc min(s,t)^2 (3 max(s,t) - min(s,t)) / 6``
(hyperparameters = softplus of the raw parameters), adds each point's noise
variance on the diagonal, drops masked points, and conditions with
``scipy.linalg`` (no jitter, no Cholesky sharing with the code under test).
"""
import math

import numpy as np
import pytest
import scipy.linalg as sla
import torch
from scipy.stats import multivariate_normal

import sigp_torch
from sigp_torch.overlap import log_overlap_marginals

F64 = torch.float64


def softplus(x):
    return float(np.logaddexp(0.0, float(x)))


def make_kernel(rng):
    k = sigp_torch.TimeKernel(position_scale=float(rng.uniform(1.0, 10.0)),
                              velocity_scale=float(rng.uniform(0.3, 2.0)),
                              acceleration=float(rng.uniform(0.05, 1.0)),
                              noise_scale=float(rng.uniform(0.1, 0.3)))
    return k.double()


def hyper_of(kernel):
    pos = softplus(kernel.raw_position_scale.item())
    vel = softplus(kernel.raw_velocity_scale.item())
    acc = softplus(kernel.raw_acceleration.item())
    return pos, vel, acc


def k_ref(s, t, kernel):
    pos, vel, acc = hyper_of(kernel)
    s = np.asarray(s)[:, None]
    t = np.asarray(t)[None, :]
    lo = np.minimum(s, t)
    hi = np.maximum(s, t)
    return pos ** 2 + vel ** 2 * s * t + acc * lo ** 2 * (3 * hi - lo) / 6.0


def ref_posterior(kernel, t_c, y_c, noise, t_p):
    """Dense posterior mean (T, 2), covariance (T, T) of the observed points only."""
    kcc = k_ref(t_c, t_c, kernel) + np.diag(noise)
    kpc = k_ref(t_p, t_c, kernel)
    kpp = k_ref(t_p, t_p, kernel)
    mean = kpc @ sla.solve(kcc, y_c, assume_a="pos")
    cov = kpp - kpc @ sla.solve(kcc, kpc.T, assume_a="pos")
    return mean, cov


def ref_logpdf(kernel, t_c, y_c, noise):
    """log N(y_c; 0, K + diag(noise)), both coordinates summed (0 for no point)."""
    if len(t_c) == 0:
        return 0.0
    c = k_ref(t_c, t_c, kernel) + np.diag(noise)
    return sum(multivariate_normal(np.zeros(len(t_c)), c).logpdf(y_c[:, d]) for d in range(2))


def random_points(rng, c):
    t_c = np.sort(rng.uniform(0.0, 4.0, c))
    y_c = np.cumsum(rng.normal(0, 0.5, (c, 2)), 0)
    noise = rng.uniform(0.01, 0.2, c)
    return t_c, y_c, noise


# float64 factorises K + diag(noise) without jitter when it is positive
# definite (numerics.cholesky_jitter), as here (noise variances >= 0.01 m^2):
# measured agreement with the reference ~2e-12. (With the former 1e-10 x mean
# diagonal jitter the results moved by up to ~6e-7: these tolerances would
# notice a jitter that large.)
TOL = (1e-9, 1e-9)  # rtol, atol on means (m) and covariances (m^2)
TOL_LL = (1e-9, 1e-9)  # on log-likelihoods (nats)


def close(a, b, rtol, atol):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape
    err = np.abs(a - b)
    assert (err <= atol + rtol * np.abs(b)).all(), f"max err {err.max():.3g}"


def test_gp_condition_matches_dense_reference(rng):
    for _ in range(30):
        kernel = make_kernel(rng)
        c, t = int(rng.integers(1, 10)), int(rng.integers(1, 13))
        t_c, y_c, noise = random_points(rng, c)
        t_p = np.sort(rng.uniform(0.0, 6.0, t))
        mask = np.ones(c, bool)
        mean, cov, _ = sigp_torch.gp_condition(kernel, torch.tensor(t_c), torch.tensor(y_c), torch.tensor(noise),
                                               torch.tensor(mask), torch.tensor(mask), torch.tensor(t_p))
        r_mean, r_cov = ref_posterior(kernel, t_c, y_c, noise, t_p)
        assert mean.shape == (t, 2) and cov.shape == (t, t)
        close(mean.detach(), r_mean, *TOL)
        close(cov.detach(), r_cov, *TOL)
        assert torch.equal(cov, cov.transpose(-1, -2))


def test_gp_condition_masked_points_equal_dropping_them(rng):
    for _ in range(30):
        kernel = make_kernel(rng)
        c, t = int(rng.integers(2, 10)), 6
        t_c, y_c, noise = random_points(rng, c)
        t_p = np.sort(rng.uniform(0.0, 6.0, t))
        mask = rng.random(c) < 0.6
        # what sits in masked slots must not matter
        y_bad = y_c.copy()
        y_bad[~mask] = rng.normal(0, 1e3, ((~mask).sum(), 2))
        t_bad = t_c.copy()
        t_bad[~mask] = rng.uniform(0, 50, (~mask).sum())
        n_bad = noise.copy()
        n_bad[~mask] = rng.uniform(1e-6, 1e3, (~mask).sum())
        w = np.ones(c, bool)
        mean, cov, ll = sigp_torch.gp_condition(kernel, torch.tensor(t_bad), torch.tensor(y_bad), torch.tensor(n_bad),
                                                torch.tensor(mask), torch.tensor(w), torch.tensor(t_p))
        if mask.any():
            r_mean, r_cov = ref_posterior(kernel, t_c[mask], y_c[mask], noise[mask], t_p)
        else:  # nothing observed: the prior
            r_mean, r_cov = np.zeros((t, 2)), k_ref(t_p, t_p, kernel)
        close(mean.detach(), r_mean, *TOL)
        close(cov.detach(), r_cov, *TOL)
        close(ll.detach(), ref_logpdf(kernel, t_c[mask], y_c[mask], noise[mask]), *TOL_LL)


def test_gp_condition_weighted_loglik_is_conditional_density(rng):
    # conditioning points first, weighted points after: the result is
    # log p(y_w | y_before) = log p(y_before, y_w) - log p(y_before).
    for _ in range(30):
        kernel = make_kernel(rng)
        c = int(rng.integers(2, 10))
        n_before = int(rng.integers(0, c))
        t_c, y_c, noise = random_points(rng, c)
        # before-points (e.g. a goal) may sit anywhere in time: order of the list counts, not time
        rng.shuffle(t_c)
        mask = rng.random(c) < 0.8
        w = np.arange(c) >= n_before
        _, _, ll = sigp_torch.gp_condition(kernel, torch.tensor(t_c), torch.tensor(y_c), torch.tensor(noise),
                                           torch.tensor(mask), torch.tensor(w), torch.tensor([5.0], dtype=F64))
        keep = mask
        before = mask & ~w
        ref = ref_logpdf(kernel, t_c[keep], y_c[keep], noise[keep]) - \
            ref_logpdf(kernel, t_c[before], y_c[before], noise[before])
        close(ll.detach(), ref, *TOL_LL)


def test_gp_condition_interleaved_weights_follow_chain_rule(rng):
    # general weights: sum over weighted i of log p(y_i | y_<i) (observed points only)
    for _ in range(20):
        kernel = make_kernel(rng)
        c = int(rng.integers(2, 9))
        t_c, y_c, noise = random_points(rng, c)
        mask = rng.random(c) < 0.8
        w = rng.random(c) < 0.5
        _, _, ll = sigp_torch.gp_condition(kernel, torch.tensor(t_c), torch.tensor(y_c), torch.tensor(noise),
                                           torch.tensor(mask), torch.tensor(w), torch.tensor([5.0], dtype=F64))
        ref = 0.0
        for i in range(c):
            if mask[i] and w[i]:
                upto = mask & (np.arange(c) <= i)
                prev = mask & (np.arange(c) < i)
                ref += ref_logpdf(kernel, t_c[upto], y_c[upto], noise[upto]) - \
                    ref_logpdf(kernel, t_c[prev], y_c[prev], noise[prev])
        close(ll.detach(), ref, *TOL_LL)


def test_gp_condition_batched_equals_per_item(rng):
    kernel = make_kernel(rng)
    b, c, t = 5, 7, 4
    pts = [random_points(rng, c) for _ in range(b)]
    t_c = torch.tensor(np.stack([p[0] for p in pts]))
    y_c = torch.tensor(np.stack([p[1] for p in pts]))
    noise = torch.tensor(np.stack([p[2] for p in pts]))
    mask = torch.tensor(rng.random((b, c)) < 0.7)
    w = torch.tensor(rng.random((b, c)) < 0.5)
    t_p = torch.tensor(np.sort(rng.uniform(0, 6, (b, t)), -1))
    mean, cov, ll = sigp_torch.gp_condition(kernel, t_c, y_c, noise, mask, w, t_p)
    assert mean.shape == (b, t, 2) and cov.shape == (b, t, t) and ll.shape == (b,)
    for i in range(b):
        m1, c1, l1 = sigp_torch.gp_condition(kernel, t_c[i], y_c[i], noise[i], mask[i], w[i], t_p[i])
        assert torch.allclose(mean[i], m1, rtol=1e-10, atol=1e-10)
        assert torch.allclose(cov[i], c1, rtol=1e-10, atol=1e-10)
        assert torch.allclose(ll[i], l1, rtol=1e-10, atol=1e-10)


def test_time_kernel_matches_formula_and_rejects_nonpositive(rng):
    kernel = make_kernel(rng)
    s = rng.uniform(0, 5, 6)
    t = rng.uniform(0, 5, 4)
    close(kernel(torch.tensor(s), torch.tensor(t)).detach(), k_ref(s, t, kernel), 1e-12, 1e-12)
    assert abs(kernel.noise_var().item() - softplus(kernel.raw_noise_scale.item()) ** 2) < 1e-15
    for name in ("position_scale", "velocity_scale", "acceleration", "noise_scale"):
        with pytest.raises(ValueError, match=name):
            sigp_torch.TimeKernel(**{name: 0.0})
        with pytest.raises(ValueError, match=name):
            sigp_torch.TimeKernel(**{name: -1.0})


# ----------------------------------------------------------------- gradients
def test_gradcheck_posterior_bases_overlap_soft_selection(rng):
    """d/d(kernel raw params, flexibility scales, positions) of the star
    log-normaliser and robot posterior, through gp_condition -> bases ->
    pointwise exact overlap -> logsumexp_star, by finite differences."""
    dt, horizon, m = 0.4, 3, 3
    ped_k = sigp_torch.TimeKernel(position_scale=3.0, velocity_scale=1.0, acceleration=0.3, noise_scale=0.1).double()
    rob_k = sigp_torch.TimeKernel(position_scale=3.0, velocity_scale=1.0, acceleration=0.3, noise_scale=0.1).double()
    t_hist = np.arange(m) * dt
    # two pedestrians walking towards the robot's path, close enough that the
    # overlaps are far from 0 and from the floor
    ped_hist = np.stack([np.stack((1.0 + 0 * t_hist, -1.0 + 0.8 * t_hist), -1),
                         np.stack((1.6 - 0.5 * t_hist, 0.3 + 0 * t_hist), -1)])
    ped_hist = ped_hist + rng.normal(0, 0.02, ped_hist.shape)
    ped_mask = torch.tensor([[True, True, True], [False, True, True]])
    goals = torch.tensor(ped_hist[:, -1:, :] + np.array([[[0.0, 1.0], [0.5, 0.8]], [[-1.0, 0.0], [-0.8, 0.4]]]))
    rob_hist = torch.tensor([[-0.4, 0.0], [0.0, 0.0]], dtype=F64)
    rob_goal = torch.tensor([3.0, 0.2], dtype=F64)
    speeds = torch.tensor([0.5, 1.0], dtype=F64)
    laterals = torch.tensor([-0.5, 0.5], dtype=F64)

    def fn(p_raw, r_raw, ped_flex, rob_flex, peds):
        for k, raw in ((ped_k, p_raw), (rob_k, r_raw)):
            for i, name in enumerate(("raw_position_scale", "raw_velocity_scale", "raw_acceleration",
                                      "raw_noise_scale")):
                delattr(k, name)
                setattr(k, name, raw[i])
        pb = sigp_torch.pedestrian_bases(ped_k, peds, ped_mask, dt, horizon, goals, 0.5, ped_flex,
                                         torch.log(torch.tensor([0.5, 0.5], dtype=F64)))
        rb = sigp_torch.robot_bases(rob_k, rob_hist, rob_goal, dt, horizon, 1.0, speeds, laterals, 0.2, 0.4,
                                    rob_flex, torch.zeros(1, dtype=F64))
        lam = log_overlap_marginals(rb.mean[:, None, None], rb.var[:, None, None], pb.mean[None], pb.var[None],
                                    0.7, "pointwise", "exact", None)  # (L, n, K)
        log_z, log_post = sigp_torch.logsumexp_star(rb.log_w, pb.log_w, lam)
        return log_z, log_post, lam

    def raw_of(k):
        return torch.stack([getattr(k, n).detach().clone() for n in
                            ("raw_position_scale", "raw_velocity_scale", "raw_acceleration", "raw_noise_scale")])

    inputs = (raw_of(ped_k).requires_grad_(), raw_of(rob_k).requires_grad_(),
              torch.tensor([0.4, 1.0], dtype=F64, requires_grad=True),
              torch.tensor([0.7], dtype=F64, requires_grad=True),
              torch.tensor(ped_hist, requires_grad=True))
    _, _, lam = fn(*inputs)
    # the check is only meaningful if the overlap terms are live
    assert (lam < -1e-3).sum() >= 4 and (lam > -20).all()
    # and every input really moves the output (a zero gradient would pass gradcheck vacuously)
    log_z, log_post, _ = fn(*inputs)
    grads = torch.autograd.grad(log_z + log_post.sin().sum(), inputs)
    for g in grads[:4]:  # each kernel hyperparameter and each flexibility scale
        assert (g.abs() > 1e-8).all(), g
    assert (grads[4].abs() > 1e-8).any()
    assert torch.autograd.gradcheck(lambda *x: fn(*x)[:2], inputs, eps=1e-6, atol=1e-6, rtol=1e-5)
