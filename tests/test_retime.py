"""Robot bases re-timed for their routes and the speed limit (``bases.retimed_robot_bases``).

Reference: each intention conditioned alone with ``gp_condition_hyper``
(checked against scipy in test_posterior.py), its times found by a plain
Python loop over the rule as documented (target at ``path / v``, ``path`` the
polyline now -> via -> target; each pass multiplies that time by the mean's
peak step speed over ``max_speed``, clamped to [1, 4], and, with
``robot_retime_min < 1``, by the peak over ``v`` clamped to
[``robot_retime_min``, 1]). Then the property the
re-timing exists for: every basis's mean keeps within ``max_speed`` (from the
robot's current velocity), where the untimed bases exceed it.
"""
import math

import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.bases import future_times, goal_frame, history_times, robot_bases_hyper
from sigp_torch.kernels import TimeKernel
from sigp_torch.posterior import gp_condition_hyper

DT, T = 0.4, 12


def _one_intention(hyper, hist, goal, vmax, frac, lat, passes, dtype, retime_min=1.0):
    """Mean ``(T, 2)``, covariance ``(T, T)``, via log-likelihood, time to the target and reach of one
    intention, by the documented rule (``retime_min < 1``: a pass also shortens by ``peak / v``)."""
    m = hist.shape[0]
    cur = hist[-1]
    to_goal = goal - cur
    dist = float(torch.linalg.norm(to_goal))
    unit = to_goal / dist if dist > 1e-6 else torch.zeros(2, dtype=dtype)
    perp = torch.stack((-unit[1], unit[0]))
    v = frac * vmax
    reach = min(dist, v * T * DT)
    target = cur + unit * reach
    via = cur + 0.5 * reach * unit + lat * perp
    lat_eff = lat if dist > 1e-6 else 0.0
    span = max(2.0 * math.hypot(0.5 * reach, lat_eff) / v, DT)
    t_hist = history_times(m, DT, dtype, torch.device("cpu"))
    t_fut = future_times(m, T, DT, dtype, torch.device("cpu"))
    t_now = float(t_hist[-1])
    noise = torch.cat((hyper[3].expand(m), torch.tensor([0.1 ** 2, 0.1 ** 2, 0.3 ** 2], dtype=dtype)))
    y = torch.cat((hist - cur, (target - cur).unsqueeze(0), (target - cur).unsqueeze(0), (via - cur).unsqueeze(0)))
    mask = torch.ones(m + 3, dtype=torch.bool)
    weighted = torch.arange(m + 3) == m + 2
    for it in range(passes + 1):
        t_c = torch.cat((t_hist, torch.tensor([t_now + span, max(t_now + span, float(t_fut[-1])),
                                               t_now + 0.5 * span], dtype=dtype)))
        mean, cov, ll = gp_condition_hyper(hyper, t_c, y, noise, mask, weighted, t_fut)
        if it < passes:
            pts = torch.cat((torch.zeros(1, 2, dtype=dtype), mean))
            peak = max(float(torch.linalg.norm(pts[j + 1] - pts[j])) / DT for j in range(T))
            span = span * min(max(peak / vmax, 1.0), 4.0) * min(max(peak / v, retime_min), 1.0)
    return mean + cur, cov, ll, span, reach


