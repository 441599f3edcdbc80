"""The star joint mixture as a likelihood (SIGP.md section 7).

``joint_terms`` (the planner's own core terms, ``SIGPPlanner.terms``) /
``joint_log_likelihood`` / ``crowd_posterior``: the star joint mixture of one
robot (the "ego") and a crowd, its exact log-likelihood of the true futures
and the posterior over each crowd member's bases::

    p(y_R, y_1..y_n) = (1/Z) sum_l w_l N(y_R; l) prod_i sum_k w_ik Lambda_lik N(y_i; ik)
    Z = sum_l w_l prod_i sum_k w_ik Lambda_lik

``N(y; b)`` is the density of the observed future positions under basis
``b = N(mu_b, I_2 (x) alpha_b K_b)``; unobserved future steps of a crowd
member are marginalised exactly (dropped from its Gaussian), a crowd member
with no observed history has no bases and is left out. ``Lambda`` enters
with the planner's interaction weight (``beta log Lambda``), the objective the
planner scores.
"""
import math
from typing import NamedTuple, Optional, Tuple

import torch
from torch import nn

from .bases import Bases
from .select import logsumexp_star

def _gaussian_parts(mean: torch.Tensor, cov: torch.Tensor, y: torch.Tensor, mask: Optional[torch.Tensor]
                    ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mahalanobis term (both coordinates), half log-determinant and number of
    observed steps of ``N(y; mean, I_2 (x) cov)`` restricted to the observed steps."""
    dtype = mean.dtype
    if mask is None:
        maskf = torch.ones(mean.shape[:-1], dtype=dtype, device=mean.device)
    else:
        maskf = mask.to(dtype)
    mean, y = torch.broadcast_tensors(mean, y)
    maskf = maskf.expand(mean.shape[:-1])
    both = maskf.unsqueeze(-1) * maskf.unsqueeze(-2)
    mat = cov * both + torch.diag_embed(1.0 - maskf)
    # relative jitter, raised (only where the factorisation fails) by 100x up to
    # three times: float32 posteriors can be indefinite by rounding
    jit = (1e-10 if dtype == torch.float64 else 1e-6)
    scale = torch.diagonal(cov, dim1=-2, dim2=-1).mean(-1).clamp_min(1e-3)
    jitter = jit * scale
    jdiag = torch.diag_embed(maskf)  # jitter on observed steps only: missing ones stay exactly 1
    for _ in range(4):
        chol, info = torch.linalg.cholesky_ex(mat + jitter[..., None, None] * jdiag)
        bad = info != 0
        if not bool(bad.any()):
            break
        jitter = torch.where(bad, jitter * 100.0, jitter)
    else:
        raise ValueError("gaussian_log_density: covariance not positive definite even with jitter")
    r = (y - mean) * maskf.unsqueeze(-1)
    z = torch.linalg.solve_triangular(chol, r, upper=False)
    maha = (z * z).sum((-1, -2))
    half_logdet = torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)  # half log|C|
    return maha, half_logdet, maskf.sum(-1)


def gaussian_log_density(mean: torch.Tensor, cov: torch.Tensor, y: torch.Tensor,
                         mask: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``log N(y; mean, I_2 (x) cov)`` over the observed steps.

    Args:
        mean: ``(..., T, 2)``; cov: ``(..., T, T)`` (shared by x and y);
        y: ``(..., T, 2)`` (broadcasts against ``mean``);
        mask: ``(..., T)`` bool, True where ``y`` is observed (default all).
            Unobserved steps are marginalised out exactly.

    Returns:
        ``(...)`` nats (0 where nothing is observed).
    """
    maha, half_logdet, n_obs = _gaussian_parts(mean, cov, y, mask)
    return -0.5 * maha - 2.0 * half_logdet - n_obs * math.log(2.0 * math.pi)


def bases_log_density(bases: Bases, flex: Optional[torch.Tensor], y: torch.Tensor,
                      mask: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``log N(y; basis)`` ``(..., K)`` of every basis of ``bases`` (``(..., K, T, 2)``).

    ``y`` ``(..., T, 2)`` and ``mask`` ``(..., T)`` are per agent. With the
    flexibility scales ``flex (S,)`` of the bases (``K = I * S``,
    intention-major), one factorisation per intention serves all its scales:
    basis ``(i, s)`` has covariance ``(flex_s / flex_0)`` times that of ``(i, 0)``.
    """
    y = y.unsqueeze(-3)
    m = None if mask is None else mask.unsqueeze(-2)
    if flex is None or flex.shape[0] == 1:
        return gaussian_log_density(bases.mean, bases.cov, y, m)
    s = flex.shape[0]
    k, t = bases.mean.shape[-3], bases.mean.shape[-2]
    batch = bases.mean.shape[:-3]
    mean0 = bases.mean.reshape(batch + (k // s, s, t, 2))[..., 0, :, :]
    cov0 = bases.cov.reshape(batch + (k // s, s, t, t))[..., 0, :, :]
    maha, half_logdet, n_obs = _gaussian_parts(mean0, cov0, y, m)  # shape: (..., I)
    ratio = (flex / flex[0]).to(maha.dtype)  # shape: (S,)
    out = (-0.5 * maha.unsqueeze(-1) / ratio - 2.0 * half_logdet.unsqueeze(-1)
           - n_obs.unsqueeze(-1) * (torch.log(ratio) + math.log(2.0 * math.pi)))
    return out.reshape(batch + (k,))


class JointTerms(NamedTuple):
    """The star joint mixture of one robot and ``n`` crowd members (batch ``B``).

    robot: ``Bases`` ``(B, L, ...)``; peds: ``Bases`` ``(B, n, K, ...)``;
    log_lambda: ``(B, L, n, K)`` (zeros when the interaction is off);
    valid: ``(B, n)`` crowd members with bases; has_robot: ``(B,)`` False
    where the window has no robot (its terms are then neutral); robot_flex,
    ped_flex: the flexibility scales of the bases (optional, for speed).
    """

    robot: Bases
    peds: Bases
    log_lambda: torch.Tensor
    valid: torch.Tensor
    has_robot: torch.Tensor
    robot_flex: Optional[torch.Tensor] = None
    ped_flex: Optional[torch.Tensor] = None


def joint_terms(planner: nn.Module, robot_history: torch.Tensor, robot_goal: torch.Tensor,
                crowd_history: torch.Tensor, crowd_mask: torch.Tensor, crowd_valid: Optional[torch.Tensor] = None,
                has_robot: Optional[torch.Tensor] = None, interaction: bool = True) -> JointTerms:
    """Bases and log-overlaps of a ``SIGPPlanner`` for a batch of scenes: the
    planner's own core terms (``SIGPPlanner.terms``: the same functions that
    plan), regular robot bases only.

    Args:
        planner: a ``SIGPPlanner``.
        robot_history: ``(B, m_r, 2)`` (all observed); robot_goal ``(B, 2)``.
        crowd_history: ``(B, n, m, 2)``; crowd_mask ``(B, n, m)``.
        crowd_valid: ``(B, n)`` crowd members to use (default: any observation).
        has_robot: ``(B,)`` False for scenes without a robot (default all True).
        interaction: False sets ``log Lambda = 0`` (independent agents).
    """
    valid = crowd_mask.any(-1)
    if crowd_valid is not None:
        valid = valid & crowd_valid
    crowd_mask = crowd_mask & valid.unsqueeze(-1)
    crowd_history = crowd_history * crowd_mask.unsqueeze(-1).to(crowd_history.dtype)
    bsz = robot_history.shape[0]
    if has_robot is None:
        has_robot = torch.ones(bsz, dtype=torch.bool, device=robot_history.device)
    inter = bool(interaction) and crowd_history.shape[-3] > 0
    # the overlap is skipped for scenes without a robot (then it is zeroed anyway)
    t = planner.terms(robot_history, robot_goal, crowd_history, crowd_mask, with_evasive=False,
                      interaction=inter, valid=valid & has_robot.unsqueeze(-1), risk=False)
    log_lam = t.log_lambda * has_robot.view(bsz, 1, 1, 1).to(t.log_lambda.dtype)
    return JointTerms(t.robot, t.peds, log_lam, valid, has_robot, planner.robot_flex(), planner.ped_flex())


def joint_log_likelihood(terms: JointTerms, robot_future: torch.Tensor, crowd_future: torch.Tensor,
                         crowd_future_mask: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """Exact ``log p(y_R, y_1..y_n)`` of the true futures under the star mixture.

    Args:
        robot_future: ``(B, T, 2)``; crowd_future ``(B, n, T, 2)`` with mask
            ``(B, n, T)`` (unobserved steps are marginalised out).

    Returns:
        log-likelihood ``(B,)`` nats and the number of agent-steps it covers
        ``(B,)`` (the robot's ``T`` where present, plus the valid crowd
        members' observed future steps).
    """
    robot, peds, log_lam, valid, has_robot = terms[:5]
    log_n_r = bases_log_density(robot, terms.robot_flex, robot_future)  # shape: (B, L)
    log_n_r = log_n_r * has_robot.unsqueeze(-1).to(log_n_r.dtype)
    fmask = crowd_future_mask & valid.unsqueeze(-1)
    log_n_p = bases_log_density(peds, terms.ped_flex, crowd_future, fmask)  # shape: (B, n, K)
    terms_num = peds.log_w.unsqueeze(-3) + log_lam + log_n_p.unsqueeze(-3)  # shape: (B, L, n, K)
    per_ped = torch.logsumexp(terms_num, -1)  # shape: (B, L, n)
    per_ped = torch.where(valid.unsqueeze(-2), per_ped, torch.zeros_like(per_ped))
    log_num = torch.logsumexp(robot.log_w + log_n_r + per_ped.sum(-1), -1)  # shape: (B,)
    log_z, _ = logsumexp_star(robot.log_w, peds.log_w, log_lam, valid)
    count = fmask.sum((-1, -2)).to(log_num.dtype) + has_robot.to(log_num.dtype) * robot_future.shape[-2]
    return log_num - log_z, count


def crowd_posterior(terms: JointTerms) -> torch.Tensor:
    """``log p(k_i = k | observations)`` ``(B, n, K)`` of each crowd member's basis.

    Marginal of the star mixture over the robot's basis and the other crowd
    members: ``sum_l p(l) w_ik Lambda_lik / sum_k' w_ik' Lambda_lik'``, with
    ``p(l)`` the robot posterior. Without interaction it is ``w_ik``.
    """
    robot, peds, log_lam, valid = terms[:4]
    _, log_post_r = logsumexp_star(robot.log_w, peds.log_w, log_lam, valid)  # shape: (B, L)
    t = peds.log_w.unsqueeze(-3) + log_lam  # shape: (B, L, n, K)
    cond = t - torch.logsumexp(t, -1, keepdim=True)
    return torch.logsumexp(cond + log_post_r.unsqueeze(-1).unsqueeze(-1), -3)


def crowd_marginal_log_density(terms: JointTerms, crowd_future: torch.Tensor,
                               crowd_future_mask: torch.Tensor) -> torch.Tensor:
    """``log p(y_i | observations)`` ``(B, n)`` of each crowd member's own future
    (the joint marginalised over everybody else's future)."""
    peds = terms.peds
    fmask = crowd_future_mask & terms.valid.unsqueeze(-1)
    log_n_p = bases_log_density(peds, terms.ped_flex, crowd_future, fmask)
    return torch.logsumexp(crowd_posterior(terms) + log_n_p, -1)


def intent_ranking(log_post: torch.Tensor, means: torch.Tensor, num_flex: int
                   ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Per-intention posterior and means from per-basis ones.

    Args:
        log_post: ``(..., K)`` log-posterior of the bases (``K = I * S``).
        means: ``(..., K, T, 2)``.
        num_flex: ``S``.

    Returns:
        log-posterior ``(..., I)`` (summed over the flexibility scales) and
        means ``(..., I, T, 2)``.
    """
    k = log_post.shape[-1]
    i = k // num_flex
    lp = torch.logsumexp(log_post.reshape(log_post.shape[:-1] + (i, num_flex)), -1)
    mu = means.reshape(means.shape[:-3] + (i, num_flex) + means.shape[-2:])[..., 0, :, :]
    return lp, mu
