"""Dtype-keyed numerical constants and small stable helpers.

Every jitter, epsilon and floor used by the package lives here, so that the
float32 and float64 paths differ only through this table.
"""
from typing import Tuple

import torch

#: Floor for ``log(1 - P(collision))`` of one step: a near-certain collision
#: contributes this finite value instead of ``-inf``.
LOG_PROB_FLOOR: float = -100.0


def jitter(dtype: torch.dtype) -> float:
    """Cholesky jitter for ``dtype`` (relative to a 1 m^2 diagonal)."""
    if dtype == torch.float64:
        return 1e-10
    return 1e-6


def eps(dtype: torch.dtype) -> float:
    """A tiny positive number for ``dtype`` (guards norms and divisions)."""
    if dtype == torch.float64:
        return 1e-30
    return 1e-12


def inv_softplus(x: torch.Tensor) -> torch.Tensor:
    """Inverse of ``softplus``: the raw value whose softplus is ``x > 0``."""
    return x + torch.log(-torch.expm1(-x))


def cholesky_jitter(matrix: torch.Tensor, traceable: bool = False) -> torch.Tensor:
    """Lower Cholesky factor of symmetric PSD ``matrix`` (..., C, C) with jitter.

    The schedule is per matrix (a batch never changes one matrix's factor):
    float64 first tries without jitter; then the jitter is ``jitter(dtype)``
    times the matrix's mean diagonal (at least 1), raised tenfold up to three
    times, each matrix taking the first attempt that factorises it; if one
    never does, a ``ValueError``. ``traceable=True`` (for ``torch.export``,
    which cannot branch on tensor values in Python) factorises every attempt
    in one batched call (``_stacked_factor``; inside TorchScript the attempts
    one after the other) and gives the same per-matrix result; a matrix that
    never factorises then gives NaN, which the exported module's output
    check reports.
    """
    first = 0 if matrix.dtype == torch.float64 else 1  # float64: no jitter where the matrix is PD
    if traceable:
        if not torch.jit.is_scripting():
            return _stacked_factor(matrix, first)
    chol, info = torch.linalg.cholesky_ex(_jittered(matrix, first))
    if traceable:
        return _retried_factor(matrix, chol, info == 0)
    all_ok = not bool(info.any())  # (info: 0 where factorised)
    if not all_ok:
        ok = info == 0  # shape: (...)
        for attempt in range(first + 1, 5):
            chol, ok = _retry(matrix, chol, ok, attempt)
            all_ok = bool(ok.all())
            if all_ok:
                break
    if not all_ok:
        raise ValueError("covariance is not positive definite even with jitter; check the kernel hyperparameters")
    return chol


def _jittered(matrix: torch.Tensor, attempt: int) -> torch.Tensor:
    """``matrix`` plus attempt ``attempt``'s jitter times its mean diagonal (at least 1)."""
    scale = torch.diagonal(matrix, dim1=-2, dim2=-1).mean(-1).clamp_min(1.0)  # shape: (...)
    # (the entries of ``(jitter * scale)[..., None, None] * eye``: the diagonal, zeros elsewhere)
    return matrix + torch.diag_embed((_attempt_jitter(jitter(matrix.dtype), attempt) * scale).unsqueeze(-1)
                                     .expand(list(scale.shape) + [matrix.shape[-1]]))


