"""Speed-dependent flexibility of the crowd model (``SIGPConfig.ped_speed_flex``):
each pedestrian's basis covariances times ``g(s) = ((c + s) / (c + s_ref))^2`` of its
observed speed. Checked against a plain-Python computation, by gradcheck at speed 0
(float64), through a checkpoint round trip, on the shipped checkpoints (which load
and plan exactly as without the option), through TorchScript and torch.export, and by
a tiny training run."""
import math
from pathlib import Path

import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import core
from sigp_torch import export as E
from sigp_torch.bases import pedestrian_bases_hyper, speed_flex_factor
from sigp_torch.checkpoint import load_crowd_model, load_planner, save_planner
from sigp_torch.numerics import inv_softplus
from sigp_torch.scenes import demo_scene

ROOT = Path(__file__).resolve().parents[1]


def _walkers(seed: int, n: int = 6, m: int = 8, dtype=torch.float64):
    """``n`` pedestrians on noisy straight lines at speeds 0 (the first two: exactly
    still) to ~2 m/s, all observed."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(m, dtype=torch.float64) * 0.4
    speed = torch.rand(n, generator=g, dtype=torch.float64) * 2.0
    speed[:2] = 0.0
    head = torch.rand(n, generator=g, dtype=torch.float64) * 2 * math.pi
    vel = torch.stack((torch.cos(head), torch.sin(head)), -1) * speed.unsqueeze(-1)
    start = (torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1) * 4.0
    hist = start.unsqueeze(1) + vel.unsqueeze(1) * t.view(1, -1, 1)
    hist[2:] = hist[2:] + 0.02 * torch.randn(n - 2, m, 2, generator=g, dtype=torch.float64)
    return hist.unsqueeze(0).to(dtype), torch.ones(1, n, m, dtype=torch.bool)


def _planner(on: bool, offset: float = 0.7, ref: float = 1.3, dtype: str = "float64", seed: int = 3):
    cfg = SIGPConfig(dtype=dtype, ped_speed_flex=on, ped_speed_offset=offset, ped_speed_ref=ref)
    p = SIGPPlanner(cfg)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():  # the shared parameters off their defaults, the same in both planners
        for name, q in p.named_parameters():
            if name != "crowd.raw_speed_offset":
                q.add_(0.2 * torch.randn(q.shape, generator=gen, dtype=torch.float64).to(q.dtype))
    return p.eval()


def test_factor_against_plain_python():
    speeds = [0.0, 0.3, 1.3, 2.5]
    for c in (0.05, 0.7, 3.0):
        for ref in (0.5, 1.3):
            got = speed_flex_factor(torch.tensor(speeds, dtype=torch.float64), torch.tensor([c], dtype=torch.float64),
                                    ref)
            want = [((c + s) / (c + ref)) ** 2 for s in speeds]
            assert got.tolist() == pytest.approx(want, rel=1e-14)


def test_bases_are_the_plain_ones_with_each_covariance_times_g_of_its_speed():
    """On: every basis of pedestrian ``i`` has ``g(s_i)`` times the covariance of the same
    planner with the option off, ``s_i`` computed here in plain Python from the
    constant-velocity estimate; means and weights unchanged."""
    off, on = _planner(False), _planner(True, offset=0.7)
    on.load_state_dict({**off.state_dict(), "crowd.raw_speed_offset": on.crowd.raw_speed_offset.detach()})
    hist, mask = _walkers(1)
    with torch.no_grad():
        b_off = off.pedestrian_bases(hist, mask)
        b_on = on.pedestrian_bases(hist, mask)
        _, _, _, _, cur, end = core.pedestrian_inputs(off.params(), off.settings(), hist, mask)
    cfg = on.config
    c = float(torch.nn.functional.softplus(on.crowd.raw_speed_offset.detach())[0])
    assert c == pytest.approx(0.7, rel=1e-12)
    assert torch.equal(b_on.mean, b_off.mean) and torch.equal(b_on.log_w, b_off.log_w)
    for i in range(hist.shape[1]):
        dx, dy = (float(end[0, i, 0] - cur[0, i, 0]), float(end[0, i, 1] - cur[0, i, 1]))
        s = math.hypot(dx, dy) / (cfg.horizon * cfg.dt)
        g = ((c + s) / (c + 1.3)) ** 2
        if i < 2:
            assert s < 1e-9  # standing still: g = (c / (c + ref))^2
        torch.testing.assert_close(b_on.cov[0, i], g * b_off.cov[0, i], rtol=1e-12, atol=1e-15)
        torch.testing.assert_close(b_on.var[0, i], g * b_off.var[0, i], rtol=1e-12, atol=1e-15)
    # a walker's spread grows with its speed, a person standing still's is the smallest
    v = b_on.var[0, :, :, -1].mean(-1) / b_off.var[0, :, :, -1].mean(-1)
    assert float(v[:2].max()) < float(v[2:].min())


def test_gradcheck_at_speed_zero_float64():
    """Finite gradients at speed 0 (a person standing exactly still), against finite
    differences, for the offset and the constant-velocity positions."""
    p = _planner(True)
    s = p.settings()
    base = p.params()
    cur = torch.tensor([[[1.0, 2.0], [0.5, -1.0], [3.0, 0.0]]], dtype=torch.float64, requires_grad=True)
    end = torch.tensor([[[1.0, 2.0], [2.5, 0.0], [3.0, 0.0]]], dtype=torch.float64, requires_grad=True)  # two at rest

    def f(raw, current, endpoint):
        prm = base._replace(ped_speed_offset=torch.nn.functional.softplus(raw))
        return core.ped_speed_scale(prm, s, current, endpoint)

    raw = inv_softplus(torch.tensor([0.7], dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(f, (raw, cur, end), eps=1e-6, atol=1e-8)
    grads = torch.autograd.grad(f(raw, cur, end).sum(), (raw, cur, end))
    assert all(bool(torch.isfinite(g).all()) for g in grads)
    assert float(grads[1][0, 1].abs().sum()) > 0  # the walker's factor does depend on its speed
    # the whole pedestrian bases of a standing person: gradients of its covariance to the offset
    hist, mask = _walkers(2)
    p.zero_grad()
    p.pedestrian_bases(hist[:, :2], mask[:, :2]).var.sum().backward()
    grad = p.crowd.raw_speed_offset.grad
    assert grad is not None and bool(torch.isfinite(grad).all()) and float(grad.abs().sum()) > 0


def test_off_by_default_and_plain_bases_unchanged():
    """Off (the default): no parameter, an empty offset, and the core's bases exactly
    ``pedestrian_bases_hyper`` without a covariance factor."""
    p = _planner(False, dtype="float32")
    assert "crowd.raw_speed_offset" not in p.state_dict()
    assert p.params().ped_speed_offset.shape == (0,)
    prm, s = p.params(), p.settings()
    hist, mask = _walkers(3, dtype=torch.float32)
    with torch.no_grad():
        ph, pm, noise, _, cur, end = core.pedestrian_inputs(prm, s, hist, mask)
        goals, log_prior = p.proposer(ph, pm, cur, end)
        got = core.pedestrian_bases(prm, s, ph, pm, noise, goals, log_prior, cur, end)
        want = pedestrian_bases_hyper(prm.ped_hyper, ph, pm, s.dt, s.horizon, goals, s.ped_goal_noise, prm.ped_flex,
                                      prm.ped_log_flex_prior, log_prior, s.traceable, s.ped_track_noise, noise)
    for a, b in zip(got, want):
        assert torch.equal(a, b)


@pytest.mark.parametrize("name", ["default.pt", "zara1.pt"])
def test_shipped_checkpoints_load_unchanged(name):
    path = ROOT / "checkpoints" / name
    data = torch.load(path, weights_only=True)
    assert "ped_speed_flex" not in data["config"]
    planner = load_planner(path)
    assert not planner.config.ped_speed_flex and planner.params().ped_speed_offset.numel() == 0
    assert set(planner.state_dict()) == set(data["state_dict"])
    crowd = load_crowd_model(path)
    assert not crowd.config.ped_speed_flex and crowd.crowd.speed_offset().numel() == 0


def test_save_load_round_trip(tmp_path):
    p = _planner(True, offset=0.4, dtype="float32")
    with torch.no_grad():
        p.crowd.raw_speed_offset.fill_(-0.3)  # learned: softplus(-0.3) = 0.554, not the config's 0.4
    path = save_planner(p, tmp_path / "sf.pt")
    data = torch.load(path, weights_only=True)
    assert data["config"]["ped_speed_flex"] is True
    assert data["config"]["ped_speed_offset"] == pytest.approx(math.log1p(math.exp(-0.3)), rel=1e-6)
    q = load_planner(path)
    assert torch.equal(q.crowd.raw_speed_offset, p.crowd.raw_speed_offset)
    crowd_only = load_crowd_model(path)  # on the navigation robot side: carried with the crowd model
    assert crowd_only.config.ped_speed_flex
    assert torch.equal(crowd_only.crowd.raw_speed_offset, p.crowd.raw_speed_offset)
    rh, rg, ph, pm = demo_scene()
    a, b = p.plan(rh, rg, ph, pm), q.plan(rh, rg, ph, pm)
    assert torch.equal(a.velocity, b.velocity) and torch.equal(a.score, b.score)


def test_crowd_load_given_an_offset_or_scales_keeps_them(tmp_path):
    # load_crowd_model with a crowd field that sets a learned parameter (VALUE_FIELDS) plans
    # with the given value, so that the config and the model agree; the rest stays learned.
    p = _planner(True, offset=0.4, dtype="float32")
    with torch.no_grad():
        p.crowd.raw_speed_offset.fill_(-0.3)  # learned 0.554
        p.crowd.raw_flex.add_(0.2)
    path = save_planner(p, tmp_path / "sf.pt")
    q = load_crowd_model(path, ped_speed_offset=2.0)
    assert q.config.ped_speed_offset == 2.0
    assert float(q.crowd.speed_offset()[0]) == pytest.approx(2.0, rel=1e-6)
    assert torch.equal(q.crowd.raw_flex, p.crowd.raw_flex)
    q = load_crowd_model(path, ped_flex_scales=(0.2, 0.5))
    assert torch.allclose(q.crowd.flex(), torch.tensor([0.2, 0.5]), rtol=1e-6)
    assert torch.allclose(q.crowd.log_flex_prior(), torch.full((2,), -math.log(2.0)))
    assert torch.equal(q.crowd.raw_speed_offset, p.crowd.raw_speed_offset)
    assert torch.equal(load_crowd_model(path).crowd.raw_speed_offset, p.crowd.raw_speed_offset)


def test_option_changes_the_plan_inputs_it_should():
    """On with a small offset, a standing person's bases are tighter than off: the
    factor reaches the planner's overlap (log Lambda differs)."""
    off, on = _planner(False, dtype="float32"), _planner(True, offset=0.1, dtype="float32")
    on.load_state_dict({**off.state_dict(), "crowd.raw_speed_offset": on.crowd.raw_speed_offset.detach()})
    rh, rg, ph, pm = demo_scene()
    with torch.no_grad():
        t_off = off.terms(rh.unsqueeze(0), rg.unsqueeze(0), ph.unsqueeze(0), pm.unsqueeze(0))
        t_on = on.terms(rh.unsqueeze(0), rg.unsqueeze(0), ph.unsqueeze(0), pm.unsqueeze(0))
    assert not torch.equal(t_on.peds.var, t_off.peds.var)
    assert torch.equal(t_on.peds.mean, t_off.peds.mean)


