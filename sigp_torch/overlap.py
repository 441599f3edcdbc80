"""Pairwise non-collision coefficients ``log Lambda`` between GP bases.

For two Gaussian trajectories ``a`` and ``b`` with means ``(..., T, 2)`` and
per-step marginal variances ``s_a, s_b`` (shared by x and y), the relative
position at step ``tau`` is ``Delta ~ N(mu_a - mu_b, s I_2)`` with
``s = s_a + s_b``. Three modes (``../shared/design/SIGP.md`` section 4):

``"pointwise"`` (default)
    ``sum_tau log(1 - P(|Delta_tau| <= rho))``; ``P`` is a non-central
    chi-square (2 dof) CDF, i.e. one minus Marcum's ``Q_1``. Method
    ``"exact"`` integrates the Rice density by composite Gauss-Legendre
    quadrature (the reference, float64-accurate to ~1e-10); method
    ``"table"`` interpolates a precomputed table of ``log(1 - P)`` (fast
    path: per step within ``5e-3 |exact| + 1.5e-3`` where the exact value is
    above -20, largest absolute error 0.025 near -20; ``tests/test_overlap.py``).
    Far pairs contribute exactly 0 and are skipped.
``"paper-joint"``
    the paper's whole-trajectory formula, ``log(w (1 - exp(-d2 / 2)))`` with
    ``d2`` the Mahalanobis distance of the whole ``2T``-vector of
    differences and ``w = N(0; 0, S_a + S_b)``. It does not separate
    colliding from passing bases (SIGP.md section 4); kept for comparison.
``"small-radius"``
    the ``rho -> 0`` closed form ``P ~ pi rho^2 N(Delta; 0, s I)``.

All results are finite: a near-certain collision contributes
``LOG_PROB_FLOOR`` per step instead of ``-inf``.
"""
import math
from typing import Dict, Optional, Tuple

import torch

from .numerics import LOG_PROB_FLOOR, cholesky_jitter, eps, safe_norm, tiny

#: Half-width, in standard deviations, of the Rice density window integrated;
#: pairs farther apart than this (relative to their spread) are skipped.
REACH_SIGMAS: float = 10.0
# (TorchScript cannot read float globals: the scripted code calls these.)


def _reach() -> float:
    return 10.0


def _floor() -> float:
    return -100.0


def _quad_panels() -> int:
    return 2


def _gauss_legendre(n: int, dtype: torch.dtype, device: torch.device) -> Tuple[torch.Tensor, torch.Tensor]:
    """Gauss-Legendre nodes and weights on ``[0, 1]`` by Golub-Welsch, in float64.

    (Computed rather than written as float literals: TorchScript rounds
    ``torch.tensor(list_of_floats)`` through float32.)
    """
    k = torch.arange(1, n, dtype=torch.float64, device=device)
    beta = k / torch.sqrt(4.0 * k * k - 1.0)
    jac = torch.diag_embed(beta, offset=1) + torch.diag_embed(beta, offset=-1)
    x, v = torch.linalg.eigh(jac)
    w = 2.0 * v[0] ** 2
    return (0.5 * (x + 1.0)).to(dtype), (0.5 * w).to(dtype)


def _table_step() -> float:
    return 0.1


def _table_b_max() -> float:
    return 36.0


def _reach_for(method: str) -> float:
    """Skip distance (standard deviations): 10 for the exact quadrature, 6 for
    the table (whose own error, ~1e-3, dwarfs the skipped ``P < 1e-8``)."""
    if method == "table":
        return 6.0
    return 10.0

# Table of log(1 - P) on a grid of a = gap / sd, b = radius / sd.
_TABLE_CACHE: Dict[str, torch.Tensor] = {}


