"""Per-agent measurement noise from the agent's own track (``track_noise``, ``ped_track_noise``)."""
import dataclasses

import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.bases import constant_velocity_estimate_hyper, pedestrian_bases_hyper
from sigp_torch.kernels import TimeKernel
from sigp_torch.track_noise import track_noise_var


def _numpy_reference(hist: np.ndarray, mask: np.ndarray) -> float:
    """Residual variance of an ordinary least-squares quadratic in time, both coordinates pooled."""
    t = np.arange(hist.shape[0], dtype=float)[mask] * 0.4
    k = len(t)
    if k <= 3:
        return 0.0
    design = np.stack([np.ones(k), t, t * t], 1)
    _, rss, _, _ = np.linalg.lstsq(design, hist[mask], rcond=None)
    return float(rss.sum() / (2 * (k - 3)))


def test_track_noise_var_equals_a_numpy_least_squares_fit():
    rng = np.random.default_rng(0)
    hist = rng.normal(size=(40, 8, 2)) * 0.05 + np.linspace(0, 3, 8)[None, :, None] + rng.normal(size=(40, 1, 2)) * 20
    mask = rng.random((40, 8)) > 0.3
    mask[0] = True
    mask[1, :5] = False  # 3 observed steps: no estimate
    mask[1, 5:] = True
    got = track_noise_var(torch.tensor(hist), torch.tensor(mask)).numpy()
    want = np.array([_numpy_reference(hist[i], mask[i]) for i in range(40)])
    assert got[1] == 0.0
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-12)
    # masked entries are ignored whatever they hold; a quadratic track has no residual
    bad = hist.copy()
    bad[~mask] = np.nan
    np.testing.assert_allclose(track_noise_var(torch.tensor(bad), torch.tensor(mask)).numpy(), want, rtol=1e-6,
                               atol=1e-12)
    t = np.arange(8) * 0.4
    quad = np.stack([1 + 0.5 * t - 0.2 * t * t, -3 + 1.2 * t], -1)
    assert float(track_noise_var(torch.tensor(quad), torch.ones(8, dtype=torch.bool))) < 1e-20


def test_noise_weight_adds_the_track_estimate_to_the_kernel_noise():
    # one pedestrian: its noise is one number, so the weighted estimate must equal
    # a kernel whose own noise is sqrt(noise^2 + w * estimate)
    torch.manual_seed(0)
    hist = (torch.linspace(0, 3, 8, dtype=torch.float64)[:, None] * torch.tensor([1.0, 0.3], dtype=torch.float64)
            + 0.05 * torch.randn(8, 2, dtype=torch.float64))[None]
    mask = torch.ones(1, 8, dtype=torch.bool)
    kern = TimeKernel(noise_scale=0.011).double()
    w = 0.7
    est = float(track_noise_var(hist, mask)[0])
    ref = TimeKernel(noise_scale=float(np.sqrt(0.011 ** 2 + w * est))).double()
    goals = hist[:, -1:, :] + torch.tensor([[[2.0, 0.5], [1.5, -0.5]]], dtype=torch.float64)
    flex = torch.tensor([0.1, 0.3], dtype=torch.float64)
    lfp = torch.log(torch.tensor([0.5, 0.5], dtype=torch.float64))
    got = pedestrian_bases_hyper(kern.hyper(), hist, mask, 0.4, 12, goals, 0.5, flex, lfp, track_noise=w)
    want = pedestrian_bases_hyper(ref.hyper(), hist, mask, 0.4, 12, goals, 0.5, flex, lfp)
    for a, b in zip(got, want):
        torch.testing.assert_close(a, b)
    got_cv = constant_velocity_estimate_hyper(kern.hyper(), hist, mask, 0.4, 12, track_noise=w)
    want_cv = constant_velocity_estimate_hyper(ref.hyper(), hist, mask, 0.4, 12)
    for a, b in zip(got_cv, want_cv):
        torch.testing.assert_close(a, b)
    assert not torch.allclose(got.mean, pedestrian_bases_hyper(kern.hyper(), hist, mask, 0.4, 12, goals, 0.5, flex,
                                                               lfp).mean)


def test_planner_config_option_reaches_the_bases_and_the_script_export():
    from sigp_torch import export as E

    cfg = SIGPConfig(dtype="float64")
    on = SIGPPlanner(dataclasses.replace(cfg, ped_track_noise=1.0))
    off = SIGPPlanner(cfg)
    on.load_state_dict(off.state_dict())
    torch.manual_seed(1)
    hist = torch.cumsum(torch.randn(1, 3, 8, 2, dtype=torch.float64) * 0.1 + 0.4, -2)
    mask = torch.ones(1, 3, 8, dtype=torch.bool)
    assert not torch.allclose(on.pedestrian_bases(hist, mask).mean, off.pedestrian_bases(hist, mask).mean)
    with pytest.raises(ValueError, match="ped_track_noise"):
        SIGPConfig(ped_track_noise=-1.0)
    assert on.config.part("crowd").ped_track_noise == 1.0
    module = E.export_torchscript(on)
    assert module.ped_track_noise == 1.0
    res = E.parity(on, module, scenes=3, seed=5, max_n=6)
    assert res["ok"], res["mismatches"]


def test_a_plan_estimates_each_agents_track_noise_once(monkeypatch):
    """The constant-velocity estimate and the bases share one ``track_noise_var`` per plan (and the
    plan equals the one with the estimate recomputed for each, ``pedestrian_bases_hyper``'s own path)."""
    from sigp_torch import bases as B

    calls = []
    real = B.track_noise_var

    def counted(history, mask):
        calls.append(tuple(mask.shape))
        return real(history, mask)

    monkeypatch.setattr(B, "track_noise_var", counted)
    planner = SIGPPlanner(SIGPConfig(dtype="float64", ped_track_noise=1.0))
    torch.manual_seed(3)
    rh = torch.cumsum(torch.full((1, 8, 2), 0.3, dtype=torch.float64), -2)
    peds = torch.cumsum(torch.randn(1, 4, 8, 2, dtype=torch.float64) * 0.1 + 0.3, -2) + torch.randn(1, 4, 1, 2) * 3
    mask = torch.ones(1, 4, 8, dtype=torch.bool)
    out = planner.plan_batch(rh, torch.tensor([[6.0, 6.0]], dtype=torch.float64), peds, mask)
    assert calls == [(1, 4, 8)]
    # the bases of the shared estimate are those of each function's own estimate (bit for bit)
    p, s = planner.params(), planner.settings()
    m = min(s.history, peds.shape[-2])
    ph, pm = peds[..., -m:, :], mask[..., -m:]
    goals, log_prior = planner.proposer(ph, pm, *constant_velocity_estimate_hyper(
        p.ped_hyper, ph, pm, s.dt, s.horizon, s.traceable, s.ped_track_noise))
    own = pedestrian_bases_hyper(p.ped_hyper, ph, pm, s.dt, s.horizon, goals, s.ped_goal_noise, p.ped_flex,
                                 p.ped_log_flex_prior, log_prior, s.traceable, s.ped_track_noise)
    shared = planner.pedestrian_bases(peds, mask)
    for a, b in zip(own, shared):
        assert torch.equal(a, b)
    assert torch.isfinite(out.velocity).all()
