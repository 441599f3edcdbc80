"""The sparse pointwise overlap: ``log Lambda`` of every robot and pedestrian
basis of a plan, evaluated only at the steps within reach.

The values are the dense formula's (``overlap.log_overlap_marginals``, the
pointwise mode); the steps out of reach, where ``log(1 - P)`` rounds to 0, are
culled coarse to fine on bounding boxes before any per-step work.
"""
from typing import Optional, Tuple

import torch

from .numerics import eps, tiny
from .overlap import _per_step, _reach_for


def _sq2(d: torch.Tensor) -> torch.Tensor:
    """``x^2 + y^2`` of ``d (..., 2)``: ``(...)`` (the sum written out: a reduction over 2 is slow)."""
    x = d[..., 0]
    y = d[..., 1]
    return x * x + y * y


def _box_gap2(lo_a: torch.Tensor, hi_a: torch.Tensor, lo_b: torch.Tensor, hi_b: torch.Tensor) -> torch.Tensor:
    """Squared distance between boxes ``[lo_a, hi_a]`` and ``[lo_b, hi_b]`` (broadcast ``(..., 2)``; a point
    is a box with ``lo = hi``): ``(...)``."""
    return _sq2((lo_a - hi_b).clamp_min(0.0) + (lo_b - hi_a).clamp_min(0.0))


def _limit2(rho: float, reach: float, var_bound: torch.Tensor, extra: Optional[torch.Tensor]) -> torch.Tensor:
    """The square of the largest gap within reach, ``rho + reach sd``, widened by 1e-4
    relative and 1 mm: a culling test against it keeps every step the exact test
    ``(gap - rho) / sd < reach`` keeps, rounding included. ``extra``: a per-pedestrian
    addition to ``rho`` (broadcast against ``var_bound``), or None."""
    lim = rho + reach * torch.sqrt(var_bound)
    if extra is not None:
        lim = lim + extra
    lim = lim * 1.0001 + 1e-3
    return lim * lim