def _rice_integral(a: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor,
                   nodes: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``int_lo^hi r exp(-(r^2 + a^2) / 2) I0(r a) dr`` by composite Gauss-Legendre."""
    total = torch.zeros_like(a)
    width = (hi - lo) / _quad_panels()
    for p in range(_quad_panels()):
        left = lo + width * p
        r = left.unsqueeze(-1) + width.unsqueeze(-1) * nodes  # shape: (..., N)
        aa = a.unsqueeze(-1)
        f = r * torch.exp(-0.5 * (r - aa) ** 2) * torch.special.i0e(r * aa)
        total = total + width * (f * weights).sum(-1)
    return total


def log_noncollision_normalised(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``log P(|Z| > b)`` for ``Z ~ N((a, 0), I_2)``, elementwise, exact quadrature.

    ``a >= 0`` is the mean gap and ``b > 0`` the radius, both in units of the
    standard deviation. Accurate to ~1e-10 (float64) wherever the result is
    above -20; below, finite, decreasing and floored at ``LOG_PROB_FLOOR``.
    """
    nodes, weights = _gauss_legendre(16, a.dtype, a.device)
    lo = (a - _reach()).clamp_min(0.0)
    hi = a + _reach()
    inside_hi = torch.minimum(b, hi)
    cut = torch.maximum(b, lo)
    # P: mass inside the disc; Q: mass outside (integrated directly, so that a
    # near-certain collision keeps its relative accuracy in float32 too).
    p_in = _rice_integral(a, lo, torch.maximum(inside_hi, lo), nodes, weights)
    overshoot = (b - a).clamp_min(1.0)
    q_hi = torch.maximum(hi, cut + _reach() / overshoot)
    q_out = _rice_integral(a, cut, q_hi, nodes, weights)
    # (an underflowed Q gives the floor in every dtype, not log(tiny))
    from_q = torch.where(q_out > tiny(a.dtype), torch.log(q_out.clamp_min(tiny(a.dtype))),
                         torch.full_like(q_out, _floor()))
    from_p = torch.log1p(-p_in.clamp(0.0, 0.5))
    out = torch.where(q_out < 0.5, from_q, from_p)
    return out.clamp_min(_floor())


def _build_table(dtype: torch.dtype) -> torch.Tensor:
    a = torch.arange(0.0, _table_b_max() + _reach() + 0.5 * _table_step(), _table_step(), dtype=torch.float64)
    b = torch.arange(0.0, _table_b_max() + 0.5 * _table_step(), _table_step(), dtype=torch.float64)
    aa, bb = torch.meshgrid(a, b, indexing="ij")
    with torch.no_grad():
        logq = log_noncollision_normalised(aa.reshape(-1), bb.reshape(-1)).reshape(aa.shape)
        # Exact floor-free parabola removed, so the table is smooth to interpolate:
        # log Q ~ -(b - a)^2 / 2 for b >> a.
        smooth = logq + 0.5 * (bb - aa).clamp_min(0.0) ** 2
        # Where the floor was hit the quadrature is no longer accurate: continue
        # the last accurate value along b instead.
        floored = logq <= LOG_PROB_FLOOR + 1.0
        for j in range(1, smooth.shape[1]):
            smooth[:, j] = torch.where(floored[:, j], smooth[:, j - 1], smooth[:, j])
    return smooth.to(dtype)


def noncollision_table(dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """The cached interpolation table for ``dtype`` (built on first use, ~1 s).

    Shape ``(na - 1, nb - 1, 4)``: per grid cell the bilinear coefficients
    ``(v00, v10 - v00, v01 - v00, v11 - v10 - v01 + v00)`` of the smoothed
    ``log(1 - P) + max(b - a, 0)^2 / 2`` on the grid ``a = i h, b = j h``.
    """
    key = str(dtype) + str(device)
    if key not in _TABLE_CACHE:
        if "packed-float64" not in _TABLE_CACHE:
            g = _build_table(torch.float64)
            v00, v10, v01, v11 = g[:-1, :-1], g[1:, :-1], g[:-1, 1:], g[1:, 1:]
            packed = torch.stack((v00, v10 - v00, v01 - v00, v11 - v10 - v01 + v00), -1)
            _TABLE_CACHE["packed-float64"] = packed.contiguous()
        _TABLE_CACHE[key] = _TABLE_CACHE["packed-float64"].to(dtype=dtype, device=device)
    return _TABLE_CACHE[key]


def log_noncollision_table(a: torch.Tensor, b: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """Fast ``log P(|Z| > b)``: bilinear interpolation in ``table``.

    Valid for ``b <= 36`` (standard deviation above ``radius / 36``) and
    ``a <= 42``; beyond, ``_per_step`` uses ``log_noncollision_asymptotic``.
    """
    ca = table.shape[0]
    cb = table.shape[1]
    inv_h = 1.0 / _table_step()
    ua = (a * inv_h).clamp(0.0, float(ca))
    ub = (b * inv_h).clamp(0.0, float(cb))
    # the cell's corner, in floating point (exact: the table has < 2^24 cells; integer arithmetic is slower)
    i0 = ua.floor().clamp_max(float(ca - 1))
    j0 = ub.floor().clamp_max(float(cb - 1))
    fa = ua - i0
    fb = ub - j0
    cell = (i0 * float(cb) + j0).long().reshape(-1)
    coef = table.reshape(-1, 4).index_select(0, cell).t().reshape([4] + list(a.shape))  # shape: (4, ...)
    smooth = coef[0] + fa * (coef[1] + fb * coef[3]) + fb * coef[2]
    over = (b - a).clamp_min(0.0)
    return (smooth - 0.5 * over * over).clamp(_floor(), 0.0)


def log_noncollision_asymptotic(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``log P(|Z| > b)`` for large ``a`` (tight spread): the radial distance is
    then nearly ``N(a + 1 / (2 a), 1)``, so ``log Phi(a + 1 / (2 a) - b)``.
    Used by the table method beyond its edge (``b > 36``), where it is within
    0.03 absolute / 0.3% relative of the quadrature (``tests/test_overlap.py``)."""
    x = a + 0.5 / a.clamp_min(1.0) - b
    return torch.special.log_ndtr(x).clamp(_floor(), 0.0)


def _per_step(a: torch.Tensor, b: torch.Tensor, method: str, table: Optional[torch.Tensor]) -> torch.Tensor:
    """``log P(|Z| > b)`` for normalised ``a, b`` by ``method``; far entries 0."""
    if method == "exact":
        vals = log_noncollision_normalised(a, b)
    elif method == "table":
        if table is None:
            raise ValueError("method='table' needs the interpolation table")
        # the asymptotic form only where the table ends (b > 36, rare): gathered, not evaluated everywhere
        flat = log_noncollision_table(a, b, table).reshape(-1)
        edge = torch.nonzero((b > _table_b_max()).reshape(-1)).squeeze(-1)
        a_e = a.reshape(-1).index_select(0, edge)
        b_e = b.reshape(-1).index_select(0, edge)
        vals = flat.index_copy(0, edge, log_noncollision_asymptotic(a_e, b_e)).reshape(a.shape)
    else:
        raise ValueError("unknown pointwise method '" + method + "' (valid: 'exact', 'table')")
    # 0 beyond reach: an exact 0/1 factor (sign of a difference of floats; a bool mask and where are slower)
    return vals * torch.sign(_reach_for(method) - (a - b)).clamp_min(0.0) + 0.0


def log_noncollision(gap: torch.Tensor, var: torch.Tensor, radius: float,
                     method: str = "exact", table: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Per-step ``log(1 - P(|Delta| <= radius))`` for ``Delta ~ N(gap, var I_2)``.

    ``gap`` (...) is ``|mu_a - mu_b|`` in metres, ``var`` (...) the summed
    per-coordinate variance (m^2). Steps beyond ``REACH_SIGMAS`` standard
    deviations of contact are exactly 0 and not evaluated.
    """
    sd = torch.sqrt(var.clamp_min(eps(var.dtype)))
    a = gap / sd
    b = radius / sd
    near = (a - b) < _reach_for(method)  # shape: (...)
    out = torch.zeros_like(a)
    return out.masked_scatter(near, _per_step(a[near], b[near], method, table))


def sum_log_noncollision(gap: torch.Tensor, var: torch.Tensor, radius: float,
                         method: str = "exact", table: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``sum_tau log(1 - P_tau)`` over the last dim of ``gap, var (..., T)``: ``(...)``.

    Sparse: only trajectory pairs that come within ``REACH_SIGMAS`` standard
    deviations of contact at some step are evaluated; the rest are exactly 0.
    """
    t = gap.shape[-1]
    sd = torch.sqrt(var.clamp_min(eps(var.dtype)))
    inv = 1.0 / sd
    a = (gap * inv).reshape(-1, t)  # shape: (P, T)
    b = (inv * radius).reshape(-1, t)
    near = ((a - b) < _reach_for(method)).any(-1)  # shape: (P,)
    idx = torch.nonzero(near).squeeze(-1)
    vals = _per_step(a.index_select(0, idx), b.index_select(0, idx), method, table).sum(-1)
    out = torch.zeros(a.shape[0], dtype=a.dtype, device=a.device)
    out = out.index_copy(0, idx, vals)
    return out.reshape(gap.shape[:-1])


def log_noncollision_small_radius(gap: torch.Tensor, var: torch.Tensor, radius: float,
                                  extra: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``rho -> 0`` closed form: ``log(1 - min(pi rho^2 N(Delta; 0, var I), 1))``;
    ``rho = radius + extra`` (``extra`` broadcast against ``gap``; None: 0)."""
    v = var.clamp_min(eps(var.dtype))
    rho = torch.full_like(v, radius)
    if extra is not None:
        rho = rho + extra
    # rho = 0: P = 0 with a zero (not NaN) gradient
    log_p = 2.0 * torch.log(rho.clamp_min(tiny(v.dtype))) - torch.log(2.0 * v) - 0.5 * gap * gap / v
    p = torch.exp(log_p.clamp_max(0.0))
    return torch.log1p(-p.clamp_max(1.0)).clamp_min(_floor())


def refine_steps(mean: torch.Tensor, var: torch.Tensor, substeps: int) -> Tuple[torch.Tensor, torch.Tensor]:
    """Insert ``substeps - 1`` linearly interpolated points between consecutive
    steps: ``mean (..., T, 2)``, ``var (..., T)`` -> ``(..., T', 2)``, ``(..., T')``
    with ``T' = (T - 1) substeps + 1``. The collision check then looks at
    ``substeps`` times per step (the paper's "there exists a time at which
    the trajectories meet", at a finer resolution)."""
    if substeps <= 1:
        return mean, var
    t = mean.shape[-2]
    frac = torch.arange(substeps, dtype=mean.dtype, device=mean.device) / substeps  # shape: (s,)
    m0 = mean[..., :-1, :].unsqueeze(-2)  # shape: (..., T-1, 1, 2)
    m1 = mean[..., 1:, :].unsqueeze(-2)
    mid = m0 + (m1 - m0) * frac.unsqueeze(-1)  # shape: (..., T-1, s, 2)
    v0 = var[..., :-1].unsqueeze(-1)
    v1 = var[..., 1:].unsqueeze(-1)
    vmid = v0 + (v1 - v0) * frac  # shape: (..., T-1, s)
    lead_m = list(mean.shape[:-2])
    lead_v = list(var.shape[:-1])
    fine_m = torch.cat((mid.reshape(lead_m + [(t - 1) * substeps, 2]), mean[..., -1:, :]), -2)
    fine_v = torch.cat((vmid.reshape(lead_v + [(t - 1) * substeps]), var[..., -1:]), -1)
    return fine_m, fine_v


def log_overlap_marginals(mean_a: torch.Tensor, var_a: torch.Tensor,
                          mean_b: torch.Tensor, var_b: torch.Tensor,
                          radius: float, mode: str = "pointwise", method: str = "exact",
                          table: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``log Lambda`` from means ``(..., T, 2)`` and marginal variances ``(..., T)``.

    Broadcasts the leading dims; returns ``(...)``. Modes ``"pointwise"`` and
    ``"small-radius"`` only (``"paper-joint"`` needs full covariances).
    """
    gap = safe_norm(mean_a - mean_b)  # shape: (..., T); finite gradient where the means coincide
    var = var_a + var_b  # shape: (..., T)
    gap, var = torch.broadcast_tensors(gap, var)
    if mode == "pointwise":
        return sum_log_noncollision(gap, var, radius, method, table)
    if mode == "small-radius":
        return log_noncollision_small_radius(gap, var, radius).sum(-1)
    raise ValueError("mode '" + mode + "' needs full covariances; use log_overlap")


def _broadcast_chol(chol: torch.Tensor, diff: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    t = chol.shape[-1]
    batch = torch.broadcast_tensors(chol[..., 0, 0], diff[..., 0, 0])[0].shape
    return chol.expand(list(batch) + [t, t]), diff.expand(list(batch) + [t, 2])


def log_overlap_paper_joint(mean_a: torch.Tensor, cov_a: torch.Tensor,
                            mean_b: torch.Tensor, cov_b: torch.Tensor, traceable: bool = False) -> torch.Tensor:
    """The paper's whole-trajectory coefficient ``log(w (1 - exp(-d2 / 2)))``.

    Means ``(..., T, 2)``, covariances ``(..., T, T)`` shared by x and y, so the
    ``2T``-dim covariance is ``I_2 (x) (cov_a + cov_b)``. Returns ``(...)``.
    """
    diff = mean_a - mean_b  # shape: (..., T, 2)
    cov = cov_a + cov_b  # shape: (..., T, T)
    t = cov.shape[-1]
    chol = cholesky_jitter(cov, traceable)
    chol, diff = _broadcast_chol(chol, diff)
    z = torch.linalg.solve_triangular(chol, diff, upper=False)  # shape: (..., T, 2)
    d2 = (z * z).sum((-1, -2))
    logdet = 2.0 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)  # of the T x T block
    log_w = -t * math.log(2.0 * math.pi) - logdet  # D = 2T, |S| = |cov|^2
    log_sep = torch.log((-torch.expm1(-0.5 * d2)).clamp_min(tiny(d2.dtype))).clamp_min(_floor())
    return log_w + log_sep


def log_overlap(mean_a: torch.Tensor, cov_a: torch.Tensor, mean_b: torch.Tensor, cov_b: torch.Tensor,
                radius: float = 0.6, mode: str = "pointwise", method: str = "exact",
                table: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Log non-collision coefficient ``log Lambda`` of two GP trajectory bases.

    Args:
        mean_a, mean_b: means ``(..., T, 2)`` (broadcasting).
        cov_a, cov_b: covariances ``(..., T, T)`` shared by x and y.
        radius: contact distance ``rho`` (sum of the two body radii), metres, >= 0.
        mode: ``"pointwise"`` | ``"paper-joint"`` | ``"small-radius"``.
        method: for ``"pointwise"``: ``"exact"`` (quadrature) or ``"table"``.
        table: the table for ``method="table"`` (default: the cached one).

    Returns:
        ``(...)``: ``log Lambda``, finite.
    """
    if radius < 0.0:
        raise ValueError("radius must be >= 0, got " + str(radius))
    if mode == "paper-joint":
        return log_overlap_paper_joint(mean_a, cov_a, mean_b, cov_b)
    if mode != "pointwise" and mode != "small-radius":
        raise ValueError("unknown overlap mode '" + mode + "' (valid: 'pointwise', 'paper-joint', 'small-radius')")
    var_a = torch.diagonal(cov_a, dim1=-2, dim2=-1)
    var_b = torch.diagonal(cov_b, dim1=-2, dim2=-1)
    if method == "table" and table is None:
        if torch.jit.is_scripting():
            raise ValueError("method='table' needs table=noncollision_table(dtype, device) when scripted")
        else:
            table = noncollision_table(mean_a.dtype, mean_a.device)
    return log_overlap_marginals(mean_a, var_a, mean_b, var_b, radius, mode, method, table)
