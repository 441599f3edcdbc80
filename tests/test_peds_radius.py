"""Each person's own body radius (``peds_radius``) on every path.

* the sparse overlap with a per-pedestrian contact distance equals the dense
  formula evaluated one pedestrian at a time with that pedestrian's distance
  (float64, gradients too);
* the core's terms with radii equal, person by person, the terms of a planner
  whose ``ped_radius`` is that person's (every overlap mode, the safety window,
  the pedestrian-pedestrian terms of the "full" selection);
* a plan with one radius for everybody equals the plan of a planner configured
  with it, on every path (eager ``plan``, ``plan_batch``, ``soft_plan``,
  TorchScript ``forward``/``plan_batch``, ``torch.export``); the configured radius
  given explicitly is bit for bit the plan without radii;
* bad radii: a one-line error naming the argument, scene and pedestrian;
* the simulator's controller hands the planner the observed radii.
"""
import re

import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner, core
from sigp_torch import export as E
from sigp_torch.overlap import log_noncollision, noncollision_table
from sigp_torch.overlap_sparse import sparse_pointwise
from sigp_torch.validate import check_scene


def _scene(n, seed, dtype=torch.float64):
    """A crowd of ``n`` around the robot's straight path to its goal (contact within reach)."""
    gen = torch.Generator().manual_seed(seed)
    t = torch.arange(8, dtype=torch.float64).view(8, 1) * 0.4
    start = (torch.rand(n, 1, 2, generator=gen, dtype=torch.float64) - 0.5) * torch.tensor([3.0, 6.0]) \
        + torch.tensor([0.0, 3.0])
    vel = (torch.rand(n, 1, 2, generator=gen, dtype=torch.float64) - 0.5) * 1.6
    ph = start + vel * (t - t[-1])  # shape: (n, 8, 2), the last column now
    rh = torch.zeros(1, 2, dtype=torch.float64)
    rg = torch.tensor([0.0, 8.0], dtype=torch.float64)
    pm = torch.ones(n, 8, dtype=torch.bool)
    pm[0, :3] = False
    radii = (torch.rand(n, generator=gen, dtype=torch.float64) * 0.3 + 0.15)
    return rh.to(dtype), rg.to(dtype), ph.to(dtype), pm, radii.to(dtype)


