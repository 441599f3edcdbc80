"""The training objective: ``JointNLL`` and its selection-aware terms.

``JointNLL`` scores a batch of windows; one agent of each window (the ego,
index 0 by default) plays the robot conditioned on a goal taken from its own
track (its position at the last step of the window), the others are the
crowd (never given their goals). ``loss = nll + w_s * selection + w_a * anchor``:
the exact negative log-likelihood (``likelihood.joint_log_likelihood``, nats
per agent per observed future step), the posterior-expected displacement
(``expected_displacement``) and the anchor regression (``anchor_regression``).
"""
from typing import Dict, Optional, Tuple

import torch
from torch import nn

from .bases import constant_velocity_estimate_hyper, ped_noise_var, pedestrian_bases_hyper
from .likelihood import JointTerms, crowd_posterior, intent_ranking, joint_log_likelihood, joint_terms

def _intent_scores(terms: JointTerms, crowd_future: torch.Tensor, crowd_future_mask: torch.Tensor
                   ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Log-posterior ``(B, n, I)`` of each crowd member's intentions, their
    ``(ADE + FDE) / 2`` ``(B, n, I)`` against the truth and the members
    observed at every future step ``(B, n)``."""
    s = 1 if terms.ped_flex is None else int(terms.ped_flex.shape[0])
    lp, mu = intent_ranking(crowd_posterior(terms), terms.peds.mean, s)  # shape: (B, n, I), (B, n, I, T, 2)
    d = mu - crowd_future.unsqueeze(-3)
    err = torch.sqrt((d * d).sum(-1) + 1e-12)  # shape: (B, n, I, T)
    score = 0.5 * (err.mean(-1) + err[..., -1])
    full = crowd_future_mask.all(-1) & terms.valid
    return lp, score, full


def anchor_displacement(terms: JointTerms, crowd_future: torch.Tensor, crowd_future_mask: torch.Tensor,
                        anchor_index: int) -> Tuple[torch.Tensor, torch.Tensor]:
    """``(ADE + FDE) / 2`` ``(B, n)`` (metres) of intention ``anchor_index``'s mean
    for the crowd members observed at every future step (mask ``(B, n)``)."""
    _, score, full = _intent_scores(terms, crowd_future, crowd_future_mask)
    value = score[..., anchor_index]
    return torch.where(full, value, torch.zeros_like(value)), full


def anchor_regression(planner: nn.Module, positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor,
                      obs_len: int) -> Tuple[torch.Tensor, torch.Tensor]:
    """``(ADE + FDE) / 2`` of the anchor intention of every agent observed at
    every step of its window: the cheap warm-up of ``JointNLL``'s anchor term.

    Every agent of a window is a pedestrian (the proposer sees the others as
    its neighbours), but only its anchor goal is conditioned on (one basis per
    agent, no robot, no interaction), so a step costs a small fraction of the
    joint likelihood's. The kernel is held fixed here (its hyperparameters
    enter detached): the regression fits the proposer, the kernel stays the
    likelihood's (fitted to the regression it turns smoother and worse for
    both the most likely and the best of 20 bases). Args as
    ``JointNLL.forward``; the planner's proposer needs an ``anchor_index``.
    Returns the mean over the complete agents (scalar, metres; 0 if there
    are none) and their number (scalar tensor).
    """
    cfg = planner.config
    positions = positions.to(cfg.torch_dtype)
    m = min(cfg.history, obs_len)
    hmask = mask[..., obs_len - m:obs_len] & agent_mask.unsqueeze(-1)  # shape: (B, A, m)
    hist = positions[:, :, obs_len - m:obs_len] * hmask.unsqueeze(-1).to(positions.dtype)
    hyper = planner.ped_kernel.hyper().detach()
    noise = ped_noise_var(hyper, hist, hmask, cfg.ped_track_noise)  # once, for both calls below
    current, endpoint = constant_velocity_estimate_hyper(hyper, hist, hmask, cfg.dt, cfg.horizon, noise=noise)
    a = int(planner.proposer.anchor_index)
    goals, log_prior = planner.proposer(hist, hmask, current, endpoint)
    flex = planner.ped_flex()[:1].detach()
    bases = pedestrian_bases_hyper(hyper, hist, hmask, cfg.dt, cfg.horizon, goals[..., a:a + 1, :],
                                   cfg.ped_goal_noise, flex, torch.zeros_like(flex), log_prior[..., a:a + 1],
                                   noise=noise)
    d = bases.mean[..., 0, :, :] - positions[:, :, obs_len:]  # shape: (B, A, T, 2)
    err = torch.sqrt((d * d).sum(-1) + 1e-12)
    score = 0.5 * (err.mean(-1) + err[..., -1])  # shape: (B, A)
    full = mask.all(-1) & agent_mask
    count = full.sum()
    value = torch.where(full, score, torch.zeros_like(score)).sum() / count.clamp_min(1).to(score.dtype)
    return value, count


def expected_displacement(terms: JointTerms, crowd_future: torch.Tensor, crowd_future_mask: torch.Tensor,
                          temperature: float = 1.0) -> Tuple[torch.Tensor, torch.Tensor]:
    """Posterior-expected displacement error of each crowd member's bases.

    ``sum_i q_i (ADE_i + FDE_i) / 2`` ``(B, n)`` (metres), with ``q`` the
    joint posterior of the intentions (``crowd_posterior`` summed over each
    intention's flexibility scales, which share its mean), sharpened to
    ``q ~ p^(1/temperature)``, and ``ADE_i``/``FDE_i`` the displacement errors
    of intention ``i``'s mean against the truth. As ``temperature -> 0`` it
    becomes the error of the most likely intention (what ``sigp evaluate``
    reports as ADE/FDE), with gradients to the goals and log-priors near the top.
    Minimising it (the "selection" term of ``JointNLL``) asks the posterior's
    heavy bases to be the accurate ones, which the likelihood alone does not:
    a calibrated mixture may spread its mass over a fan whose most likely
    member is not the best single guess. Defined where the member is observed
    at every future step: the returned mask ``(B, n)``.
    """
    lp, score, full = _intent_scores(terms, crowd_future, crowd_future_mask)
    if not temperature > 0.0:
        raise ValueError(f"expected_displacement: temperature must be > 0, got {temperature}")
    q = torch.softmax(lp / temperature, -1)
    value = (q * score).sum(-1)
    return torch.where(full, value, torch.zeros_like(value)), full


# ------------------------------------------------------------------ batch helpers


def split_ego(positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor,
              ego_index: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Separate each window's ego from its crowd.

    Args:
        positions ``(B, A, T, 2)``, mask ``(B, A, T)``, agent_mask ``(B, A)``,
        ego_index ``(B,)`` int64 in ``[0, A)``.

    Returns:
        ego positions ``(B, T, 2)``, crowd positions ``(B, A-1, T, 2)``, crowd
        mask ``(B, A-1, T)``, crowd index ``(B, A-1)`` (their index in ``A``).
    """
    bsz, a = agent_mask.shape
    ar = torch.arange(bsz, device=positions.device)
    ego = positions[ar, ego_index]
    idx = torch.arange(a - 1, device=positions.device).expand(bsz, a - 1)
    idx = idx + (idx >= ego_index.unsqueeze(-1)).to(idx.dtype)
    crowd = torch.gather(positions, 1, idx.view(bsz, a - 1, 1, 1).expand(bsz, a - 1, positions.shape[2], 2))
    cmask = torch.gather(mask, 1, idx.view(bsz, a - 1, 1).expand(bsz, a - 1, mask.shape[2]))
    cmask = cmask & torch.gather(agent_mask, 1, idx).unsqueeze(-1)
    return ego, crowd, cmask, idx


class JointNLL(nn.Module):
    """Negative log-likelihood of the true futures under the sIGP joint mixture.

    In each window the agent ``ego_index`` (default: index 0, the focal agent
    of a focal window) plays the robot: its bases come from
    ``planner.robot_bases(its last observed positions, its position at the
    last step of the window)``; it must be observed at every step. Every other
    agent with at least one observed history step is a crowd member, with
    bases from its history only.

    ``forward`` returns a dict: ``loss`` (scalar, what training minimises),
    ``nll`` (scalar, nats per agent per observed future step over the batch),
    ``selection`` (scalar, metres: the mean ``expected_displacement`` of the
    crowd members observed over the whole future), ``loglik`` ``(B,)``,
    ``count`` ``(B,)``.

    Args:
        planner: the ``SIGPPlanner`` being fitted.
        interaction: use the interaction terms (``log Lambda``).
        selection_weight: ``loss = nll + selection_weight * selection``
            (nats per metre). 0 (default): the exact likelihood alone.
        selection_temperature: sharpening of the posterior in the selection
            term (``expected_displacement``); small values weigh the most
            likely intention.
        anchor_weight: adds ``anchor_weight * anchor`` to the loss, ``anchor``
            the mean ``anchor_displacement`` of the proposer's
            ``anchor_index`` intention (a regression of one goal per
            pedestrian onto the truth). Needs a proposer with ``anchor_index``.
        detach_anchor: the anchor goal is fitted by the regression alone:
            the likelihood and selection terms see it as a constant (they
            still set its prior), and the anchor term is ``anchor_regression``
            over every agent of the window observed at all its steps.
    """

    def __init__(self, planner: nn.Module, interaction: bool = True, selection_weight: float = 0.0,
                 selection_temperature: float = 1.0, anchor_weight: float = 0.0,
                 detach_anchor: bool = False) -> None:
        super().__init__()
        if detach_anchor and not anchor_weight > 0.0:
            raise ValueError("JointNLL: detach_anchor needs anchor_weight > 0 (else nothing fits the anchor goal)")
        self.detach_anchor = bool(detach_anchor)
        if not anchor_weight >= 0.0:
            raise ValueError(f"JointNLL: anchor_weight must be >= 0, got {anchor_weight}")
        if anchor_weight > 0.0 and not hasattr(planner.proposer, "anchor_index"):
            raise ValueError("JointNLL: anchor_weight > 0 needs a proposer with an anchor_index "
                             f"(got {type(planner.proposer).__name__})")
        self.anchor_weight = float(anchor_weight)
        if not selection_weight >= 0.0:
            raise ValueError(f"JointNLL: selection_weight must be >= 0, got {selection_weight}")
        if not selection_temperature > 0.0:
            raise ValueError(f"JointNLL: selection_temperature must be > 0, got {selection_temperature}")
        self.selection_temperature = float(selection_temperature)
        self.planner = planner
        self.interaction = bool(interaction)
        self.selection_weight = float(selection_weight)

    def terms(self, positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor, obs_len: int,
              ego_index: Optional[torch.Tensor] = None, has_ego: Optional[torch.Tensor] = None,
              interaction: Optional[bool] = None
              ) -> Tuple[JointTerms, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The joint terms of a batch plus the futures: ``(terms, ego_future, crowd_future,
        crowd_future_mask, crowd_index)``. ``interaction`` overrides the module's setting."""
        inter = self.interaction if interaction is None else bool(interaction)
        cfg = self.planner.config
        dtype = cfg.torch_dtype
        positions = positions.to(dtype)
        bsz = positions.shape[0]
        if ego_index is None:
            ego_index = torch.zeros(bsz, dtype=torch.long, device=positions.device)
        ego, crowd, cmask, idx = split_ego(positions, mask, agent_mask, ego_index)
        m_r = min(cfg.robot_history, obs_len)
        ego_hist = ego[:, obs_len - m_r:obs_len]
        ego_goal = ego[:, -1]
        terms = joint_terms(self.planner, ego_hist, ego_goal, crowd[:, :, :obs_len], cmask[:, :, :obs_len],
                            has_robot=has_ego, interaction=inter)
        return terms, ego[:, obs_len:], crowd[:, :, obs_len:], cmask[:, :, obs_len:], idx

    def forward(self, positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor, obs_len: int,
                ego_index: Optional[torch.Tensor] = None, has_ego: Optional[torch.Tensor] = None,
                interaction: Optional[bool] = None) -> Dict[str, torch.Tensor]:
        proposer = self.planner.proposer
        if self.detach_anchor:
            proposer.detach_anchor = True
        try:
            terms, ego_fut, crowd_fut, crowd_fmask, _ = self.terms(positions, mask, agent_mask, obs_len,
                                                                   ego_index, has_ego, interaction)
        finally:
            if self.detach_anchor:
                proposer.detach_anchor = False
        loglik, count = joint_log_likelihood(terms, ego_fut, crowd_fut, crowd_fmask)
        nll = -loglik.sum() / count.sum().clamp_min(1.0)
        if self.selection_weight > 0.0:
            value, full = expected_displacement(terms, crowd_fut, crowd_fmask, self.selection_temperature)
            selection = value.sum() / full.sum().clamp_min(1).to(value.dtype)
            loss = nll + self.selection_weight * selection
        else:
            selection = nll.new_zeros(())
            loss = nll
        if self.anchor_weight > 0.0:
            if self.detach_anchor:
                anchor, _ = anchor_regression(self.planner, positions, mask, agent_mask, obs_len)
            else:
                value, full = anchor_displacement(terms, crowd_fut, crowd_fmask, int(proposer.anchor_index))
                anchor = value.sum() / full.sum().clamp_min(1).to(value.dtype)
            loss = loss + self.anchor_weight * anchor
        else:
            anchor = nll.new_zeros(())
        return {"loss": loss, "nll": nll, "selection": selection, "anchor": anchor, "loglik": loglik, "count": count,
                "terms": terms, "crowd_future": crowd_fut, "crowd_future_mask": crowd_fmask}
