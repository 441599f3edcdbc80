"""TorchScript: the core functions compile with torch.jit.script and the
scripted versions give the eager results."""
import numpy as np
import pytest
import torch

import sigp_torch
from sigp_torch.posterior import gp_condition_hyper

F64 = torch.float64
CPU = torch.device("cpu")


@pytest.fixture(scope="module")
def scripted():
    return {
        "log_overlap": torch.jit.script(sigp_torch.log_overlap),
        "argmax_star": torch.jit.script(sigp_torch.argmax_star),
        "logsumexp_star": torch.jit.script(sigp_torch.logsumexp_star),
    }


def random_pair(rng, dtype, t=9):
    mean_a = torch.tensor(rng.normal(0, 1, (4, 1, t, 2)), dtype=dtype)
    mean_b = torch.tensor(rng.normal(0, 1, (1, 3, t, 2)), dtype=dtype)
    a = rng.normal(size=(4, 1, t, t))
    b = rng.normal(size=(1, 3, t, t))
    cov_a = torch.tensor(0.1 * a @ a.transpose(0, 1, 3, 2) / t + 0.05 * np.eye(t), dtype=dtype)
    cov_b = torch.tensor(0.1 * b @ b.transpose(0, 1, 3, 2) / t + 0.05 * np.eye(t), dtype=dtype)
    return mean_a, cov_a, mean_b, cov_b


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("mode, method", [("pointwise", "exact"), ("pointwise", "table"),
                                          ("paper-joint", "exact"), ("small-radius", "exact")])
def test_scripted_log_overlap_equals_eager(rng, scripted, dtype, mode, method):
    args = random_pair(rng, dtype)
    table = sigp_torch.noncollision_table(dtype, CPU) if method == "table" else None
    eager = sigp_torch.log_overlap(*args, 0.7, mode, method, table)
    for _ in range(3):  # the profiling executor re-specialises on the first calls
        script = scripted["log_overlap"](*args, 0.7, mode, method, table)
        assert script.dtype == dtype and script.shape == (4, 3)
        assert torch.allclose(script, eager, rtol=1e-6 if dtype == torch.float32 else 1e-12, atol=0.0)
    assert (eager < -1e-3).any()  # the pairs are close enough to matter


def test_scripted_pointwise_exact_float64_keeps_scipy_accuracy(rng, scripted):
    # the scripted exact method must keep the eager accuracy contract
    # (1e-7 relative or 1e-10 absolute against scipy's ncx2 where >= -20)
    import scipy.stats as st
    n = 2000
    rho = 0.7
    s = np.exp(rng.uniform(np.log(1e-3), np.log(3.0), n))
    gap = np.abs(rho + np.sqrt(s) * rng.uniform(-6, 6, n))
    mean_a = torch.tensor(np.stack((gap, 0 * gap), -1))[:, None, :]
    cov = torch.tensor(s / 2)[:, None, None]
    out = scripted["log_overlap"](mean_a, cov, torch.zeros_like(mean_a), cov, rho, "pointwise", "exact", None)
    ref = st.ncx2.logsf(rho ** 2 / s, df=2, nc=gap ** 2 / s)
    ok = ref >= -20
    err = np.abs(out.numpy() - ref)[ok]
    assert (err <= np.maximum(1e-7 * np.abs(ref[ok]), 1e-10)).all(), f"max err {err.max():.3g}"


def test_scripted_log_overlap_table_without_table_raises(rng, scripted):
    args = random_pair(rng, F64)
    with pytest.raises(Exception, match="table"):
        scripted["log_overlap"](*args, 0.7, "pointwise", "table", None)


@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_scripted_selection_equals_eager(rng, scripted, batch):
    for L, n, k in ((1, 0, 2), (4, 3, 5), (6, 2, 1), (3, 4, 3)):
        lw_r = torch.tensor(rng.normal(size=batch + (L,)))
        lw_p = torch.tensor(rng.normal(size=batch + (n, k)))
        lam = -torch.tensor(rng.exponential(size=batch + (L, n, k)))
        mask = torch.tensor(rng.random(batch + (n,)) < 0.7)
        for m in (None, mask):
            for e, s in zip(sigp_torch.argmax_star(lw_r, lw_p, lam, m), scripted["argmax_star"](lw_r, lw_p, lam, m)):
                assert torch.equal(e, s)
            for e, s in zip(sigp_torch.logsumexp_star(lw_r, lw_p, lam, m),
                            scripted["logsumexp_star"](lw_r, lw_p, lam, m)):
                assert torch.allclose(e, s, rtol=1e-12, atol=1e-12)


def test_scripted_gp_condition_hyper_equals_eager(rng):
    fn = torch.jit.script(gp_condition_hyper)
    kernel = sigp_torch.TimeKernel().double()
    hyper = kernel.hyper().detach()
    c, t = 6, 4
    t_c = torch.tensor(np.sort(rng.uniform(0, 3, (2, c)), -1))
    y_c = torch.tensor(rng.normal(size=(2, c, 2)))
    noise = torch.full((2, c), 0.01, dtype=F64)
    mask = torch.tensor(rng.random((2, c)) < 0.7)
    w = torch.tensor(rng.random((2, c)) < 0.5)
    t_p = torch.tensor(np.sort(rng.uniform(3, 6, (2, t)), -1))
    for e, s in zip(gp_condition_hyper(hyper, t_c, y_c, noise, mask, w, t_p),
                    fn(hyper, t_c, y_c, noise, mask, w, t_p)):
        assert torch.allclose(e, s, rtol=1e-12, atol=1e-12)
