"""``sigp_torch.core``: one planning core for every path.

* the sparse overlap equals the dense per-pair formula (``overlap.log_overlap_marginals``,
  itself checked against scipy in test_overlap.py), for every method and substep count;
* the parity matrix: overlap mode x pointwise method x substeps x selection x dtype,
  eager ``plan`` == TorchScript == ``torch.export`` (star) == the training terms;
* the three drift bugs of the hand-kept twins, each with a test that failed before:
  training ignored ``overlap_substeps``, ``torch.export`` failed for ``paper-joint``,
  a config mixing 2- and 3-tuple ``ped_intents`` saved a checkpoint that could not be loaded;
* finite gradients of ``log_overlap`` where two means coincide (``gradcheck``).
"""
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch import export as E
from sigp_torch.checkpoint import load_planner, save_planner
from sigp_torch.learn import joint_terms
from sigp_torch.overlap import log_overlap, log_overlap_marginals, noncollision_table, refine_steps
from sigp_torch.validate import check_scene


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def scenes(cfg, count, seed, max_n=6, fixed=False):
    gen = torch.Generator().manual_seed(seed)
    out = []
    for i in range(count):
        n = [0, 1, 3, max_n][i % 4]
        kw = {"m": cfg.history + 1, "m_r": cfg.robot_history + 1} if fixed else {}
        out.append(E.parity_scene(gen, n, cfg.torch_dtype, cfg.history, dt=cfg.dt, **kw))
    return out


def dense_log_lambda(planner, robot, peds):
    """``log Lambda (B, L, n, K)`` by the dense per-pair formula on refined steps."""
    cfg = planner.config
    r_mean, r_var = refine_steps(robot.mean, robot.var, cfg.overlap_substeps)
    p_mean, p_var = refine_steps(peds.mean, peds.var, cfg.overlap_substeps)
    table = noncollision_table(r_mean.dtype, r_mean.device) if cfg.pointwise_method == "table" else None
    return log_overlap_marginals(r_mean[:, :, None, None], r_var[:, :, None, None], p_mean[:, None], p_var[:, None],
                                 cfg.contact_distance, "pointwise", cfg.pointwise_method, table)


@pytest.mark.parametrize("method", ["exact", "table"])
@pytest.mark.parametrize("substeps", [1, 3])
def test_sparse_overlap_equals_dense(method, substeps):
    cfg = SIGPConfig(dtype="float64", pointwise_method=method, overlap_substeps=substeps,
                     robot_flex_scales=(0.25, 1.0), ped_flex_scales=(0.1, 0.3, 1.0))
    planner = SIGPPlanner(cfg)
    hits = 0
    for rh, rg, ph, pm in scenes(cfg, 8, seed=5):
        rh, rg, ph, pm, _ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:5]
        with torch.no_grad():
            t = planner.terms(rh, rg, ph, pm, with_evasive=True)
            ref = dense_log_lambda(planner, t.robot, t.peds)
        v = t.valid[:, None, :, None]
        got = t.log_lambda / cfg.interaction_weight
        hits += int((ref * v < -1e-6).sum())
        assert torch.allclose(got * v, ref * v, rtol=1e-10, atol=1e-12)
        assert bool((got[~v.expand_as(got)] == 0).all())  # unobserved pedestrians: no overlap
    assert hits > 0  # near pairs were present


MODES = [("pointwise", "table"), ("pointwise", "exact"), ("small-radius", "table"), ("paper-joint", "table")]


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("mode,method", MODES)
@pytest.mark.parametrize("selection", ["star", "sampled"])
def test_parity_matrix_eager_torchscript_training(mode, method, substeps, selection, dtype):
    cfg = SIGPConfig(overlap=mode, pointwise_method=method, overlap_substeps=substeps, selection=selection,
                     dtype=dtype, num_samples=64)
    planner = SIGPPlanner(cfg)
    rtol = 1e-10 if dtype == "float64" else 1e-5
    res = E.parity(planner, E.export_torchscript(planner), scenes=6, seed=3, max_n=6, rtol=rtol)
    assert res["ok"], res["mismatches"]
    # the training terms are the planner's regular terms (same functions, same objective)
    for rh, rg, ph, pm in scenes(cfg, 4, seed=9):
        rh, rg, ph, pm, _ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:5]
        with torch.no_grad():
            tr = joint_terms(planner, rh, rg, ph, pm)
            pl = planner.terms(rh, rg, ph, pm, with_evasive=False)
        for a, b in ((tr.robot.mean, pl.robot.mean), (tr.peds.mean, pl.peds.mean), (tr.peds.log_w, pl.peds.log_w),
                     (tr.log_lambda, pl.log_lambda)):
            assert torch.allclose(a, b, rtol=rtol, atol=1e-12)


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("mode,method", MODES)
def test_parity_matrix_torch_export(mode, method, substeps):
    cfg = SIGPConfig(overlap=mode, pointwise_method=method, overlap_substeps=substeps, dtype="float64")
    planner = SIGPPlanner(cfg)
    program = E.export_program(planner)  # paper-joint failed here before (its Cholesky branched on values)
    res = E.parity(planner, program.module(), scenes=6, seed=4, max_n=6, rtol=1e-10, fixed_history=True)
    assert res["ok"], res["mismatches"]


