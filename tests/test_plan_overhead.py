"""The per-plan overhead cuts keep every result: the reused ``PlannerParams``,
the evasive and escape bases conditioned in one call, the one-screen input check."""
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner, core
from sigp_torch.bases import goal_frame, robot_bases_hyper
from sigp_torch.fallback_bases import escape_bases_hyper, evasive_bases_hyper
from sigp_torch.scenes import random_scene
from sigp_torch.validate import check_scene


def test_params_are_reused_without_gradients_and_rebuilt_when_a_parameter_changes():
    planner = SIGPPlanner(SIGPConfig())
    with torch.no_grad():
        first = planner.params()
        assert planner.params() is first
        planner.robot_kernel.raw_noise_scale.add_(0.5)  # in place: its version changes
        second = planner.params()
        assert second is not first and not torch.equal(second.robot_hyper, first.robot_hyper)
        planner.load_state_dict(SIGPPlanner(SIGPConfig()).state_dict())
        third = planner.params()
        assert third is not second and torch.equal(third.robot_hyper, first.robot_hyper)
    fresh = planner.params()  # with gradients: built anew, differentiable
    assert fresh is not third and fresh.robot_hyper.requires_grad


def test_plans_follow_a_changed_parameter():
    cfg = SIGPConfig()
    scene = random_scene(6, cfg.history, cfg.dt, seed=3)
    planner = SIGPPlanner(cfg)
    planner.plan(*scene)
    with torch.no_grad():
        planner.crowd.raw_flex.mul_(3.0)
    want = SIGPPlanner(cfg)
    want.load_state_dict(planner.state_dict())
    a, b = planner.plan(*scene), want.plan(*scene)
    assert torch.equal(a.velocity, b.velocity) and torch.equal(a.score, b.score)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_evasive_and_escape_bases_in_one_call_equal_each_alone(dtype):
    """In the goal frame, where the planner builds them, bit for bit; in the world
    frame (the bases' own functions on world coordinates) to rounding."""
    planner = SIGPPlanner(SIGPConfig(dtype=dtype))
    p, s = planner.params(), planner.settings()
    rh = torch.tensor([[[0.0, 0.0], [0.3, 0.1]], [[1.0, 2.0], [1.0, 2.0]]], dtype=p.robot_hyper.dtype)[:, -1:]
    rg = torch.tensor([[4.0, 3.0], [1.0, 2.0]], dtype=rh.dtype)  # the second at its goal
    cur, dist, unit, _ = goal_frame(rh, rg)
    turn = torch.where((dist > 1e-6).unsqueeze(-1), unit, torch.tensor([1.0, 0.0], dtype=rh.dtype))
    both = core.robot_frame(p, s, rh, cur, dist, turn, True)
    regular = core.robot_frame(p, s, rh, cur, dist, turn, False)
    on = (dist > 1e-6).to(rh.dtype)
    zero = torch.zeros_like(on)
    frame = (torch.zeros_like(cur), dist, torch.stack((on, zero), -1), torch.stack((zero, on), -1))
    rh_f, rg_f = torch.zeros_like(rh), torch.stack((dist, zero), -1)
    ev = evasive_bases_hyper(p.robot_hyper, rh_f, rg_f, s.dt, s.horizon, p.evasive, s.robot_goal_noise, p.robot_flex,
                             p.robot_log_flex_prior, False, frame)
    esc = escape_bases_hyper(p.robot_hyper, rh_f, rg_f, s.dt, s.horizon, s.escape_headings, s.escape_velocity,
                             s.robot_goal_noise, p.robot_flex, p.robot_log_flex_prior, False, frame)
    for name in ("mean", "cov", "var", "log_w"):
        want = torch.cat((getattr(regular, name), getattr(ev, name), getattr(esc, name)), 1)
        assert torch.equal(getattr(both, name), want), name
    world = core.robot_bases_all(p, s, rh, rg, True)
    tol = {"rtol": 1e-12, "atol": 1e-12} if dtype == "float64" else {"rtol": 1e-5, "atol": 2e-6}
    for got, want in zip(world, _world_bases(p, s, rh, rg)):
        torch.testing.assert_close(got, want, **tol)


def test_robot_errors_still_come_before_mask_errors():
    rh = torch.tensor([[0.0, 0.0], [float("nan"), 1.0]])
    ph = torch.zeros(2, 8, 2)
    with pytest.raises(ValueError, match="robot_history: step 1 is not finite"):
        check_scene(rh, torch.zeros(2), ph, torch.ones(2, 8, dtype=torch.int64), torch.float32, local=True)
    with pytest.raises(ValueError, match="robot_goal: is not finite"):
        check_scene(rh[:1], torch.tensor([float("inf"), 0.0]), ph, torch.ones(2, 7, dtype=torch.bool),
                    torch.float32, local=True)
    with pytest.raises(ValueError, match="peds_mask: expected shape"):
        check_scene(rh[:1], torch.zeros(2), ph, torch.ones(2, 7, dtype=torch.bool), torch.float32, local=True)


