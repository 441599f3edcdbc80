"""The predicted agent's metrics at each future step: ``sigp evaluate --by-step``.

Calibration by horizon: the error of the most likely intention at each step
and the NLL of the true position at that step alone (the mixture's marginal,
each basis ``N(mean_t, var_t I_2)``), e.g. at a planner's safety horizon,
where the chance constraint reads the same marginals. ``evaluate`` pools them
per scene like its other metrics.
"""
import math
from typing import Any, Dict

import torch

from .learn import intent_ranking

__all__ = ["STEP_METRICS", "step_metrics", "step_table"]

#: Per-step metrics (``by_step``): lists of ``T`` values, step ``t`` at ``(t + 1) * dt`` ahead.
STEP_METRICS = ("step_error", "step_nll")


def step_metrics(log_post: torch.Tensor, means: torch.Tensor, var: torch.Tensor, truth: torch.Tensor,
                 num_flex: int) -> Dict[str, torch.Tensor]:
    """The predicted agent's metrics at each future step (its calibration by horizon).

    Args:
        log_post: ``(B, K)`` log-posterior of its bases; means ``(B, K, T, 2)``;
            var ``(B, K, T)`` the per-coordinate variance of each basis at each
            step (``Bases.var``); truth ``(B, T, 2)``; num_flex ``S`` (``K = I * S``).

    Returns:
        ``step_error (B, T)``: distance (m) of the most likely intention's mean
        from the truth at each step (its mean over ``T`` is ``ade``, its last
        entry ``fde``); ``step_nll (B, T)``: ``-log p(y_t)`` of the true position
        at step ``t`` alone under the mixture (nats per 2-D position), each
        basis's marginal at ``t`` being ``N(mean_t, var_t I_2)``.
    """
    lp, mu = intent_ranking(log_post, means, num_flex)
    best = torch.argmax(lp, -1)  # shape: (B,)
    top = mu[torch.arange(mu.shape[0], device=mu.device), best]  # shape: (B, T, 2)
    error = torch.sqrt(((top - truth) ** 2).sum(-1))
    d2 = ((means - truth.unsqueeze(-3)) ** 2).sum(-1)  # shape: (B, K, T)
    log_n = -0.5 * d2 / var - torch.log(2.0 * math.pi * var)
    nll = -torch.logsumexp(log_post.unsqueeze(-1) + log_n, -2)  # shape: (B, T)
    return {"step_error": error, "step_nll": nll}


def step_table(results: Dict[str, Dict[str, Dict[str, Any]]], dt: float) -> str:
    """The ``STEP_METRICS`` of each model's ``average`` row as a Markdown table: one
    row per model and metric, one column per future step (seconds ahead)."""
    rows = [(m, r["average"]) for m, r in results.items() if any(k in r["average"] for k in STEP_METRICS)]
    if not rows:
        return ""
    t = max(len(a[k]) for _, a in rows for k in STEP_METRICS if k in a)
    head = "| model | metric | " + " | ".join(f"{(i + 1) * dt:.1f} s" for i in range(t)) + " |"
    lines = [head, "|---|---|" + "---:|" * t]
    names = {"step_error": "most likely error (m)", "step_nll": "NLL of the position (nats)"}
    for k in STEP_METRICS:
        for model, avg in rows:
            if k in avg:
                lines.append(f"| {model} | {names[k]} | " + " | ".join(f"{v:.3f}" for v in avg[k]) + " |")
    return "\n".join(lines)