def test_training_scores_the_planners_objective_with_substeps():
    """Before, ``learn.log_lambda_pruned`` ignored ``overlap_substeps`` (0.43 nats
    off at 3): the training terms must be ``beta`` times the dense refined overlap."""
    cfg = SIGPConfig(dtype="float64", overlap_substeps=3, max_speed=2.0)
    planner = SIGPPlanner(cfg)
    worst = 0.0
    for rh, rg, ph, pm in scenes(cfg, 8, seed=2):
        rh, rg, ph, pm, _ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:5]
        with torch.no_grad():
            tr = joint_terms(planner, rh, rg, ph, pm)
            ref = cfg.interaction_weight * dense_log_lambda(planner, tr.robot, tr.peds)
            one = cfg.interaction_weight * dense_log_lambda(planner.replace(overlap_substeps=1), tr.robot, tr.peds)
        v = tr.valid[:, None, :, None]
        assert torch.allclose(tr.log_lambda * v, ref * v, rtol=1e-10, atol=1e-12)
        if ref.numel():
            worst = max(worst, float(((ref - one) * v).abs().max()))
    assert worst > 1e-3  # substeps change the objective on these scenes


def test_mixed_intent_tuples_round_trip_through_a_checkpoint(tmp_path):
    cfg = SIGPConfig(ped_intents=((1.0, 0.0), (1.0, 0.4, -2.0), (0.6, 0.0, -1.0)))
    planner = SIGPPlanner(cfg)
    path = save_planner(planner, tmp_path / "mixed.pt")
    loaded = load_planner(path)  # failed before: the proposer was built from the ragged tuples
    assert torch.equal(loaded.proposer.intents, planner.proposer.intents)
    rh, rg, ph, pm = scenes(cfg, 3, seed=1)[2]
    a, b = planner.plan(rh, rg, ph, pm), loaded.plan(rh, rg, ph, pm)
    assert torch.equal(a.velocity, b.velocity) and int(a.robot_basis) == int(b.robot_basis)


@pytest.mark.parametrize("mode,method", [("pointwise", "exact"), ("pointwise", "table"), ("small-radius", "exact")])
def test_log_overlap_gradcheck_at_coincident_means(mode, method):
    """The means coincide at some steps (gap exactly 0): the gradient is finite
    and matches finite differences (it was NaN: sqrt of a zero squared distance)."""
    t = 6
    base = torch.linspace(0.0, 2.0, t, dtype=torch.float64)
    ma = torch.stack((base, 0.2 * base), -1).requires_grad_(True)
    mb = ma.detach().clone()
    mb[3:] += torch.tensor([0.4, -0.3], dtype=torch.float64)  # steps 0-2 coincide exactly
    mb.requires_grad_(True)
    cov = (0.05 + 0.02 * torch.arange(t, dtype=torch.float64)).diag()

    def f(a, b):
        return log_overlap(a, cov, b, cov, 0.5, mode, method)

    out = f(ma, mb)
    out.backward()
    assert bool(torch.isfinite(ma.grad).all()) and bool(torch.isfinite(mb.grad).all())
    if method == "exact":
        assert torch.autograd.gradcheck(f, (ma, mb), eps=1e-6, atol=1e-5, rtol=1e-4)
    for dtype in (torch.float32, torch.float64):
        a = ma.detach().to(dtype).requires_grad_(True)
        log_overlap(a, cov.to(dtype), mb.detach().to(dtype), cov.to(dtype), 0.5, mode, method).backward()
        assert bool(torch.isfinite(a.grad).all())


def _cluster(gen, shape, dtype):
    """Means ``shape + (T, 2)`` in a 3 m square (many pairs within reach), smooth in time."""
    start = torch.rand(shape + (1, 2), generator=gen, dtype=torch.float64) * 3.0
    vel = (torch.rand(shape + (1, 2), generator=gen, dtype=torch.float64) - 0.5) * 0.8
    return (start + vel * torch.arange(12, dtype=torch.float64).view(12, 1)).to(dtype)