def _scenes(dtype):
    hist = torch.tensor([[[0.0, -0.4], [0.05, 0.0]],      # moving at 1 m/s towards a far goal
                         [[1.0, 1.0], [1.0, 1.0]],        # at rest, goal near
                         [[0.3, 0.0], [0.0, 0.0]],        # moving sideways at 0.75 m/s
                         [[0.0, 0.0], [0.0, 0.0]]], dtype=dtype)  # at rest at the goal
    goal = torch.tensor([[0.0, 9.0], [2.0, 2.5], [0.0, 6.0], [0.0, 0.0]], dtype=dtype)
    return hist, goal


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("passes", [1, 2])
def test_retimed_bases_equal_each_intention_timed_alone(dtype, passes):
    hyper = TimeKernel().to(dtype).hyper().detach()
    hist, goal = _scenes(dtype)
    speeds = torch.tensor([0.25, 0.5, 1.0], dtype=dtype)
    laterals = torch.tensor([-2.5, 0.0, 0.7, 3.0], dtype=dtype)
    flex = torch.tensor([0.25, 0.6], dtype=dtype)
    lfp = torch.log_softmax(torch.tensor([0.3, 0.0], dtype=dtype), -1)
    got = robot_bases_hyper(hyper, hist, goal, DT, T, 1.2, speeds, laterals, 0.1, 0.3, flex, lfp, 6.0,
                            retime=passes)
    tol = dict(rtol=1e-9, atol=1e-9) if dtype == torch.float64 else dict(rtol=1e-3, atol=2e-3)  # float32: the times differ in rounding
    n_q, n_s = laterals.shape[0], flex.shape[0]
    for b in range(hist.shape[0]):
        logliks = []
        for p in range(speeds.shape[0]):
            for q in range(n_q):
                mean, cov, ll, _, _ = _one_intention(hyper, hist[b], goal[b], 1.2, float(speeds[p]),
                                                     float(laterals[q]), passes, dtype)
                logliks.append(ll + 6.0 * speeds[p])
                for s in range(n_s):
                    k = (p * n_q + q) * n_s + s
                    torch.testing.assert_close(got.mean[b, k], mean, **tol)
                    torch.testing.assert_close(got.cov[b, k], cov * flex[s], **tol)
                    torch.testing.assert_close(got.var[b, k], torch.diagonal(cov) * flex[s], **tol)
        torch.testing.assert_close(got.intent_loglik[b], torch.stack(logliks), **tol)
        want_w = (torch.stack(logliks).unsqueeze(-1) + lfp).reshape(-1)
        torch.testing.assert_close(got.log_w[b], want_w - torch.logsumexp(want_w, 0), **tol)


def _peak_speed(mean, cur):
    pts = torch.cat((cur.unsqueeze(-2).unsqueeze(-2).expand(list(mean.shape[:-2]) + [1, 2]), mean), -2)
    return (pts[..., 1:, :] - pts[..., :-1, :]).norm(dim=-1).amax(-1) / DT  # shape: (B, L)


