"""Batched GP conditioning of a trajectory on masked observations.

One function, ``gp_condition``: condition the two coordinate GPs (shared
kernel) on ``C`` points (measured positions and pseudo-observations such as
goals or via-points, each with its own noise and a bool mask), predict ``T``
future times, and return the log-likelihood of the points flagged as
*weighted* given the points before them (the basis weight of SIGP.md
section 3). Masked points are decoupled exactly (identity rows), never imputed.

``gp_condition_shared`` is the same posterior for ``R`` trajectories that
share their conditioning times, noises and masks (the intentions of one
agent differ only in where their goal or via-point lies): one kernel matrix,
one Cholesky factor and one covariance for all ``R``, the ``R`` right-hand
sides solved together. Its results equal ``gp_condition_hyper`` on each
trajectory (the same factor and products; measured bit-identical on CPU).
"""
import math
from typing import Optional, Tuple

import torch

from .kernels import TimeKernel, time_kernel
from .numerics import cholesky_jitter


def gp_condition(kernel: TimeKernel, t_cond: torch.Tensor, y_cond: torch.Tensor,
                 noise_var: torch.Tensor, mask: torch.Tensor, weighted: torch.Tensor,
                 t_pred: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Posterior of a 2-D trajectory GP (see ``gp_condition_hyper``).

    ``kernel`` is the ``TimeKernel`` shared by x and y.
    """
    return gp_condition_hyper(kernel.hyper(), t_cond, y_cond, noise_var, mask, weighted, t_pred)


def gp_condition_hyper(hyper: torch.Tensor, t_cond: torch.Tensor, y_cond: torch.Tensor,
                       noise_var: torch.Tensor, mask: torch.Tensor, weighted: torch.Tensor,
                       t_pred: torch.Tensor, traceable: bool = False
                       ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Posterior of a 2-D trajectory GP (TorchScript-compatible).

    Args:
        hyper: ``(4,)`` kernel hyperparameters (``TimeKernel.hyper()``).
        t_cond: ``(..., C)`` times of the conditioning points (s, >= 0).
        y_cond: ``(..., C, 2)`` their positions (prior mean is zero: centre first).
        noise_var: ``(..., C)`` per-point noise variance (m^2), > 0.
        mask: ``(..., C)`` bool, True where the point exists.
        weighted: ``(..., C)`` bool, True where the point counts in the
            log-likelihood. The result is ``log p(y_w | y_before)``: points are
            taken in order, so put what is conditioned on first.
        t_pred: ``(..., T)`` prediction times.
        traceable: Cholesky without Python branches (``numerics.cholesky_jitter``).

    Returns:
        mean ``(..., T, 2)``, covariance ``(..., T, T)`` (per coordinate),
        log-likelihood ``(...)`` (nats, both coordinates).
    """
    dtype = y_cond.dtype
    maskf = mask.to(dtype)  # shape: (..., C)
    k_cc = time_kernel(t_cond, t_cond, hyper)  # shape: (..., C, C)
    both = maskf.unsqueeze(-1) * maskf.unsqueeze(-2)
    k_cc = k_cc * both + torch.diag_embed(noise_var * maskf + (1.0 - maskf))
    chol = cholesky_jitter(k_cc, traceable)  # shape: (..., C, C)
    y = y_cond * maskf.unsqueeze(-1)
    alpha = torch.linalg.solve_triangular(chol, y, upper=False)  # shape: (..., C, 2)
    k_pc = time_kernel(t_pred, t_cond, hyper) * maskf.unsqueeze(-2)  # shape: (..., T, C)
    v = torch.linalg.solve_triangular(chol, k_pc.transpose(-1, -2), upper=False)  # shape: (..., C, T)
    mean = v.transpose(-1, -2) @ alpha  # shape: (..., T, 2)
    cov = time_kernel(t_pred, t_pred, hyper) - v.transpose(-1, -2) @ v  # shape: (..., T, T)
    cov = 0.5 * (cov + cov.transpose(-1, -2))
    diag = torch.diagonal(chol, dim1=-2, dim2=-1)  # shape: (..., C)
    per_point = -0.5 * (alpha * alpha).sum(-1) - 2.0 * torch.log(diag) - math.log(2.0 * math.pi)
    use = (mask & weighted).to(dtype)
    loglik = (per_point * use).sum(-1)
    return mean, cov, loglik


def gp_condition_shared(hyper: torch.Tensor, t_cond: torch.Tensor, y_cond: torch.Tensor, noise_var: torch.Tensor,
                        mask: Optional[torch.Tensor], weighted: Optional[torch.Tensor], t_pred: torch.Tensor,
                        traceable: bool = False, with_cov: bool = True, k_all: Optional[torch.Tensor] = None,
                        factor: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = None
                        ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Posterior of ``R`` 2-D trajectories sharing times, noises and masks.

    Args:
        hyper: ``(4,)`` kernel hyperparameters (``TimeKernel.hyper()``).
        t_cond: ``(..., C)`` times of the conditioning points (leading dims
            broadcast: ``(C,)`` for times shared by every agent).
        y_cond: ``(..., R, C, 2)`` the ``R`` trajectories' points (centred).
        noise_var: ``(..., C)`` per-point noise variance (m^2), > 0.
        mask: ``(..., C)`` bool, True where the point exists; None: all exist.
        weighted: ``(..., C)`` bool, the points counted in the log-likelihood
            (as ``gp_condition_hyper``); None: none (log-likelihood 0).
        t_pred: ``(..., T)`` prediction times (leading dims broadcast).
        traceable: Cholesky without Python branches (``numerics.cholesky_jitter``).
        with_cov: False skips the covariance (returned as an empty tensor).
        k_all: the kernel matrix of ``cat(t_cond, t_pred)`` (``gp_kernel_all``)
            when already computed (the planner keeps those of fixed times).
        factor: ``gp_factor``'s ``(chol, v, cov)`` of these times, noises and
            mask when already computed: only the points are solved for (the
            same values; ``hyper``, ``t_cond``, ``t_pred`` and ``k_all`` unused).

    Returns:
        mean ``(..., R, T, 2)``, covariance ``(..., T, T)`` (per coordinate, the
        same for all ``R``), log-likelihood ``(..., R)``; each equal to
        ``gp_condition_hyper`` of that trajectory.
    """
    dtype = y_cond.dtype
    c = y_cond.shape[-2]
    r = y_cond.shape[-3]
    lead = list(y_cond.shape[:-3])
    # (the operations in this order: a gradient sums its parts in the order they were built)
    if factor is None:
        if k_all is None:
            k_all = gp_kernel_all(hyper, t_cond, t_pred)
        chol, k_pc, y = _conditioning(k_all, noise_var, mask, y_cond, traceable)
    else:
        chol = factor[0]
        k_all = chol  # (unused)
        k_pc = chol
        y = y_cond if mask is None else y_cond * mask.to(dtype).unsqueeze(-2).unsqueeze(-1)
    # the R right-hand sides side by side: (..., C, R * 2)
    y2 = y.transpose(-3, -2).reshape(lead + [c, r * 2])
    alpha = torch.linalg.solve_triangular(chol, y2, upper=False)  # shape: (..., C, 2R)
    if factor is None:
        v = torch.linalg.solve_triangular(chol, k_pc.transpose(-1, -2), upper=False)  # shape: (..., C, T)
    else:
        v = factor[1]
    vt = v.transpose(-1, -2)
    a3 = alpha.reshape(lead + [c, r, 2]).transpose(-3, -2)  # shape: (..., R, C, 2)
    # broadcast over R (the batched product of gp_condition_hyper, the same sums)
    mean = vt.unsqueeze(-3) @ a3  # shape: (..., R, T, 2)
    if factor is not None:
        cov = factor[2]
    elif with_cov:
        cov = _posterior_cov(k_all, v, vt)  # shape: (..., T, T)
    else:
        cov = torch.zeros([0], dtype=dtype, device=y_cond.device)
    if weighted is None:
        return mean, cov, torch.zeros(lead + [r], dtype=dtype, device=y_cond.device)
    diag = torch.diagonal(chol, dim1=-2, dim2=-1)  # shape: (..., C)
    per_point = -0.5 * (a3 * a3).sum(-1) - 2.0 * torch.log(diag).unsqueeze(-2) - math.log(2.0 * math.pi)
    if mask is not None:
        use = (mask & weighted).to(dtype)
    else:
        use = weighted.to(dtype)
    loglik = (per_point * use.unsqueeze(-2)).sum(-1)  # shape: (..., R)
    return mean, cov, loglik


def gp_kernel_all(hyper: torch.Tensor, t_cond: torch.Tensor, t_pred: torch.Tensor) -> torch.Tensor:
    """The kernel matrix ``(..., C + T, C + T)`` over conditioning then prediction
    times that ``gp_condition_shared`` factors (one call: the same entries as three)."""
    c = t_cond.shape[-1]
    t_pred_b = t_pred
    if t_pred.dim() < t_cond.dim():
        t_pred_b = t_pred.expand(list(t_cond.shape[:-1]) + [t_pred.shape[-1]])
    elif t_cond.dim() < t_pred.dim():
        t_cond = t_cond.expand(list(t_pred.shape[:-1]) + [c])
    t_all = torch.cat((t_cond, t_pred_b), -1)  # shape: (..., C + T)
    return time_kernel(t_all, t_all, hyper)


def _conditioning(k_all: torch.Tensor, noise_var: torch.Tensor, mask: Optional[torch.Tensor], y_cond: torch.Tensor,
                  traceable: bool) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The Cholesky factor ``(..., C, C)`` of the ``C`` points' covariance (masked
    points decoupled), ``K_pc (..., T, C)`` and the masked points ``y_cond``."""
    c = noise_var.shape[-1]
    k_cc = k_all[..., :c, :c]  # shape: (..., C, C)
    k_pc = k_all[..., c:, :c]  # shape: (..., T, C)
    if mask is not None:
        maskf = mask.to(k_all.dtype)  # shape: (..., C)
        both = maskf.unsqueeze(-1) * maskf.unsqueeze(-2)
        k_cc = k_cc * both + torch.diag_embed(noise_var * maskf + (1.0 - maskf))
        y = y_cond * maskf.unsqueeze(-2).unsqueeze(-1)
        k_pc = k_pc * maskf.unsqueeze(-2)
    else:
        k_cc = k_cc + torch.diag_embed(noise_var)
        y = y_cond
    return cholesky_jitter(k_cc, traceable), k_pc, y


def gp_factor(hyper: torch.Tensor, t_cond: torch.Tensor, noise_var: torch.Tensor, t_pred: torch.Tensor,
              traceable: bool = False) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """What ``gp_condition_shared`` computes of points at ``t_cond (..., C)`` with
    noises ``noise_var (..., C)`` (all present) before it reads their positions:
    the Cholesky factor ``(..., C, C)``, ``v = chol^-1 K_cp (..., C, T)`` and the
    posterior covariance ``(..., T, T)``, its ``factor`` argument (the same
    operations: the same values)."""
    k_all = gp_kernel_all(hyper, t_cond, t_pred)
    chol, k_pc, _ = _conditioning(k_all, noise_var, None, noise_var, traceable)
    v = torch.linalg.solve_triangular(chol, k_pc.transpose(-1, -2), upper=False)  # shape: (..., C, T)
    return chol, v, _posterior_cov(k_all, v, v.transpose(-1, -2))


def _posterior_cov(k_all: torch.Tensor, v: torch.Tensor, vt: torch.Tensor) -> torch.Tensor:
    """The posterior covariance ``(..., T, T)`` of the prediction times, symmetrised:
    ``K_pp - v^T v`` with ``v (..., C, T)``, ``vt`` its transpose."""
    c = v.shape[-2]
    cov = k_all[..., c:, c:] - vt @ v
    return 0.5 * (cov + cov.transpose(-1, -2))