def test_torchscript_and_export_parity():
    torch.set_num_threads(1)
    p = _planner(True, offset=0.3, dtype="float32")
    module = E.export_torchscript(p)
    assert module.ped_speed_offset.shape == (1,) and module.ped_speed_ref == pytest.approx(1.3)
    res = E.parity(p, module, scenes=12, seed=4, max_n=12)
    assert res["ok"], f"{res['mismatching']}/{res['scenes']} scenes differ: {res['mismatches']}"
    program = E.export_program(p).module()
    res = E.parity(p, program, scenes=8, seed=5, max_n=12, fixed_history=True)
    assert res["ok"], f"{res['mismatching']}/{res['scenes']} scenes differ: {res['mismatches']}"


def test_tiny_training_with_the_speed_flex_config(train_tiny):
    export = train_tiny("configs/train/speed_flex.yaml")
    data = torch.load(export, weights_only=True)
    assert data["config"]["ped_speed_flex"] is True
    raw = data["state_dict"]["crowd.raw_speed_offset"]
    c = float(torch.nn.functional.softplus(raw.double())[0])
    assert c == pytest.approx(data["config"]["ped_speed_offset"], rel=1e-6)
    assert abs(c - 1.0) > 1e-4  # trained: moved off its initial value
    assert load_planner(export).crowd.speed_offset().shape == (1,)