@pytest.mark.parametrize("method", ["exact", "table"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_sparse_pointwise_sums_and_window_equal_the_dense_formula(method, dtype):
    """``overlap_sparse.sparse_pointwise`` (culled coarse to fine) against every pair and step
    evaluated densely: the sums over ``steps`` and the per-step window, several
    flexibility scales on both sides, unobserved pedestrians 0; gradients too."""
    from sigp_torch.overlap import log_noncollision
    from sigp_torch.overlap_sparse import sparse_pointwise

    gen = torch.Generator().manual_seed(11)
    s_r, s_p, li, ii, b, n, rho = 2, 3, 5, 4, 2, 6, 0.85
    r_int = _cluster(gen, (b, li), dtype).requires_grad_(True)  # one mean per intention
    p_int = _cluster(gen, (b, n, ii), dtype).requires_grad_(True)
    r_mean = r_int.repeat_interleave(s_r, 1)  # shape: (B, L, T, 2), the scales share a mean
    p_mean = p_int.repeat_interleave(s_p, 2)  # shape: (B, n, K, T, 2)
    r_var = (torch.rand(b, li * s_r, 12, generator=gen, dtype=torch.float64) * 0.05 + 1e-4).to(dtype)
    p_var = (torch.rand(b, n, ii * s_p, 12, generator=gen, dtype=torch.float64) * 0.1 + 1e-4).to(dtype)
    r_var.requires_grad_(True)
    valid = torch.rand(b, n, generator=gen) < 0.8
    table = noncollision_table(dtype, torch.device("cpu")) if method == "table" else None
    lam, win = sparse_pointwise(r_mean, r_var, p_mean, p_var, valid, s_r, s_p, rho, method, table, 10, 4)
    gap = torch.sqrt(((r_mean[:, :, None, None] - p_mean[:, None]) ** 2).sum(-1))  # (B, L, n, K, T)
    per = log_noncollision(gap, r_var[:, :, None, None] + p_var[:, None], rho, method, table)
    per = per * valid[:, None, :, None, None].to(dtype)
    tol = {"rtol": 1e-10, "atol": 1e-12} if dtype == torch.float64 else {"rtol": 1e-5, "atol": 1e-5}
    assert torch.allclose(lam, per[..., :10].sum(-1), **tol)
    assert win.shape == per[..., :4].shape and torch.allclose(win, per[..., :4], **tol)
    assert float((per[..., :4] < -1e-3).sum()) > 20  # pairs within reach were present
    if dtype == torch.float64:
        g_sparse = torch.autograd.grad((lam.sum() + win.sum()), (r_int, r_var, p_int), retain_graph=True)
        g_dense = torch.autograd.grad((per[..., :10].sum() + per[..., :4].sum()), (r_int, r_var, p_int))
        for a, d in zip(g_sparse, g_dense):
            assert bool(torch.isfinite(a).all()) and torch.allclose(a, d, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("weights", ["prior", "conditional"])
def test_window_log_free_equals_the_dense_formula(weights):
    """``core.window_log_free`` (sparse for the prior weights: out-of-reach pairs
    take the pedestrian's ``logsumexp_k log w``) against the formula over every pair."""
    from sigp_torch import core

    cfg = SIGPConfig(dtype="float64", risk_weights=weights)
    planner = SIGPPlanner(cfg)
    hits = 0
    for rh, rg, ph, pm in scenes(cfg, 8, seed=21, max_n=12):
        rh, rg, ph, pm, _ = check_scene(rh, rg, ph, pm, cfg.torch_dtype)[:5]
        with torch.no_grad():
            t = planner.terms(rh, rg, ph, pm)
            got = core.window_log_free(planner.settings(), t)
        log_w = t.peds.log_w.unsqueeze(1)
        if weights == "conditional":
            log_w = torch.log_softmax(log_w + t.log_lambda, -1)
        per = torch.logsumexp(log_w.unsqueeze(-1) + t.log_free, -2)
        per = torch.where(t.valid[:, None, :, None], per, torch.zeros_like(per))
        assert torch.allclose(got, per.sum(-2).clamp_max(0.0), rtol=1e-12, atol=1e-14)
        hits += int((got < -1e-6).sum())
    assert hits > 0


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_traceable_cholesky_takes_each_matrix_first_success(dtype):
    """``cholesky_jitter(traceable=True)`` (every attempt in one batched call, for
    torch.export) equals the eager schedule matrix by matrix; NaN where none succeeds."""
    from sigp_torch.numerics import cholesky_jitter

    gen = torch.Generator().manual_seed(5)
    x = torch.randn(30, 6, 4, generator=gen, dtype=dtype)
    m = x @ x.transpose(-1, -2) * 50.0  # rank 4 of 6: needs jitter
    m[:8] = m[:8] + 3.0 * torch.eye(6, dtype=dtype)  # positive definite
    m[8] = -torch.eye(6, dtype=dtype)  # never
    got = cholesky_jitter(m, traceable=True)
    ok = ~torch.isnan(got).flatten(1).any(-1)
    assert not bool(ok[8]) and int(ok.sum()) >= 20
    assert torch.equal(got[ok], cholesky_jitter(m[ok]))
    with pytest.raises(ValueError):
        cholesky_jitter(m)
