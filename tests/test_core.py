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