@pytest.mark.parametrize("method", ["exact", "table"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_sparse_pointwise_per_pedestrian_distance_equals_the_dense_formula(method, dtype):
    gen = torch.Generator().manual_seed(5)
    s_r, s_p, li, ii, b, n, rho = 2, 3, 4, 3, 2, 5, 0.6
    t = torch.arange(12, dtype=dtype).view(12, 1) * 0.4
    r_int = (torch.rand(b, li, 1, 2, generator=gen, dtype=dtype) - 0.5) + (torch.rand(b, li, 1, 2, generator=gen,
                                                                                      dtype=dtype) - 0.5) * t
    p_int = (torch.rand(b, n, ii, 1, 2, generator=gen, dtype=dtype) - 0.5) * 2 \
        + (torch.rand(b, n, ii, 1, 2, generator=gen, dtype=dtype) - 0.5) * t
    r_mean = r_int.repeat_interleave(s_r, 1)
    p_mean = p_int.repeat_interleave(s_p, 2).requires_grad_(True)
    r_var = torch.rand(b, li * s_r, 12, generator=gen, dtype=dtype) * 0.05 + 1e-3
    p_var = torch.rand(b, n, ii * s_p, 12, generator=gen, dtype=dtype) * 0.1 + 1e-3
    valid = torch.ones(b, n, dtype=torch.bool)
    valid[1, 2] = False
    extra = (torch.rand(b, n, generator=gen, dtype=dtype) - 0.5) * 0.8  # distances 0.2 .. 1.0 m
    extra.requires_grad_(True)
    table = noncollision_table(dtype, torch.device("cpu")) if method == "table" else None
    lam, win = sparse_pointwise(r_mean, r_var, p_mean, p_var, valid, s_r, s_p, rho, method, table, 12, 5, extra)
    ref = torch.zeros(b, li * s_r, n, ii * s_p, 12, dtype=dtype)
    for bi in range(b):
        for i in range(n):
            if not bool(valid[bi, i]):
                continue
            gap = torch.sqrt(((r_mean[bi, :, None] - p_mean[bi, i][None]) ** 2).sum(-1))  # (L, K, T)
            ref[bi, :, i] = log_noncollision(gap, r_var[bi, :, None] + p_var[bi, i][None],
                                             rho + float(extra[bi, i].detach()), method, table)
    assert float((ref < -1e-3).sum()) > 50  # contact within reach was present
    tol = {"rtol": 1e-10, "atol": 1e-12} if dtype == torch.float64 else {"rtol": 1e-5, "atol": 1e-5}
    assert torch.allclose(lam, ref.sum(-1), **tol)
    assert torch.allclose(win, ref[..., :5], **tol)
    # the distances differ per person: with everybody at rho the result is another one
    lam0 = sparse_pointwise(r_mean, r_var, p_mean, p_var, valid, s_r, s_p, rho, method, table, 12, 5)[0]
    assert float((lam0.detach() - lam.detach()).abs().max()) > 0.1
    g = torch.autograd.grad(lam.sum(), (p_mean, extra))
    assert all(bool(torch.isfinite(x).all()) for x in g)
    assert float(g[1].abs().sum()) > 0 and float(g[1][1, 2]) == 0.0  # an unobserved person: no gradient


def _terms(planner, rh, rg, ph, pm, radius=None):
    rh, rg, ph, pm, agents = check_scene(rh, rg, ph, pm, planner.config.torch_dtype, local=True)[:5]
    r = None if radius is None else radius.unsqueeze(0)
    with torch.no_grad():
        return planner.terms(rh, rg, ph, pm, radius=r)


@pytest.mark.parametrize("overlap", ["pointwise", "small-radius", "paper-joint"])
@pytest.mark.parametrize("separate_risk", [False, True])
def test_terms_with_radii_equal_person_by_person_the_configured_radius(overlap, separate_risk):
    """Person ``i``'s log-overlaps and safety window with radii equal those of a
    planner configured with ``ped_radius = r_i`` (the robot's bases do not depend
    on the radius; ``horizon_risk_weight`` 0, which mixes people into the robot's weights)."""
    extra = {"risk_margin": 0.35, "risk_velocity_std": 0.1} if separate_risk else {}
    cfg = SIGPConfig(dtype="float64", overlap=overlap, horizon_risk_weight=0.0, **extra)
    rh, rg, ph, pm, radii = _scene(5, seed=3)
    planner = SIGPPlanner(cfg)
    t = _terms(planner, rh, rg, ph, pm, radii)
    assert t.log_free.shape[-1] > 0
    for i in range(5):
        ti = _terms(planner.replace(ped_radius=float(radii[i])), rh, rg, ph, pm)
        assert torch.allclose(t.log_lambda[:, :, i], ti.log_lambda[:, :, i], rtol=1e-10, atol=1e-12)
        assert torch.allclose(t.log_free[:, :, i], ti.log_free[:, :, i], rtol=1e-10, atol=1e-12)
    t0 = _terms(planner, rh, rg, ph, pm)
    assert float((t0.log_free - t.log_free).abs().max()) > 1e-3  # the radii changed something


def test_small_radius_terms_with_radii_equal_the_closed_form_by_hand():
    """The small-radius overlap with radii against ``log(1 - min(rho^2 / (2 v) exp(-d^2 / (2 v)), 1))``
    written out in numpy over the refined steps (``pi rho^2 N(d; 0, v I)``; floored at -100)."""
    from sigp_torch.overlap import refine_steps

    cfg = SIGPConfig(dtype="float64", overlap="small-radius", horizon_risk_weight=0.0, overlap_substeps=2)
    rh, rg, ph, pm, radii = _scene(4, seed=6)
    planner = SIGPPlanner(cfg)
    t = _terms(planner, rh, rg, ph, pm, radii)
    r_mean, r_var = (x.numpy() for x in refine_steps(t.robot.mean, t.robot.var, 2))
    p_mean, p_var = (x.numpy() for x in refine_steps(t.peds.mean, t.peds.var, 2))
    nreg = t.num_regular
    near = 0.0
    for i in range(4):
        rho = cfg.robot_radius + float(radii[i]) + cfg.safety_margin
        d2 = ((r_mean[0, :nreg, None] - p_mean[0, i][None]) ** 2).sum(-1)  # (L, K, T')
        v = r_var[0, :nreg, None] + p_var[0, i][None]
        prob = np.minimum(rho ** 2 / (2 * v) * np.exp(-d2 / (2 * v)), 1.0)
        with np.errstate(divide="ignore"):  # certain contact: log 0, floored below
            want = np.maximum(np.log1p(-prob), -100.0).sum(-1) * cfg.interaction_weight
        got = t.log_lambda[0, :nreg, i].numpy()
        near = max(near, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert near > 1e-3  # contact within reach


def test_crowd_crowd_terms_with_radii_use_the_sum_of_the_two_radii():
    cfg = SIGPConfig(dtype="float64", selection="full")
    rh, rg, ph, pm, radii = _scene(4, seed=8)
    planner = SIGPPlanner(cfg)
    t = _terms(planner, rh, rg, ph, pm)
    lam = planner.log_lambda_peds(t.peds, radii.unsqueeze(0))
    for i in range(4):
        for j in range(4):
            ref = planner.replace(ped_radius=float(radii[i] + radii[j]) / 2).log_lambda_peds(t.peds)
            assert torch.allclose(lam[0, i, :, j], ref[0, i, :, j], rtol=1e-10, atol=1e-12)


def _same(a, b, tol=1e-10):
    return all(torch.allclose(x.to(torch.float64), y.to(torch.float64), rtol=tol, atol=tol) for x, y in zip(a, b))


def test_one_radius_for_everybody_equals_the_configured_radius_on_every_path():
    cfg = SIGPConfig(dtype="float64")
    rh, rg, ph, pm, _ = _scene(6, seed=1)
    planner = SIGPPlanner(cfg)
    big = planner.replace(ped_radius=0.45)
    r = torch.full([6], 0.45, dtype=torch.float64)
    want = big.plan(rh, rg, ph, pm)
    got = planner.plan(rh, rg, ph, pm, peds_radius=r)
    assert _same((want.velocity, want.robot_mean, want.score, want.risk), (got.velocity, got.robot_mean, got.score,
                                                                            got.risk))
    assert int(got.robot_basis) == int(want.robot_basis)
    assert float((planner.plan(rh, rg, ph, pm).risk - got.risk).abs()) > 1e-4  # the radius mattered
    assert _same((planner.plan(rh, rg, ph, pm, peds_radius=0.45).score,), (want.score,))  # one number
    batch = planner.plan_batch(rh[None].expand(2, -1, -1), rg[None].expand(2, -1), ph[None].expand(2, -1, -1, -1),
                               pm[None].expand(2, -1, -1), peds_radius=r[None].expand(2, -1))
    assert _same((batch.velocity[1], batch.score[1]), (want.velocity, want.score))
    soft = planner.soft_plan(rh, rg, ph, pm, temperature=0.5, peds_radius=r)
    soft_want = big.soft_plan(rh, rg, ph, pm, temperature=0.5)
    assert _same((soft.velocity, soft.score), (soft_want.velocity, soft_want.score))
    script = E.export_torchscript(planner)
    out = script(rh, rg, ph, pm, r)
    assert _same((out[0], out[1], out[4], out[6]), (want.velocity, want.robot_mean, want.score, want.risk))
    out_b = script.plan_batch(rh[None], rg[None], ph[None], pm[None], None, r[None])
    assert _same((out_b[0][0], out_b[4][0]), (want.velocity, want.score))


def test_torch_export_takes_radii_when_asked_and_matches_eager():
    cfg = SIGPConfig(dtype="float64")
    planner = SIGPPlanner(cfg)
    prog = E.export_program(planner, peds_radius=True)
    assert len(prog.graph_signature.user_inputs) == 5
    assert len(E.export_program(planner).graph_signature.user_inputs) == 4
    mod = prog.module()
    for seed, n in ((1, 6), (2, 3), (4, 0)):
        rh, rg, ph, pm, radii = _scene(max(n, 1), seed=seed)
        ph, pm, radii = ph[:n], pm[:n], radii[:n]
        want = planner.plan(rh, rg, ph, pm, peds_radius=radii)
        got = mod(rh, rg, ph, pm, radii)
        assert _same((got[0], got[1], got[4], got[6]), (want.velocity, want.robot_mean, want.score, want.risk))


def test_the_configured_radius_given_explicitly_is_the_plan_without_radii_bit_for_bit():
    for dtype in ("float32", "float64"):
        planner = SIGPPlanner(SIGPConfig(dtype=dtype))
        rh, rg, ph, pm, _ = _scene(7, seed=4, dtype=planner.config.torch_dtype)
        a = planner.plan(rh, rg, ph, pm)
        b = planner.plan(rh, rg, ph, pm, peds_radius=torch.full([7], planner.config.ped_radius,
                                                                 dtype=planner.config.torch_dtype))
        assert torch.equal(a.velocity, b.velocity) and torch.equal(a.score, b.score) and torch.equal(a.risk, b.risk)


def test_parity_and_a_loaded_program_with_radii(tmp_path):
    """``parity(peds_radius=True)`` draws radii for both sides; a saved five-input
    program loads (``export.load``) and plans as the eager planner does."""
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    res = E.parity(planner, E.export_torchscript(planner), 6, seed=3, max_n=8, peds_radius=True)
    assert res["ok"] and res["mismatching"] == 0
    path = tmp_path / "planner.pt2"
    E.save(planner, str(path), "export", peds_radius=True)
    mod = E.load(str(path))
    rh, rg, ph, pm, radii = _scene(5, seed=9)
    want = planner.plan(rh, rg, ph, pm, peds_radius=radii)
    got = mod(rh, rg, ph, pm, radii)
    assert _same((got[0], got[4]), (want.velocity, want.score))


def test_sigp_simulate_uniform_radius_reaches_the_controller(monkeypatch):
    from sigp_torch.cli import main
    from sigp_torch.sim import harness

    built = []
    real = harness.make_controller

    def spy(name, **kw):
        built.append(kw.get("peds_radius", True))
        return real(name, **kw)

    monkeypatch.setattr(harness, "make_controller", spy)
    for flag, want in ((["--uniform-radius"], False), ([], True)):
        built.clear()
        assert main(["simulate", "--scenario", "crowdnav_pp", "--planner", "sigp", "--episodes", "1",
                     "--max-steps", "2", "--no-progress", *flag]) == 0
        assert built and all(b is want for b in built)


def test_a_larger_person_is_given_a_wider_berth():
    """A person standing 0.75 m beside the straight path: at 0.2 m the straight line
    is safe; at 0.6 m its contact risk is higher and the robot takes another basis."""
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    rh = torch.zeros(1, 2, dtype=torch.float64)
    rg = torch.tensor([0.0, 8.0], dtype=torch.float64)
    ph = torch.tensor([0.75, 1.5], dtype=torch.float64).expand(1, 8, 2).clone()
    small = planner.plan(rh, rg, ph, peds_radius=[0.2])
    large = planner.plan(rh, rg, ph, peds_radius=[0.6])
    assert int(small.robot_basis) != int(large.robot_basis)
    t_small = _terms(planner, rh, rg, ph, None, torch.tensor([0.2], dtype=torch.float64))
    t_large = _terms(planner, rh, rg, ph, None, torch.tensor([0.6], dtype=torch.float64))
    assert bool((t_large.log_lambda <= t_small.log_lambda + 1e-12).all())
    gap_small = core.contact_risk(planner.settings(), t_small)[0, int(small.robot_basis)]
    gap_large = core.contact_risk(planner.settings(), t_large)[0, int(small.robot_basis)]
    assert float(gap_large) > float(gap_small)


def test_soft_plan_is_differentiable_in_the_radii():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    rh, rg, ph, pm, radii = _scene(4, seed=3)
    r = radii.clone().requires_grad_(True)

    def f(x):
        return planner.soft_plan(rh, rg, ph, pm, temperature=0.5, peds_radius=x).velocity

    vel = f(r)
    g = torch.autograd.grad(vel.sum(), r)[0]
    assert bool(torch.isfinite(g).all()) and float(g.abs().max()) > 1e-6
    for i in range(4):
        e = torch.zeros(4, dtype=torch.float64)
        e[i] = 1e-6
        with torch.no_grad():
            fd = (f(radii + e).sum() - f(radii - e).sum()) / 2e-6
        assert abs(float(fd) - float(g[i])) <= 1e-4 * max(1.0, abs(float(fd)))


@pytest.mark.parametrize("radius, message", [
    ([0.3, 1e39, 0.3], "peds_radius: pedestrian 1 is 1e+39; expected a finite radius >= 0 (m) in torch.float32"),
    ([0.3, float("nan"), 0.3], "peds_radius: pedestrian 1 is nan; expected a finite radius >= 0 (m)"),
    ([0.3, 0.3, -0.1], "peds_radius: pedestrian 2 is -0.1; expected a finite radius >= 0 (m)"),
    ([0.3, 0.3], "peds_radius: expected shape (3,) (one radius per pedestrian), got (2,)"),
    ([True, False, True], "peds_radius: expected real numbers, got dtype torch.bool"),
])
def test_bad_radii_are_one_line_errors_naming_the_pedestrian(radius, message):
    planner = SIGPPlanner()
    rh, rg, ph, pm, _ = _scene(3, seed=2, dtype=torch.float32)
    with pytest.raises(ValueError) as err:
        planner.plan(rh, rg, ph, pm, peds_radius=radius)
    assert str(err.value) == message
    script = E.export_torchscript(planner)
    # TorchScript prints floats with 17 digits: the value is matched loosely there
    head, sep, tail = message.partition(" is ")
    pattern = re.escape(head) + r" is [^;]+" + re.escape(tail[tail.index(";"):]) if ";" in tail else re.escape(message)
    with pytest.raises(Exception, match=pattern):
        script(rh, rg, ph, pm, torch.tensor(radius, dtype=torch.float64 if not isinstance(radius[0], bool)
                                            else torch.bool))


def test_batched_radius_errors_name_the_scene_and_padding_is_not_checked():
    planner = SIGPPlanner()
    rh, rg, ph, pm, _ = _scene(3, seed=2, dtype=torch.float32)
    b = (rh[None].expand(2, -1, -1), rg[None].expand(2, -1), ph[None].expand(2, -1, -1, -1),
         pm[None].expand(2, -1, -1))
    r = torch.full([2, 3], 0.3)
    r[1, 2] = float("inf")
    with pytest.raises(ValueError, match=r"^peds_radius: scene 1, pedestrian 2 is inf; "):
        planner.plan_batch(*b, peds_radius=r)
    agents = torch.ones(2, 3, dtype=torch.bool)
    agents[1, 2] = False  # padding: its radius is not read
    out = planner.plan_batch(*b, agent_mask=agents, peds_radius=r)
    assert bool(torch.isfinite(out.score).all())


def test_the_simulator_controller_passes_the_observed_radii(monkeypatch):
    from sigp_torch.sim.controllers import SIGPController
    from sigp_torch.sim.scenarios import load_scenario
    from sigp_torch.sim.episode import EpisodeRunner

    seen = []
    real = SIGPPlanner.plan

    def spy(self, *args, peds_radius=None, **kw):
        seen.append(None if peds_radius is None else peds_radius.clone())
        return real(self, *args, peds_radius=peds_radius, **kw)

    monkeypatch.setattr(SIGPPlanner, "plan", spy)
    scen = load_scenario("crowdnav_pp", {})
    for own in (True, False):
        seen.clear()
        ctrl = SIGPController("sigp", peds_radius=own)
        run = EpisodeRunner(scen, seed=7)
        ctrl.reset(run.info)
        obs = run.observation(ctrl.dt, ctrl.history)
        assert len(obs.peds_radius) > 1
        ctrl.act(obs)
        if own:
            assert seen[0] is not None
            assert np.allclose(seen[0].numpy(), obs.peds_radius, atol=1e-6)
            assert float(seen[0].max() - seen[0].min()) > 0.01  # the scenario's radii differ
        else:
            assert seen[0] is None