@pytest.mark.parametrize("robot_history", [1, 2])
def test_retimed_bases_keep_within_the_speed_limit(robot_history):
    dtype = torch.float64
    cfg = SIGPConfig(dtype="float64", robot_history=robot_history)
    planner = SIGPPlanner(cfg)
    rng = np.random.default_rng(3)
    b = 64
    speed0 = rng.uniform(0.0, 1.0, b)
    ang = rng.uniform(-math.pi, math.pi, b)
    vel = np.stack((np.cos(ang), np.sin(ang)), -1) * speed0[:, None]
    hist = torch.tensor(np.stack((-vel * DT, np.zeros((b, 2))), 1), dtype=dtype)[:, -robot_history:]
    goal = torch.tensor(rng.uniform(-10.0, 10.0, (b, 2)), dtype=dtype)
    with torch.no_grad():
        new = planner.robot_bases(hist, goal)
        old = SIGPPlanner(SIGPConfig(dtype="float64", robot_history=robot_history,
                                     robot_retime=0)).robot_bases(hist, goal)
    peak_new = _peak_speed(new.mean, hist[:, -1])
    peak_old = _peak_speed(old.mean, hist[:, -1])
    if robot_history == 1:  # position only: a basis starts at its own speed, from rest too
        at_rest = torch.zeros(1, 1, 2, dtype=dtype)
        with torch.no_grad():
            rest = planner.robot_bases(at_rest, torch.tensor([[0.0, 20.0]], dtype=dtype))
        first = rest.mean[0, :, 0].norm(dim=-1) / DT  # shape: (L,)
        nominal = torch.tensor(cfg.robot_speeds, dtype=dtype).repeat_interleave(len(cfg.robot_laterals))
        straight_q = (torch.tensor(cfg.robot_laterals, dtype=dtype).abs() < 0.3).repeat(len(cfg.robot_speeds))
        assert torch.allclose(first[straight_q], nominal[straight_q], atol=0.03)
    # two passes: the rare turn-around from full speed is left a few percent over
    assert float(peak_new.max()) <= 1.06 * cfg.max_speed
    assert float(torch.quantile(peak_new.reshape(-1), 0.99)) <= 1.04 * cfg.max_speed
    assert float((peak_old > 1.05 * cfg.max_speed).double().mean()) > 0.2  # what the re-timing removes
    # the straight full-speed basis from full speed keeps its speed: the stretch-only re-timing
    # (robot_retime_min 1) only slows what exceeds the limit; the shortening (0.5, the default, of a
    # mean peaking below its speed) brings it to its speed, within rounding
    straight = torch.tensor([[[0.0, -0.4], [0.0, 0.0]]], dtype=dtype)
    stretch_only = SIGPPlanner(SIGPConfig(dtype="float64", robot_history=robot_history, robot_retime_min=1.0))
    shortening = SIGPPlanner(SIGPConfig(dtype="float64", robot_history=robot_history, robot_retime_min=0.5))
    q = len(cfg.robot_laterals)
    k = ((len(cfg.robot_speeds) - 1) * q + q // 2) * len(cfg.robot_flex_scales)  # full speed, lateral +0.2 m
    for pl, over in ((stretch_only, 1e-9), (shortening, 1e-6)):
        with torch.no_grad():
            one = pl.robot_bases(straight[:, -robot_history:], torch.tensor([[0.0, 20.0]], dtype=dtype))
        assert 0.97 <= float(_peak_speed(one.mean, straight[:, -1])[0, k]) <= 1.0 + over


def test_retimed_plan_is_finite_with_gradients():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    rh = torch.tensor([[0.0, 0.0], [0.0, 0.0]], dtype=torch.float64, requires_grad=True)  # at rest
    goal = torch.tensor([0.0, 0.0], dtype=torch.float64, requires_grad=True)  # at the goal: the degenerate frame
    peds = torch.tensor([[[1.0, 2.0 - 0.4 * j] for j in range(8)]], dtype=torch.float64, requires_grad=True)
    for g in (goal, torch.tensor([0.5, 6.0], dtype=torch.float64, requires_grad=True)):
        out = planner.soft_plan(rh, g, peds, temperature=0.5)
        grads = torch.autograd.grad(out.velocity.sum() + out.log_normaliser, [rh, g, peds], allow_unused=True)
        assert all(x is None or bool(torch.isfinite(x).all()) for x in grads)
        assert bool(torch.isfinite(out.velocity).all())


def test_retime_field_is_checked():
    with pytest.raises(ValueError, match="robot_retime"):
        SIGPConfig(robot_retime=-1)
    assert SIGPConfig(robot_retime=0).robot_retime == 0


@pytest.mark.parametrize("retime_min", [1.0, 0.5])
def test_shortened_times_equal_each_intention_alone(retime_min):
    """``retime_min < 1`` (a pass also shortens by ``peak / v``) against the per-intention rule."""
    dtype = torch.float64
    hyper = TimeKernel().to(dtype).hyper().detach()
    hist, goal = _scenes(dtype)
    speeds = torch.tensor([0.25, 0.5, 1.0], dtype=dtype)
    laterals = torch.tensor([-2.5, 0.0, 0.7, 3.0], dtype=dtype)
    flex = torch.tensor([0.25], dtype=dtype)
    lfp = torch.zeros(1, dtype=dtype)
    got = robot_bases_hyper(hyper, hist, goal, DT, T, 1.2, speeds, laterals, 0.1, 0.3, flex, lfp, 6.0,
                            retime=2, retime_min=retime_min)
    n_q = laterals.shape[0]
    for b in range(hist.shape[0]):
        logliks = []
        for p in range(speeds.shape[0]):
            for q in range(n_q):
                mean, cov, ll, _, _ = _one_intention(hyper, hist[b], goal[b], 1.2, float(speeds[p]),
                                                     float(laterals[q]), 2, dtype, retime_min)
                logliks.append(ll + 6.0 * speeds[p])
                torch.testing.assert_close(got.mean[b, p * n_q + q], mean, rtol=1e-9, atol=1e-9)
                torch.testing.assert_close(got.cov[b, p * n_q + q], cov * flex[0], rtol=1e-9, atol=1e-9)
        torch.testing.assert_close(got.intent_loglik[b], torch.stack(logliks), rtol=1e-9, atol=1e-9)


def test_shortened_times_keep_speed_into_the_goal():
    """``robot_retime_min < 1``: a full-speed basis 0.6 m from the goal leaves at
    (nearly) full speed where the stretch-only re-timing slows to about 0.8 m/s,
    and the means stay within the speed limit."""
    hist = torch.zeros(1, 1, 2, dtype=torch.float64)
    goal = torch.tensor([[0.6, 0.0]], dtype=torch.float64)
    first = []
    assert SIGPConfig().robot_retime_min == 0.5  # the default since the shortening is conditioned in float64
    for rmin in (1.0, 0.5):
        planner = SIGPPlanner(SIGPConfig(dtype="float64", robot_retime_min=rmin))
        with torch.no_grad():
            b = planner.robot_bases(hist, goal)
        q = len(planner.config.robot_laterals)
        k = (len(planner.config.robot_speeds) - 1) * q + q // 2  # full speed, lateral +0.2 m
        first.append(float(b.mean[0, k, 0].norm()) / DT)
        assert float(_peak_speed(b.mean, hist[:, -1]).max()) <= 1.06
    assert first[0] < 0.85 and first[1] > 0.93


def test_retime_min_field_is_checked():
    for bad in (0.0, 1.5, -0.2):
        with pytest.raises(ValueError, match="robot_retime_min"):
            SIGPConfig(robot_retime_min=bad)
    assert SIGPConfig(robot_retime_min=1.0).robot_retime_min == 1.0


def test_shortened_plan_at_the_goal_is_finite_with_gradients():
    """The shortening can bring a time below one step (at the goal every mean is a stop,
    its peak 0): the plan and its gradients stay finite."""
    planner = SIGPPlanner(SIGPConfig(dtype="float64", robot_retime_min=0.5))
    rh = torch.tensor([[0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    peds = torch.tensor([[[1.0, 2.0 - 0.4 * j] for j in range(8)]], dtype=torch.float64, requires_grad=True)
    for g in (torch.tensor([0.0, 0.0], dtype=torch.float64, requires_grad=True),
              torch.tensor([0.0, 0.5], dtype=torch.float64, requires_grad=True)):
        out = planner.soft_plan(rh, g, peds, temperature=0.5)
        grads = torch.autograd.grad(out.velocity.sum() + out.log_normaliser, [rh, g, peds], allow_unused=True)
        assert all(x is None or bool(torch.isfinite(x).all()) for x in grads)
        assert bool(torch.isfinite(out.velocity).all())


@pytest.mark.parametrize("passes", [1, 2])
def test_shortened_float32_bases_equal_the_float64_rule(passes):
    """With the shortening (``retime_min < 1``) a float32 planner's re-timed bases are the
    float64 rule's (``_one_intention`` in float64 at the same, float32-rounded, inputs) to
    float32 output rounding: the passes do not carry float32 rounding into the times."""
    f32, f64 = torch.float32, torch.float64
    hyper = TimeKernel().to(f32).hyper().detach()
    hist, goal = _scenes(f32)
    speeds = torch.tensor([0.25, 0.5, 1.0], dtype=f32)
    laterals = torch.tensor([-2.5, 0.0, 0.7, 3.0], dtype=f32)
    flex = torch.tensor([0.25], dtype=f32)
    got = robot_bases_hyper(hyper, hist, goal, DT, T, 1.2, speeds, laterals, 0.1, 0.3, flex, torch.zeros(1, dtype=f32),
                            6.0, retime=passes, retime_min=0.5)
    assert got.mean.dtype == f32 and got.cov.dtype == f32 and got.log_w.dtype == f32
    n_q = laterals.shape[0]
    for b in range(hist.shape[0]):
        for p in range(speeds.shape[0]):
            for q in range(n_q):
                mean, cov, ll, _, _ = _one_intention(hyper.to(f64), hist[b].to(f64), goal[b].to(f64), 1.2,
                                                     float(speeds[p]), float(laterals[q]), passes, f64, 0.5)
                k = p * n_q + q
                torch.testing.assert_close(got.mean[b, k].to(f64), mean, rtol=0, atol=1e-5)
                torch.testing.assert_close(got.cov[b, k].to(f64), cov * 0.25, rtol=1e-5, atol=1e-5)
                torch.testing.assert_close(got.intent_loglik[b, k].to(f64), ll + 6.0 * float(speeds[p]),
                                           rtol=1e-5, atol=1e-4)