def sparse_pointwise(r_mean: torch.Tensor, r_var: torch.Tensor, p_mean: torch.Tensor, p_var: torch.Tensor,
                     valid: torch.Tensor, s_r: int, s_p: int, rho: float, method: str,
                     table: Optional[torch.Tensor], steps: int, window: int,
                     rho_extra: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, torch.Tensor]:
    """Pointwise ``log Lambda`` of every robot and pedestrian basis, sparse.

    Args:
        r_mean ``(B, L, T', 2)``, r_var ``(B, L, T')``: robot bases (refined
            steps), ``L = Li * s_r`` intention-major; p_mean ``(B, n, K, T', 2)``,
            p_var ``(B, n, K, T')``, ``K = I * s_p``; valid ``(B, n)``.
        steps: the first ``steps`` steps are summed; window: the first
            ``window`` are also returned per step.
        rho_extra: ``(B, n)`` added to ``rho`` per pedestrian (people of
            different sizes: contact within ``rho + rho_extra[b, i]``, which
            must be >= 0), or None (``rho`` for everybody).

    Returns:
        ``sum_tau log(1 - P_tau)`` ``(B, L, n, K)`` and the per-step values of
        the window ``(B, L, n, K, H)``, ``H = min(window, steps, T')``: the
        values of the dense formula (``log_overlap_marginals``; 0 for
        pedestrians not ``valid``; the sums in step order).

    Only the steps within reach (``(gap - rho) / sd < reach``) are evaluated,
    found coarse to fine on detached values, each test keeping a superset of
    the steps the next keeps (``_limit2``): per step, the box around every
    robot mean against the box around one pedestrian's intentions' means
    ``(B, n, T')``; then each robot intention's mean against that box; then
    each pedestrian intention's mean, with the largest variances of both. The
    survivors are expanded over the flexibility scales (which share a mean, so
    gaps are computed once per pair of intentions) and evaluated.
    """
    bsz = r_mean.shape[0]
    l_all = r_mean.shape[1]
    n = p_mean.shape[1]
    k_all = p_mean.shape[2]
    li = l_all // s_r
    ii = k_all // s_p
    t = min(steps, r_mean.shape[-2])
    h = min(window, t)
    reach = _reach_for(method)
    dev = r_mean.device
    # step-major layouts (the rows the levels below gather)
    rm = r_mean[:, :, :t].reshape(bsz, li, s_r, t, 2)[:, :, 0].transpose(1, 2).contiguous()  # shape: (B, T', Li, 2)
    pm = p_mean[:, :, :, :t].reshape(bsz, n, ii, s_p, t, 2)[:, :, :, 0].transpose(2, 3).contiguous()
    # pm shape: (B, n, T', I, 2)
    rv = r_var[:, :, :t].reshape(bsz, li, s_r, t).permute(0, 3, 1, 2).contiguous()  # shape: (B, T', Li, Sr)
    pv = p_var[:, :, :, :t].reshape(bsz, n, ii, s_p, t).permute(0, 1, 4, 2, 3).contiguous()  # (B, n, T', I, S)
    # culling on detached values (a bool mask has no gradient anyway)
    rm_d = rm.detach()
    pm_d = pm.detach()
    p_lo = pm_d.amin(3)  # shape: (B, n, T', 2)
    p_hi = pm_d.amax(3)
    rv_max = rv.detach().amax(3)  # shape: (B, T', Li)
    pv_max = pv.detach().amax(4)  # shape: (B, n, T', I)
    pv_box = pv_max.amax(3)  # shape: (B, n, T')
    # 1. per step, all robot means' box against each pedestrian's box
    box0 = _box_gap2(p_lo, p_hi, rm_d.amin(2).unsqueeze(1), rm_d.amax(2).unsqueeze(1))  # shape: (B, n, T')
    ex0: Optional[torch.Tensor] = None
    if rho_extra is not None:
        ex0 = rho_extra.detach().unsqueeze(-1)  # shape: (B, n, 1)
    near0 = (box0 < _limit2(rho, reach, rv_max.amax(2).unsqueeze(1) + pv_box, ex0)) & valid.unsqueeze(-1)
    c0 = torch.nonzero(near0)  # shape: (Q0, 3): b, i, tau
    b0 = c0[:, 0]
    t0 = c0[:, 2]
    bt0 = b0 * t + t0  # shape: (Q0,) row of (B, T')
    bn0 = b0 * n + c0[:, 1]  # shape: (Q0,) row of (B, n)
    bnt0 = bn0 * t + t0  # shape: (Q0,) row of (B, n, T')
    out0 = b0 * (l_all * n * k_all) + c0[:, 1] * k_all  # shape: (Q0,) offset of (b, :, i, :) in (B, L, n, K)
    # 2. each robot intention's mean against the pedestrian's box
    r_pts = rm_d.reshape(bsz * t, li, 2).index_select(0, bt0)  # shape: (Q0, Li, 2)
    gap1 = _box_gap2(p_lo.reshape(-1, 2).index_select(0, bnt0).unsqueeze(1),
                     p_hi.reshape(-1, 2).index_select(0, bnt0).unsqueeze(1), r_pts, r_pts)  # shape: (Q0, Li)
    ex1: Optional[torch.Tensor] = None
    if rho_extra is not None:
        ex1 = rho_extra.reshape(-1).index_select(0, bn0)  # shape: (Q0,)
    lim1 = _limit2(rho, reach, rv_max.reshape(bsz * t, li).index_select(0, bt0)
                   + pv_box.reshape(-1).index_select(0, bnt0).unsqueeze(1),
                   None if ex1 is None else ex1.detach().unsqueeze(1))
    c1 = torch.nonzero(gap1 < lim1)  # shape: (Q1, 2): q0, l
    j1 = c1[:, 0]
    r_row = bt0.index_select(0, j1) * li + c1[:, 1]  # shape: (Q1,) row of (B, T', Li)
    p_row = bnt0.index_select(0, j1)  # shape: (Q1,) row of (B, n, T')
    t1 = t0.index_select(0, j1)
    out1 = out0.index_select(0, j1) + c1[:, 1] * (s_r * n * k_all)
    # 3. each pedestrian intention: the gap of the means, once per pair of intentions
    d = rm.reshape(bsz * t * li, 2).index_select(0, r_row).unsqueeze(1) \
        - pm.reshape(bsz * n * t, ii, 2).index_select(0, p_row)  # shape: (Q1, I, 2)
    g = torch.sqrt(_sq2(d).clamp_min(tiny(d.dtype)))  # shape: (Q1, I), as safe_norm
    ex2: Optional[torch.Tensor] = None
    if ex1 is not None:
        ex2 = ex1.index_select(0, j1)  # shape: (Q1,)
    lim2 = _limit2(rho, reach, rv_max.reshape(-1).index_select(0, r_row).unsqueeze(1)
                   + pv_max.reshape(bsz * n * t, ii).index_select(0, p_row),
                   None if ex2 is None else ex2.detach().unsqueeze(1))
    c2 = torch.nonzero(g.detach() * g.detach() < lim2)  # shape: (Q2, 2): q1, k
    j2 = c2[:, 0]
    i2 = c2[:, 1]
    # 4. both flexibility scales, evaluated (0 where beyond reach)
    var = rv.reshape(bsz * t * li, s_r).index_select(0, r_row.index_select(0, j2)).unsqueeze(-1) \
        + pv.reshape(bsz * n * t * ii, s_p).index_select(0, p_row.index_select(0, j2) * ii + i2).unsqueeze(-2)
    inv = 1.0 / torch.sqrt(var.clamp_min(eps(var.dtype)))  # shape: (Q2, Sr, S)
    a = g.reshape(-1).index_select(0, j2 * ii + i2).unsqueeze(-1).unsqueeze(-1) * inv
    if ex2 is None:
        b = inv * rho
    else:
        b = inv * (ex2.index_select(0, j2) + rho).unsqueeze(-1).unsqueeze(-1)
    if method == "exact":
        # the quadrature is costly: only the steps within reach (the table is cheaper than this selection)
        a_f = a.reshape(-1)
        b_f = b.reshape(-1)
        step = torch.nonzero((a_f - b_f) < reach).squeeze(-1)
        vals = torch.zeros_like(a_f).index_copy(0, step, _per_step(a_f.index_select(0, step),
                                                                   b_f.index_select(0, step), method, table))
    else:
        vals = _per_step(a, b, method, table).reshape(-1)  # shape: (Q2 Sr S,), 0 beyond reach
    # accumulated into (B, L, n, K) (l = l_i s_r + s_r', k = k_i s_p + s_p'), in step order
    off = (torch.arange(s_r, device=dev) * (n * k_all)).unsqueeze(-1) + torch.arange(s_p, device=dev)
    base = out1.index_select(0, j2) + i2 * s_p  # shape: (Q2,) flat (b, l_i s_r, i, k_i s_p)
    size = bsz * l_all * n * k_all
    lam = torch.zeros([size], dtype=vals.dtype, device=dev).index_add(
        0, (base.unsqueeze(-1).unsqueeze(-1) + off).reshape(-1), vals)
    lam = lam.reshape(bsz, l_all, n, k_all)
    if h == 0:
        return lam, torch.zeros([bsz, l_all, n, k_all, 0], dtype=vals.dtype, device=dev)
    # the window's steps; the later ones go to spare slots past its end
    tau = t1.index_select(0, j2)
    w_base = torch.where(tau < h, base * h + tau, torch.full_like(base, size * h))
    spare = (s_r - 1) * n * k_all * h + s_p * h  # the largest offset + 1
    win = torch.zeros([size * h + spare], dtype=vals.dtype, device=dev).index_add(
        0, (w_base.unsqueeze(-1).unsqueeze(-1) + off * h).reshape(-1), vals)
    return lam, win[:size * h].reshape(bsz, l_all, n, k_all, h)