# ------------------------------------------------- fixed-time factors
def _without_fixed(p: core.PlannerParams) -> core.PlannerParams:
    """``p`` with its fixed-time factors emptied: every conditioning computed per call."""
    empty = p.robot_speeds.new_zeros(0)
    return p._replace(evasive_chol=empty, evasive_v=empty, evasive_cov=empty, ped_k_cv=empty, ped_k_bases=empty,
                      **{f: empty for f in core.ROBOT_FRAME_FIELDS})


def _scene(cfg: SIGPConfig, n: int, seed: int, m_r: int, m: int):
    rh, rg, ph, pm = random_scene(n, max(m, cfg.history), cfg.dt, seed=seed, dtype=cfg.torch_dtype)
    rh = torch.cat([rh[:1] - 0.3 * (k + 1) for k in reversed(range(max(0, m_r - rh.shape[0])))] + [rh])[-m_r:]
    ph, pm = ph[:, -m:], pm[:, -m:].clone()
    if n > 1:
        pm[1, : m // 2] = False  # a person seen for half the window
    return check_scene(rh, rg, ph, pm, cfg.torch_dtype, local=True)[:4]


@pytest.mark.parametrize("changes", [{}, {"dtype": "float64"}, {"robot_history": 2}, {"escape_headings": 0},
                                     {"evasive_moves": ()}, {"history": 5, "horizon": 7}, {"robot_retime": 0}])
def test_fixed_time_factors_give_the_terms_computed_per_call(changes):
    """The kept factors change no basis, weight or overlap: the same tensors as
    conditioning every time (bit for bit), also for histories of other lengths
    (where they do not fit and are not used) and for batches."""
    cfg = SIGPConfig(**changes)
    planner = SIGPPlanner(cfg)
    gen = torch.Generator().manual_seed(5)
    with torch.no_grad():
        for prm in planner.parameters():
            prm.add_(0.1 * torch.randn(prm.shape, generator=gen, dtype=prm.dtype))
        p, s = planner.params(), planner.settings()
        assert p.ped_k_cv.shape == (cfg.history + 2,) * 2
        assert p.ped_k_bases.shape == (cfg.history + 1 + cfg.horizon,) * 2
        n_moves = len(cfg.evasive_moves) + (cfg.escape_headings if cfg.evasive_moves else 0)
        assert p.evasive_chol.shape[0] == n_moves
        plain = _without_fixed(p)
        for k, (n, m_r, m) in enumerate([(0, cfg.robot_history, cfg.history), (3, cfg.robot_history, cfg.history),
                                         (9, cfg.robot_history + 1, cfg.history + 2),
                                         (4, cfg.robot_history, cfg.history - 1)]):
            rh, rg, ph, pm = _scene(cfg, n, 40 + k, m_r, m)
            for b in (1, 3):  # one scene, and a batch of three moved apart
                shift = torch.arange(b, dtype=rh.dtype).view(b, 1, 1) * 0.2
                args = (rh.expand(b, -1, -1) + shift, rg.expand(b, -1), ph.expand(b, -1, -1, -1) + shift.unsqueeze(1),
                        pm.expand(b, -1, -1))
                got, want = [], []
                for params, out in ((p, got), (plain, want)):
                    ph_, pm_, noise, valid, cur, end = core.pedestrian_inputs(params, s, args[2], args[3])
                    goals, log_prior = planner.proposer(ph_, pm_, cur, end)
                    t = core.joint_terms(params, s, args[0], args[1], ph_, pm_, noise, valid, goals, log_prior,
                                         cur, end, True, True)
                    out += [cur, end, *t.robot, *t.peds, t.log_lambda, t.log_free]
                for a, w in zip(got, want):
                    assert a.shape == w.shape and torch.equal(a, w)


def test_fixed_time_factors_follow_the_parameters_and_are_left_out_under_autograd():
    planner = SIGPPlanner(SIGPConfig())
    with torch.no_grad():
        before = planner.params()
        planner.robot_kernel.raw_acceleration.add_(0.3)
        planner.crowd.kernel.raw_velocity_scale.add_(0.2)
        after = planner.params()
    for name in ("evasive_chol", "evasive_v", "evasive_cov", "ped_k_cv", "ped_k_bases", "robot_frame_mean",
                 "robot_frame_cov", "robot_frame_var", "robot_frame_log_w", "robot_frame_loglik"):
        assert not torch.equal(getattr(before, name), getattr(after, name)), name
    p = planner.params()  # with gradients: nothing kept (each call conditions as without the factors)
    assert p.evasive_chol.numel() == 0 and p.ped_k_cv.numel() == 0 and p.ped_k_bases.numel() == 0
    assert all(getattr(p, f).numel() == 0 for f in core.ROBOT_FRAME_FIELDS)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gp_factor_is_what_the_conditioning_computes(dtype):
    """``gp_condition_shared`` from a ``gp_factor`` equals it computed in one go (bit
    for bit), and both equal ``gp_condition_hyper`` trajectory by trajectory."""
    from sigp_torch.posterior import gp_condition_hyper, gp_condition_shared, gp_factor

    gen = torch.Generator().manual_seed(2)
    hyper = torch.tensor([4.0, 1.5, 0.2, 0.01], dtype=dtype)
    t_cond = torch.sort(torch.rand(5, 4, generator=gen, dtype=torch.float64) * 3.0, -1)[0].to(dtype)  # (E, C)
    t_pred = torch.linspace(3.2, 6.0, 7, dtype=dtype)
    noise = torch.tensor([0.01, 0.02, 0.05, 0.01], dtype=dtype)
    y = torch.randn(2, 5, 3, 4, 2, generator=gen, dtype=torch.float64).to(dtype)  # (B, E, R, C, 2)
    weighted = torch.tensor([False, True, True, False])
    one = gp_condition_shared(hyper, t_cond.expand(2, 5, 4), y, noise, None, weighted, t_pred)  # as evasive_posterior
    chol, v, cov = gp_factor(hyper, t_cond, noise, t_pred)
    shape = [2, 5]
    factor = (chol.expand(shape + [4, 4]), v.expand(shape + [4, 7]), cov.expand(shape + [7, 7]))
    two = gp_condition_shared(hyper, t_cond, y, noise, None, weighted, t_pred, False, True, None, factor)
    for a, b in zip(one, two):
        assert a.shape == b.shape and torch.equal(a, b)
    tol = 1e-10 if dtype == torch.float64 else 2e-4
    for e in range(5):
        for r in range(3):
            mean, c, ll = gp_condition_hyper(hyper, t_cond[e], y[1, e, r], noise, torch.ones(4, dtype=torch.bool),
                                             weighted, t_pred)
            assert torch.allclose(two[0][1, e, r], mean, rtol=tol, atol=tol)
            assert torch.allclose(two[1][1, e], c, rtol=tol, atol=tol)
            assert torch.allclose(two[2][1, e, r], ll, rtol=tol, atol=tol)


def test_a_new_config_gets_new_fixed_time_factors():
    """The kept factors belong to the settings they were built for: a planner whose
    config is replaced (another step, another goal noise) plans as a fresh one."""
    import dataclasses

    planner = SIGPPlanner(SIGPConfig())
    scene = check_scene(*random_scene(5, 8, 0.4, seed=9, radius=2.0), torch.float32, local=True)[:4]
    with torch.no_grad():
        planner.terms(*scene)
        for change in ({"dt": 0.3}, {"robot_goal_noise": 0.2}):
            planner.config = dataclasses.replace(planner.config, **change)
            a, b = planner.terms(*scene), SIGPPlanner(planner.config).terms(*scene)
            for x, y in ((a.peds.mean, b.peds.mean), (a.robot.mean, b.robot.mean), (a.robot.cov, b.robot.cov),
                         (a.log_lambda, b.log_lambda)):
                assert torch.equal(x, y)


def _world_bases(p, s, rh, rg):
    """Every robot basis conditioned in world coordinates (the bases' own functions,
    no goal frame, no kept tensors): the reference of ``core.robot_bases_all``."""
    rh = rh[..., rh.shape[-2] - min(s.robot_history, rh.shape[-2]):, :]
    frame = goal_frame(rh, rg)
    reg = robot_bases_hyper(p.robot_hyper, rh, rg, s.dt, s.horizon, s.max_speed, p.robot_speeds, p.robot_laterals,
                            s.robot_goal_noise, s.robot_via_noise, p.robot_flex, p.robot_log_flex_prior,
                            s.robot_progress_weight, False, frame, s.robot_retime, s.robot_retime_min)
    ev = evasive_bases_hyper(p.robot_hyper, rh, rg, s.dt, s.horizon, p.evasive, s.robot_goal_noise, p.robot_flex,
                             p.robot_log_flex_prior, False, frame)
    esc = escape_bases_hyper(p.robot_hyper, rh, rg, s.dt, s.horizon, s.escape_headings, s.escape_velocity,
                             s.robot_goal_noise, p.robot_flex, p.robot_log_flex_prior, False, frame)
    return [torch.cat((getattr(reg, f), getattr(ev, f), getattr(esc, f)), 1)
            for f in ("mean", "cov", "var", "log_w", "intent_loglik")]


@pytest.mark.parametrize("robot_history", [1, 2])
def test_goal_frame_bases_equal_the_world_frame_conditioning(robot_history):
    """``robot_bases_all`` (goal frame, and far from the goal the kept
    ``robot_frame_*`` tensors) equals conditioning in world coordinates, float64,
    for goals in every direction, near (within reach), far and at the robot."""
    planner = SIGPPlanner(SIGPConfig(dtype="float64", robot_history=robot_history))
    gen = torch.Generator().manual_seed(8)
    used = 0
    with torch.no_grad():
        p, s = planner.params(), planner.settings()
        assert (p.robot_frame_mean.numel() > 0) == (robot_history == 1)
        for k in range(24):
            rh = torch.randn(3, robot_history, 2, generator=gen, dtype=torch.float64) * 3.0
            rh[:, :-1] = rh[:, -1:] - 0.4 * torch.randn(3, robot_history - 1, 2, generator=gen, dtype=torch.float64)
            ang = torch.rand(3, generator=gen, dtype=torch.float64) * 6.283185307179586
            far = [0.0, 2.0, 9.0][k % 3]  # at the robot, within reach (4.8 m), beyond
            rg = rh[:, -1] + far * torch.stack((ang.cos(), ang.sin()), -1)
            got = core.robot_bases_all(p, s, rh, rg, True)
            for a, w in zip(got, _world_bases(p, s, rh, rg)):
                torch.testing.assert_close(a, w, rtol=1e-10, atol=1e-10)
            if p.robot_frame_mean.numel() > 0:  # served by the kept tensors? poisoned, they show
                bad = p._replace(robot_frame_mean=p.robot_frame_mean + 1.0)
                used += int(not torch.equal(core.robot_bases_all(bad, s, rh, rg, True).mean, got.mean))
    assert used == (8 if robot_history == 1 else 0)  # the far goals, with a one-position history


def test_kept_goal_frame_bases_are_what_the_frame_computes_and_only_out_of_reach():
    """The kept tensors give bit for bit what conditioning in the goal frame gives
    (one scene and a batch, with and without the fallbacks), as copies (a write
    to a plan's bases leaves the next plan alone), and are not used within
    reach of the goal or at it; under ``traceable`` (``torch.cond``) likewise."""
    for dtype in ("float32", "float64"):
        planner = SIGPPlanner(SIGPConfig(dtype=dtype))
        with torch.no_grad():
            p, s = planner.params(), planner.settings()
            plain = p._replace(**{f: p.robot_speeds.new_zeros(0) for f in core.ROBOT_FRAME_FIELDS})
            dt = p.robot_hyper.dtype
            gen = torch.Generator().manual_seed(3)
            for b in (1, 3):
                rh = torch.randn(b, 1, 2, dtype=dt, generator=gen)
                ang = torch.rand(b, dtype=dt, generator=gen) * 6.28
                reach = float(p.robot_frame_reach)
                for dist, kept in ((reach + 1e-3, True), (reach * 3.0, True), (reach - 1e-3, False), (0.0, False)):
                    rg = rh[:, -1] + dist * torch.stack((ang.cos(), ang.sin()), -1)
                    for evasive in (False, True):
                        a = core.robot_bases_all(p, s, rh, rg, evasive)
                        c = core.robot_bases_all(plain, s, rh, rg, evasive)
                        for x, y in zip(a, c):
                            assert x.shape == y.shape and torch.equal(x, y)
                    # the kept tensors are used exactly where the goal is out of reach: poisoned, they show
                    bad = p._replace(robot_frame_mean=p.robot_frame_mean + 1.0)
                    moved = core.robot_bases_all(bad, s, rh, rg, True).mean
                    assert torch.equal(moved, a.mean) != kept
                    first = a.cov.clone()
                    a.cov.mul_(100.0)
                    a.var.mul_(100.0)
                    assert torch.equal(core.robot_bases_all(p, s, rh, rg, True).cov, first)
                    # under ``traceable`` (a ``torch.cond``, run eagerly here) the same choice
                    traced = s._replace(traceable=True)
                    t_bad = core.robot_bases_all(bad, traced, rh, rg, True).mean
                    t_plain = core.robot_bases_all(plain, traced, rh, rg, True).mean
                    assert torch.equal(t_bad, t_plain) != kept
                    if kept:
                        assert torch.equal(core.robot_bases_all(p, traced, rh, rg, True).mean, a.mean)
