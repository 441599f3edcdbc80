"""Batched GP conditioning of a trajectory on masked observations.

One function, ``gp_condition``: condition the two coordinate GPs (shared
kernel) on ``C`` points (measured positions and pseudo-observations such as
goals or via-points, each with its own noise and a bool mask), predict ``T``
future times, and return the log-likelihood of the points flagged as
*weighted* given the points before them (the basis weight of SIGP.md
section 3). Masked points are decoupled exactly (identity rows), never imputed.
"""
import math
from typing import Tuple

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
