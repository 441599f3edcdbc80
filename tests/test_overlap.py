"""Non-collision coefficients ``log Lambda`` (sigp_torch.overlap) against
independent references.

References used here:
* ``scipy.stats.ncx2.logsf``: for ``Delta ~ N(gap, s I_2)``,
  ``|Delta|^2 / s`` is non-central chi-square with 2 dof and non-centrality
  ``gap^2 / s``, so ``log(1 - P(|Delta| <= rho)) = ncx2.logsf(rho^2/s, 2, gap^2/s)``;
* the central case ``gap = 0`` in closed form, ``-rho^2 / (2 s)``;
* ``torch.distributions.MultivariateNormal`` on the 2T-vector for "paper-joint";
* numpy closed form for "small-radius".
"""
import math

import numpy as np
import pytest
import scipy.stats as st
import torch

import sigp_torch
from sigp_torch.overlap import log_noncollision, noncollision_table

F64 = torch.float64
F32 = torch.float32
CPU = torch.device("cpu")


def ncx2_ref(gap, s, rho):
    """scipy reference of the per-step log non-collision probability (float64)."""
    gap = np.asarray(gap, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    return st.ncx2.logsf(rho ** 2 / s, df=2, nc=gap ** 2 / s)


def draw_steps(rng, m, rho):
    """``m`` per-step (gap, variance) pairs in the stated regime: variance
    log-uniform in [1e-4, 10] m^2, gap in [0, 10] m; half uniform in gap, half
    concentrated within 8 standard deviations of contact (where the values
    are neither 0 nor hopeless), clipped to [0, 10]."""
    s = np.exp(rng.uniform(math.log(1e-4), math.log(10.0), m))
    sd = np.sqrt(s)
    near = np.abs(rho + sd * rng.uniform(-8.0, 8.0, m))
    gap = np.where(rng.random(m) < 0.5, rng.uniform(0.0, 10.0, m), near)
    return np.clip(gap, 0.0, 10.0), s


def check_against_reference(out, ref, rtol, atol):
    """Assert the accuracy contract: close where ref >= -20, else finite and <= -20."""
    out = np.asarray(out, dtype=np.float64)
    assert not np.isnan(out).any()
    assert np.isfinite(out).all()
    assert (out <= 0.0).all()
    ok = ref >= -20.0
    err = np.abs(out[ok] - ref[ok])
    tol = np.maximum(rtol * np.abs(ref[ok]), atol)
    bad = np.nonzero(err > tol)[0]
    assert bad.size == 0, f"{bad.size} values out of tolerance, worst err {err.max():.3g}"
    deep = ~ok
    # the float64 accuracy holds up to the boundary, so allow its relative slack there
    assert (out[deep] <= -20.0 * (1.0 - rtol)).all(), out[deep].max()


@pytest.mark.parametrize("dtype, rtol, atol", [(F64, 1e-7, 1e-10), (F32, 1e-4, 1e-6)])
def test_log_noncollision_exact_matches_scipy_ncx2(rng, dtype, rtol, atol):
    n_mid = n_deep = 0
    for _ in range(24):
        rho = float(rng.uniform(0.1, 1.5))
        gap, s = draw_steps(rng, 2000, rho)
        g = torch.tensor(gap, dtype=dtype)
        v = torch.tensor(s, dtype=dtype)
        # the reference sees the same (rounded) inputs as the code
        ref = ncx2_ref(g.double().numpy(), v.double().numpy(), rho)
        out = log_noncollision(g, v, rho, method="exact")
        assert out.dtype == dtype and out.shape == g.shape
        check_against_reference(out.double().numpy(), ref, rtol, atol)
        n_mid += int(((ref >= -20) & (ref < -1e-6)).sum())
        n_deep += int((ref < -20).sum())
    # the draw really exercises both regimes
    assert n_mid > 8000 and n_deep > 1500


def test_log_noncollision_central_case_closed_form(rng):
    # gap = 0: |Delta|^2 / s is chi-square(2), P(|Delta| > rho) = exp(-rho^2 / (2 s)).
    s = np.exp(rng.uniform(math.log(1e-2), math.log(10.0), 400))
    for rho in (0.1, 0.6, 1.5):
        ref = -rho ** 2 / (2.0 * s)
        out = log_noncollision(torch.zeros(400, dtype=F64), torch.tensor(s), rho).numpy()
        check_against_reference(out, ref, 1e-7, 1e-10)


def test_log_noncollision_radius_zero_and_far_pairs_are_exactly_zero(rng):
    gap = torch.tensor(rng.uniform(0, 10, 200))
    var = torch.tensor(np.exp(rng.uniform(math.log(1e-4), math.log(10.0), 200)))
    assert torch.equal(log_noncollision(gap, var, 0.0), torch.zeros_like(gap))
    # gaps more than 10 standard deviations beyond contact: skipped, exactly 0
    rho = 0.6
    far_gap = rho + (10.5 + 5 * torch.rand(200, dtype=F64)) * var.sqrt()
    for method in ("exact", "table"):
        out = log_noncollision(far_gap, var, rho, method=method, table=noncollision_table(F64, CPU))
        assert torch.equal(out, torch.zeros_like(out))


def test_log_noncollision_deep_values_are_finite_and_monotone(rng):
    # Below -20 the contract is only "finite, decreasing, floored": check
    # monotonicity in the radius and in the gap, and that no -inf/NaN appears
    # even for a certain collision (zero variance at zero gap).
    for dtype in (F64, F32):
        # sweep b = rho / sd at fixed a = gap / sd (radius 1: sd = 1 / b)
        b = torch.linspace(0.01, 200.0, 2001, dtype=torch.float64)
        for a in (0.0, 0.7, 3.0, 25.0, 150.0):
            sd = 1.0 / b
            vals = log_noncollision((a * sd).to(dtype), (sd * sd).to(dtype), 1.0)
            assert torch.isfinite(vals).all()
            assert (vals[1:] <= vals[:-1] + 1e-6 * vals[:-1].abs()).all()
            assert vals[-1] < -20 or a > 150.0
        gaps = torch.linspace(0.0, 5.0, 501, dtype=dtype)
        vals = log_noncollision(gaps, torch.full_like(gaps, 0.01), 1.5)
        assert torch.isfinite(vals).all()
        assert (vals[1:] >= vals[:-1] - 1e-6 * vals[:-1].abs()).all()
        certain = log_noncollision(torch.zeros(3, dtype=dtype), torch.zeros(3, dtype=dtype), 0.6)
        assert torch.isfinite(certain).all() and (certain < -20).all()


@pytest.mark.parametrize("dtype, rtol, atol", [(F64, 1e-7, 1e-10), (F32, 1e-4, 1e-6)])
def test_log_overlap_pointwise_single_steps_match_scipy(rng, dtype, rtol, atol):
    # log_overlap on T = 1 trajectories, batched over N: the variances of the two
    # agents must be summed and the gap taken as the Euclidean norm.
    n = 3000
    rho = float(rng.uniform(0.1, 1.5))
    gap, s = draw_steps(rng, n, rho)
    ang = rng.uniform(0, 2 * math.pi, n)
    share = rng.uniform(0.0, 1.0, n)
    base = rng.normal(0, 5, (n, 2))
    mean_a = torch.tensor(base + np.stack((gap * np.cos(ang), gap * np.sin(ang)), -1), dtype=dtype)[:, None, :]
    mean_b = torch.tensor(base, dtype=dtype)[:, None, :]
    cov_a = torch.tensor(s * share, dtype=dtype)[:, None, None]
    cov_b = torch.tensor(s * (1 - share), dtype=dtype)[:, None, None]
    out = sigp_torch.log_overlap(mean_a, cov_a, mean_b, cov_b, rho, mode="pointwise", method="exact")
    assert out.shape == (n,)
    # reference from the rounded inputs the code actually sees
    d = (mean_a - mean_b)[:, 0].double().numpy()
    s_in = (cov_a + cov_b)[:, 0, 0].double().numpy()
    ref = ncx2_ref(np.hypot(d[:, 0], d[:, 1]), s_in, rho)
    if dtype == F32:
        # float32 loses ~1e-6 m on the gap when the means are ~5 m from the origin
        atol = max(atol, 2e-6)
    check_against_reference(out.double().numpy(), ref, rtol, atol)


def random_psd(rng, t, scale):
    a = rng.normal(size=(t, t))
    c = a @ a.T / t + 0.05 * np.eye(t)
    return scale * c / np.mean(np.diag(c))


def test_log_overlap_whole_trajectory_is_sum_of_scipy_steps(rng):
    t = 12
    checked = 0
    for _ in range(60):
        rho = float(rng.uniform(0.1, 1.5))
        mean_a = np.cumsum(rng.normal(0, 0.4, (t, 2)), 0) + rng.normal(0, 3, 2)
        mean_b = mean_a + rng.normal(0, 1.0, (t, 2))
        cov_a = random_psd(rng, t, math.exp(rng.uniform(math.log(1e-3), math.log(1.0))))
        cov_b = random_psd(rng, t, math.exp(rng.uniform(math.log(1e-3), math.log(1.0))))
        out = sigp_torch.log_overlap(torch.tensor(mean_a), torch.tensor(cov_a), torch.tensor(mean_b),
                                     torch.tensor(cov_b), rho)
        assert out.shape == () and torch.isfinite(out)
        gap = np.linalg.norm(mean_a - mean_b, axis=-1)
        steps = ncx2_ref(gap, np.diag(cov_a) + np.diag(cov_b), rho)
        if (steps >= -20).all():
            ref = steps.sum()
            assert abs(out.item() - ref) <= max(1e-7 * abs(ref), 1e-10 * t), (out.item(), ref)
            checked += 1
        else:
            assert out.item() <= -20.0
    assert checked >= 20


# ------------------------------------------------------------------- table
# Measured (float64 and float32, dense grid over the whole table and random
# physical inputs): max over the regime exact >= -20 of
# |table - exact| - 5e-3 |exact| is 1.23e-3 (at b = rho / sd < 0.2 with values
# ~ -1e-3, where log(1 - P) is quadratic in b across the first table cell);
# the largest absolute error is 0.025 at values near -20 (0.13% relative).
TABLE_RTOL = 5e-3
TABLE_ATOL = 1.5e-3


def check_table_bound(table_vals, exact_vals):
    t = np.asarray(table_vals, dtype=np.float64)
    e = np.asarray(exact_vals, dtype=np.float64)
    assert np.isfinite(t).all() and (t <= 0).all()
    ok = e >= -20.0
    if not ok.any():
        return 0
    err = np.abs(t[ok] - e[ok])
    excess = err - (TABLE_RTOL * np.abs(e[ok]) + TABLE_ATOL)
    assert excess.max() <= 0.0, f"bound exceeded by {excess.max():.3g} (max abs err {err.max():.3g})"
    # below -20 the table stays deep (within its own bound of the boundary)
    assert (t[~ok] <= -20.0 + TABLE_RTOL * 20.0 + TABLE_ATOL).all()
    return ok.sum()


@pytest.mark.parametrize("dtype", [F64, F32])
def test_table_accuracy_physical_regime(rng, dtype):
    table = noncollision_table(dtype, CPU)
    n_ok = 0
    for _ in range(24):
        rho = float(rng.uniform(0.1, 1.5))
        gap, s = draw_steps(rng, 3000, rho)
        g = torch.tensor(gap, dtype=dtype)
        v = torch.tensor(s, dtype=dtype)
        exact = log_noncollision(g.double(), v.double(), rho, method="exact")
        fast = log_noncollision(g, v, rho, method="table", table=table)
        assert fast.dtype == dtype
        n_ok += check_table_bound(fast.numpy(), exact.numpy())
    assert n_ok > 30000


def test_table_accuracy_dense_normalised_grid(rng):
    # With var = 1 the gap and the radius are the table's own coordinates
    # a = gap / sd, b = rho / sd: sweep the whole table (b <= 36, a <= 46)
    # off the grid nodes, plus b beyond the table (exact fallback).
    table = noncollision_table(F64, CPU)
    gaps = torch.tensor(np.sort(rng.uniform(0.0, 46.0, 3000)))
    ones = torch.ones_like(gaps)
    bs = np.concatenate((rng.uniform(0.03, 0.3, 40), rng.uniform(0.3, 36.0, 100), rng.uniform(36.0, 60.0, 5)))
    n_ok = 0
    for b in bs:
        exact = log_noncollision(gaps, ones, float(b), method="exact")
        fast = log_noncollision(gaps, ones, float(b), method="table", table=table)
        n_ok += check_table_bound(fast.numpy(), exact.numpy())
    assert n_ok > 60000


def test_log_overlap_table_default_table_equals_explicit(rng):
    t = 8
    mean_a = torch.tensor(rng.normal(0, 1, (5, t, 2)))
    mean_b = torch.tensor(rng.normal(0, 1, (5, t, 2)))
    cov = torch.tensor(np.stack([random_psd(rng, t, 0.2) for _ in range(5)]))
    a = sigp_torch.log_overlap(mean_a, cov, mean_b, cov, 0.7, method="table")
    b = sigp_torch.log_overlap(mean_a, cov, mean_b, cov, 0.7, method="table",
                               table=noncollision_table(F64, CPU))
    e = sigp_torch.log_overlap(mean_a, cov, mean_b, cov, 0.7, method="exact")
    assert torch.equal(a, b)
    assert ((a - e).abs() <= t * (TABLE_RTOL * e.abs() / t + TABLE_ATOL)).all()


def test_refine_steps_is_linear_interpolation(rng):
    from sigp_torch.overlap import refine_steps
    t = 6
    mean = rng.normal(0, 1, (2, 3, t, 2))
    var = rng.uniform(0.01, 1.0, (2, 3, t))
    for sub in (1, 2, 4):
        fm, fv = refine_steps(torch.tensor(mean), torch.tensor(var), sub)
        grid = np.arange((t - 1) * sub + 1) / sub  # in units of steps
        assert fm.shape == (2, 3, grid.size, 2) and fv.shape == (2, 3, grid.size)
        for idx in np.ndindex(2, 3):
            for d in range(2):
                assert np.allclose(fm[idx][:, d].numpy(), np.interp(grid, np.arange(t), mean[idx][:, d]), atol=1e-14)
            assert np.allclose(fv[idx].numpy(), np.interp(grid, np.arange(t), var[idx]), atol=1e-14)


# ------------------------------------------------------------- paper-joint
def mvn_reference(mean_a, cov_a, mean_b, cov_b):
    """log(N(0; 0, S) - N(Delta; 0, S)), S = I_2 (x) (cov_a + cov_b), float64."""
    c = torch.as_tensor(cov_a + cov_b, dtype=F64)
    s = torch.kron(torch.eye(2, dtype=F64), c)
    delta = torch.as_tensor(mean_a - mean_b, dtype=F64).T.reshape(-1)  # (x_1..x_T, y_1..y_T)
    mvn = torch.distributions.MultivariateNormal(torch.zeros(s.shape[0], dtype=F64), covariance_matrix=s)
    lp0 = mvn.log_prob(torch.zeros_like(delta))
    lpd = mvn.log_prob(delta)
    return (lp0 + torch.log(-torch.expm1(lpd - lp0))).item(), (2 * (lp0 - lpd)).item()


def test_paper_joint_matches_multivariate_normal(rng):
    t = 6
    seen_small = seen_large = 0
    for _ in range(40):
        cov_a = random_psd(rng, t, math.exp(rng.uniform(math.log(0.05), math.log(2.0))))
        cov_b = random_psd(rng, t, math.exp(rng.uniform(math.log(0.05), math.log(2.0))))
        mean_b = rng.normal(0, 2, (t, 2))
        mean_a = mean_b + rng.normal(0, math.exp(rng.uniform(math.log(0.05), math.log(2.0))), (t, 2))
        ref, d2 = mvn_reference(mean_a, cov_a, mean_b, cov_b)
        out = sigp_torch.log_overlap(torch.tensor(mean_a), torch.tensor(cov_a), torch.tensor(mean_b),
                                     torch.tensor(cov_b), 0.6, mode="paper-joint")
        assert out.shape == ()
        assert abs(out.item() - ref) <= 1e-8 * max(1.0, abs(ref)), (out.item(), ref, d2)
        seen_small += d2 < 2.0
        seen_large += d2 > 20.0
    assert seen_small >= 2 and seen_large >= 5  # both the separating and the saturated regime


def test_paper_joint_identical_means_is_finite():
    t = 5
    cov = torch.eye(t, dtype=F64) * 0.3
    mean = torch.zeros(t, 2, dtype=F64)
    out = sigp_torch.log_overlap(mean, cov, mean, cov, 0.6, mode="paper-joint")
    assert torch.isfinite(out)
    # 1 - exp(-d2/2) = 0: floored far below the separated value
    sep = sigp_torch.log_overlap(mean + 5.0, cov, mean, cov, 0.6, mode="paper-joint")
    assert out < sep - 50


# ------------------------------------------------------------ small-radius
def test_small_radius_matches_closed_form(rng):
    t = 10
    for _ in range(30):
        rho = float(rng.uniform(0.05, 1.0))
        mean_a = rng.normal(0, 1.0, (t, 2))
        mean_b = rng.normal(0, 1.0, (t, 2))
        cov_a = random_psd(rng, t, 0.5)
        cov_b = random_psd(rng, t, 0.5)
        s = np.diag(cov_a) + np.diag(cov_b)
        gap2 = ((mean_a - mean_b) ** 2).sum(-1)
        dens = np.exp(-gap2 / (2 * s)) / (2 * math.pi * s)  # N(Delta; 0, s I_2)
        p = math.pi * rho ** 2 * dens
        if not (p < 1.0).all():
            continue
        ref = np.log1p(-p).sum()
        out = sigp_torch.log_overlap(torch.tensor(mean_a), torch.tensor(cov_a), torch.tensor(mean_b),
                                     torch.tensor(cov_b), rho, mode="small-radius")
        assert abs(out.item() - ref) <= 1e-12 * max(1.0, abs(ref))


def test_small_radius_approaches_exact_as_radius_shrinks(rng):
    gap = torch.tensor(rng.uniform(0, 3, 200))
    var = torch.tensor(rng.uniform(0.5, 2.0, 200))
    prev = None
    for rho in (0.3, 0.1, 0.03, 0.01):
        exact = log_noncollision(gap, var, rho, method="exact")
        small = sigp_torch.overlap.log_noncollision_small_radius(gap, var, rho)
        rel = ((small - exact).abs() / exact.abs()).max().item()
        # P = (b^2/2) e^{-a^2/2} (1 + O(b^2 (1 + a^2))): relative gap O(b^2 (1 + a^2))
        b2 = (rho ** 2 / var).max().item()
        assert rel <= b2 * (1 + 9.0), (rho, rel)
        if prev is not None:
            assert rel < prev / 5.0
        prev = rel
    assert prev < 1e-3


# ------------------------------------------------------------ broadcasting
@pytest.mark.parametrize("mode, method", [("pointwise", "exact"), ("pointwise", "table"),
                                          ("paper-joint", "exact"), ("small-radius", "exact")])
def test_log_overlap_broadcasts_over_leading_dims(rng, mode, method):
    t = 7
    mean_a = torch.tensor(rng.normal(0, 1, (3, 1, t, 2)))
    mean_b = torch.tensor(rng.normal(0, 1, (1, 4, t, 2)))
    cov_a = torch.tensor(np.stack([random_psd(rng, t, 0.3) for _ in range(3)]))[:, None]
    cov_b = torch.tensor(random_psd(rng, t, 0.2))  # no leading dims at all
    out = sigp_torch.log_overlap(mean_a, cov_a, mean_b, cov_b, 0.7, mode=mode, method=method)
    assert out.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            one = sigp_torch.log_overlap(mean_a[i, 0], cov_a[i, 0], mean_b[0, j], cov_b, 0.7,
                                         mode=mode, method=method)
            assert torch.allclose(out[i, j], one, rtol=1e-12, atol=1e-12)


def test_log_overlap_rejects_bad_mode_and_radius():
    m = torch.zeros(3, 2, dtype=F64)
    c = torch.eye(3, dtype=F64)
    with pytest.raises(ValueError, match="mode"):
        sigp_torch.log_overlap(m, c, m, c, 0.6, mode="nope")
    with pytest.raises(ValueError, match="method"):
        sigp_torch.log_overlap(m, c, m, c, 0.6, method="nope")
    with pytest.raises(ValueError, match="radius"):
        sigp_torch.log_overlap(m, c, m, c, -0.1)


# ---------------------------------------------------------- crossing scene
def crossing_scene():
    """SIGP.md section 4: robot along +x from (-3, 0), person along +y from
    (0, -3), both at 1 m/s, meeting at the origin at t = 3 s (step 6 of 12 at
    dt = 0.5). Robot bases: straight (collides), left / right (a 2 m bump
    sideways), slowing (0.5 m/s). Same covariances for all robot bases."""
    dt, t = 0.5, 12
    tt = np.arange(1, t + 1) * dt
    bump = 2.0 * np.sin(np.pi * tt / 6.0)
    x = -3.0 + tt
    robot = {
        "straight": np.stack((x, 0 * tt), -1),
        "left": np.stack((x, bump), -1),
        "right": np.stack((x, -bump), -1),
        "slowing": np.stack((-3.0 + 0.5 * tt, 0 * tt), -1),
    }
    person = np.stack((0 * tt, -3.0 + tt), -1)
    lo = np.minimum.outer(tt, tt)
    hi = np.maximum.outer(tt, tt)
    ibm = lo ** 2 * (3 * hi - lo) / 6.0
    cov_r = 0.005 * ibm + 0.005 * np.eye(t)
    cov_p = 0.005 * ibm + 0.005 * np.eye(t)
    return robot, person, cov_r, cov_p


def test_crossing_scene_pointwise_penalises_collision_paper_joint_does_not():
    robot, person, cov_r, cov_p = crossing_scene()
    rho = 0.7
    # ground truth of the geometry: straight meets the person, the others pass
    min_dist = {k: np.linalg.norm(v - person, axis=-1).min() for k, v in robot.items()}
    assert min_dist["straight"] == 0.0
    assert all(min_dist[k] > 1.2 for k in ("left", "right", "slowing"))

    def lam(mode):
        return {k: sigp_torch.log_overlap(torch.tensor(v), torch.tensor(cov_r), torch.tensor(person),
                                          torch.tensor(cov_p), rho, mode=mode).item()
                for k, v in robot.items()}

    pw = lam("pointwise")
    passing = [pw[k] for k in ("left", "right", "slowing")]
    assert pw["straight"] < -3.0  # P(contact) ~ 0.9 at t = 3 s alone
    assert all(-0.5 < v <= 0.0 for v in passing)
    assert pw["straight"] < min(passing) - 3.0

    # The paper's whole-trajectory formula, taken literally: d2 is large for
    # every basis (the trajectories are far apart at most steps), so
    # exp(-d2/2) = 0 and log Lambda = log w depends only on the covariances,
    # which are the same for all robot bases: the colliding basis is NOT
    # ranked lower. This is the formula's behaviour (SIGP.md section 4).
    for k, v in robot.items():
        _, d2 = mvn_reference(v, cov_r, person, cov_p)
        assert d2 > 100.0, (k, d2)
    pj = lam("paper-joint")
    assert pj["straight"] >= max(pj[k] for k in ("left", "right", "slowing")) - 1e-9
    assert max(pj.values()) - min(pj.values()) < 1e-9


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_certain_collision_costs_the_same_floor_in_every_dtype(dtype):
    # Two agents at the same point with no spread: P(collision) = 1 exactly.
    from sigp_torch.numerics import LOG_PROB_FLOOR

    for method in ("exact", "table"):
        table = noncollision_table(dtype, torch.device("cpu")) if method == "table" else None
        out = log_noncollision(torch.zeros(3, dtype=dtype), torch.zeros(3, dtype=dtype), 0.6, method, table)
        assert torch.equal(out, torch.full_like(out, LOG_PROB_FLOOR)), (method, out)