def _retry(matrix: torch.Tensor, chol: torch.Tensor, ok: torch.Tensor, attempt: int
           ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Attempt ``attempt`` for the matrices not factorised yet (``ok`` False)."""
    c2, i2 = torch.linalg.cholesky_ex(_jittered(matrix, attempt))
    take = (~ok) & (i2 == 0)
    return torch.where(take[..., None, None], c2, chol), ok | take


def _stacked_factor(matrix: torch.Tensor, first: int) -> torch.Tensor:
    """Attempts ``first..4`` of every matrix factorised by one ``cholesky_ex``
    call on ``(..., A, C, C)``, each matrix taking its first success (the
    matrices are factorised one by one, so each attempt's factor is the one
    ``_retry`` computes: ``scale * (jitter * eye)`` has the entries of
    ``(jitter * scale) * eye``); NaN where none succeeds. For ``torch.export``:
    about 20 graph nodes and no ``torch.cond`` (a higher-order operator that
    costs the exported program about 0.1 ms per call in Python dispatch), for
    A - 1 more small factorisations.
    """
    size = matrix.shape[-1]
    scale = torch.diagonal(matrix, dim1=-2, dim2=-1).mean(-1).clamp_min(1.0)  # shape: (...)
    # one ``full`` per attempt, not a ``torch.tensor`` literal: a constant that a ``torch.cond``
    # branch (``robot_frame._traced_frame_bases``) cannot serialise
    rel = torch.stack([torch.full([], _attempt_jitter(jitter(matrix.dtype), a), dtype=matrix.dtype,
                                  device=matrix.device) for a in range(first, 5)])  # shape: (A,)
    rel_eye = rel.view(-1, 1, 1) * torch.eye(size, dtype=matrix.dtype, device=matrix.device)  # (A, C, C)
    tries = matrix.unsqueeze(-3) + scale.unsqueeze(-1).unsqueeze(-1).unsqueeze(-1) * rel_eye  # (..., A, C, C)
    chol, info = torch.linalg.cholesky_ex(tries)
    ok = info == 0  # shape: (..., A)
    pick = ok.to(torch.uint8).argmax(-1, keepdim=True)  # the first success (argmax: the first maximum)
    index = pick.unsqueeze(-1).unsqueeze(-1).expand(list(pick.shape) + [size, size])  # shape: (..., 1, C, C)
    best = torch.gather(chol, -3, index).squeeze(-3)
    best = torch.where(ok.any(-1).unsqueeze(-1).unsqueeze(-1), best, torch.full_like(best, float("nan")))
    # in ``cholesky_ex``'s own layout (each factor column-major): the triangular solves that read
    # it then run the same kernels as in eager mode (a row-major factor takes another path of the
    # BLAS, which rounds differently in float32)
    return best.mT.contiguous().mT


def _retried_factor(matrix: torch.Tensor, chol: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
    """Every later attempt, each matrix keeping its first success; NaN where none succeeds."""
    first = 0 if matrix.dtype == torch.float64 else 1
    for attempt in range(first + 1, 5):
        chol, ok = _retry(matrix, chol, ok, attempt)
    return torch.where(ok[..., None, None], chol, torch.full_like(chol, float("nan")))


def _attempt_jitter(base: float, attempt: int) -> float:
    """Relative jitter of attempt ``attempt`` (0: none, then ``base``, x10, x100, x1000)."""
    if attempt == 0:
        return 0.0
    return base * (10.0 ** (attempt - 1))


def logsumexp_dim(x: torch.Tensor, dim: int) -> torch.Tensor:
    """``torch.logsumexp(x, dim)`` written out, the same formula and result (an
    infinite maximum shifts by 0), for tensors of data-dependent size:
    ``torch.export`` cannot trace ``torch.logsumexp``'s empty-input check there."""
    m = x.amax(dim, keepdim=True)
    m = torch.where(m.abs() == float("inf"), torch.zeros_like(m), m)
    return torch.log(torch.exp(x - m).sum(dim)) + m.squeeze(dim)


def as_dtype(x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``x`` in ``dtype``, itself when it already is (no conversion node in an exported graph)."""
    if x.dtype == dtype:
        return x
    return x.to(dtype)


def safe_norm(x: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Euclidean norm along ``dim`` with a finite (zero) gradient at zero: the
    squared norm is floored at ``tiny(dtype)`` (a value change below 1e-19 m),
    where the floor's zero gradient masks the square root's."""
    return torch.sqrt((x * x).sum(dim).clamp_min(tiny(x.dtype)))


def tiny(dtype: torch.dtype) -> float:
    """Smallest positive normal number of ``dtype`` (floors before a ``log``)."""
    if dtype == torch.float64:
        return 2.2250738585072014e-308
    return 1.1754943508222875e-38


def gauss_legendre_unit(n: int) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """Gauss-Legendre nodes and weights on ``[0, 1]`` as Python floats (float64)."""
    import numpy as np

    x, w = np.polynomial.legendre.leggauss(n)
    return tuple(float(v) for v in 0.5 * (x + 1.0)), tuple(float(v) for v in 0.5 * w)
