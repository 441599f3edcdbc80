"""The robot's fallback bases, taken only when no regular basis is feasible.

* Evasive moves (``SIGPConfig.evasive_moves``): GP posteriors conditioned on the
  robot's history and one pseudo-observation each (brake, back off, sidestep),
  in the goal frame.
* Straight-line escapes (``SIGPConfig.escape_headings``): the robot leaving its
  position at ``escape_speed * max_speed`` along evenly spaced headings (the
  first towards the goal), with the evasive moves' covariance.

Both share one GP conditioning when the planner builds them (``core.robot_bases_all``).
"""
from typing import List, Optional, Tuple

import torch

from .bases import Bases, expand_flexibility_shared, future_times, goal_frame, history_times
from .numerics import as_dtype
from .posterior import gp_condition_shared, gp_factor


def evasive_bases_hyper(hyper: torch.Tensor, history: torch.Tensor, goal: torch.Tensor, dt: float, horizon: int,
                        moves: torch.Tensor, goal_noise: float, flex: torch.Tensor, log_flex_prior: torch.Tensor,
                        traceable: bool = False,
                        frame: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = None) -> Bases:
    """Evasive fallback bases of the robot: brake, back off, step aside.

    Args:
        history: ``(..., m, 2)`` the robot's past positions; goal ``(..., 2)``.
        moves: ``(E, 3)`` rows ``(forward, left, time)``: the robot's GP
            conditioned on its history and on reaching ``forward`` metres
            towards its goal and ``left`` metres to its left ``time`` seconds
            from now, then holding there (``(0, 0, t)``: brake to a stop).
            Without a goal direction (at the goal) every move is a stop.
        frame: ``goal_frame(history, goal)`` if already computed.

    Returns:
        ``Bases`` ``(..., E * S, T, 2)``; the log-weight is the flexibility
        prior only (they are chosen by risk, never by weight).
    """
    if frame is None:
        frame = goal_frame(history, goal)
    mean, cov = evasive_posterior(hyper, history, dt, horizon, moves, goal_noise, traceable, frame)
    return evasive_bases_of(mean, cov, flex, log_flex_prior)


def evasive_bases_of(mean: torch.Tensor, cov: torch.Tensor, flex: torch.Tensor, log_flex_prior: torch.Tensor
                     ) -> Bases:
    """The evasive bases of ``evasive_posterior``'s ``mean (..., E, T, 2)`` and ``cov (..., E, T, T)``:
    expanded over the flexibility scales, log-weight the flexibility prior only."""
    loglik = torch.zeros(mean.shape[:-2], dtype=mean.dtype, device=mean.device)
    return expand_flexibility_shared(mean, cov, loglik, flex, log_flex_prior)


def evasive_posterior(hyper: torch.Tensor, history: torch.Tensor, dt: float, horizon: int, moves: torch.Tensor,
                      goal_noise: float, traceable: bool,
                      frame: Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
                      factor: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = None
                      ) -> Tuple[torch.Tensor, torch.Tensor]:
    """The GP posterior of each move of ``evasive_bases_hyper``: means ``(..., E, T, 2)``
    and covariances ``(..., E, T, T)`` (one factor per move: moves of several kinds
    may be conditioned in one call, each giving what it gives alone). ``factor``:
    ``evasive_factor`` of these moves and of ``history``'s length, if already
    computed (the planner keeps it: the times do not depend on the scene)."""
    dtype = history.dtype
    m = history.shape[-2]
    cur, _, unit, perp = frame
    mv = as_dtype(moves, dtype)
    n_e = mv.shape[0]
    offset = unit.unsqueeze(-2) * mv[:, 0:1] + perp.unsqueeze(-2) * mv[:, 1:2]  # shape: (..., E, 2)
    batch = list(cur.shape[:-1])
    bshape = batch + [n_e]
    centred = (history - cur.unsqueeze(-2)).unsqueeze(-3).expand(bshape + [m, 2])
    y_cond = torch.cat((centred, offset.unsqueeze(-2), offset.unsqueeze(-2)), -2)  # shape: (..., E, C, 2)
    if factor is None:
        t_cond, n_cond, t_fut = _evasive_times(hyper, m, dt, horizon, mv, goal_noise, bshape, history.device)
        mean, cov, _ = gp_condition_shared(hyper, t_cond, y_cond.unsqueeze(-3), n_cond, None, None, t_fut, traceable)
    else:  # every scene's factor is the same: expanded over the batch
        c = m + 2
        t = factor[1].shape[-1]
        mean, cov, _ = gp_condition_shared(hyper, hyper, y_cond.unsqueeze(-3), hyper, None, None, hyper, traceable,
                                           True, None, (factor[0].expand(bshape + [c, c]),
                                                        factor[1].expand(bshape + [c, t]),
                                                        factor[2].expand(bshape + [t, t])))
    return mean.squeeze(-3) + cur.unsqueeze(-2).unsqueeze(-2), cov  # shape: (..., E, T, 2), (..., E, T, T)


def _evasive_times(hyper: torch.Tensor, m: int, dt: float, horizon: int, moves: torch.Tensor, goal_noise: float,
                   bshape: List[int], dev: torch.device) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``evasive_posterior``'s conditioning times ``(*bshape, C)`` (``C = m + 2``: the
    history, the move's point at its time, and again at the later of one step after
    and the end of the horizon), their noises ``(C,)`` and the prediction times ``(T,)``."""
    dtype = moves.dtype
    t_hist = history_times(m, dt, dtype, dev)
    t_fut = future_times(m, horizon, dt, dtype, dev)
    t_hit = (t_hist[-1] + moves[:, 2].clamp_min(dt)).expand(bshape)
    t_cond = torch.cat((t_hist.expand(bshape + [m]), t_hit.unsqueeze(-1),
                        torch.maximum(t_fut[-1].expand(bshape), t_hit + dt).unsqueeze(-1)), -1)
    n_cond = torch.cat((as_dtype(hyper[3], dtype).expand([m]),
                        torch.full([2], goal_noise * goal_noise, dtype=dtype, device=dev)), -1)  # shape: (C,)
    return t_cond, n_cond, t_fut


def evasive_factor(hyper: torch.Tensor, m: int, dt: float, horizon: int, moves: torch.Tensor, goal_noise: float,
                   dtype: torch.dtype) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``posterior.gp_factor`` of ``evasive_posterior``'s conditioning for a history of
    ``m`` steps: ``(E, C, C)``, ``(E, C, T)``, ``(E, T, T)`` (its ``factor``)."""
    mv = as_dtype(moves, dtype)
    hyper = as_dtype(hyper, dtype)
    t_cond, n_cond, t_fut = _evasive_times(hyper, m, dt, horizon, mv, goal_noise, [mv.shape[0]], mv.device)
    return gp_factor(hyper, t_cond, n_cond, t_fut)


def escape_bases_hyper(hyper: torch.Tensor, history: torch.Tensor, goal: torch.Tensor, dt: float, horizon: int,
                       headings: int, speed: float, goal_noise: float, flex: torch.Tensor,
                       log_flex_prior: torch.Tensor, traceable: bool = False,
                       frame: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = None,
                       cov: Optional[torch.Tensor] = None) -> Bases:
    """Straight-line escape bases of the robot: from its position now at ``speed``
    (m/s) along ``headings`` evenly spaced directions, the first towards the goal
    (angle ``2 pi d / headings`` to its left).

    The mean is the straight line, ``cur + speed u_d tau dt`` at the future steps
    ``tau = 1..T`` (a holonomic robot's velocity change within one step); the
    covariance is that of the robot's GP conditioned on its history and on the
    line's endpoint (``evasive_bases_hyper``'s for a move to it at the horizon;
    ``cov (..., D, T, T)``: those covariances if already computed, from
    ``evasive_posterior`` of ``escape_moves``).
    Without a goal direction (at the goal) every escape is a stop.

    Returns ``Bases`` ``(..., D * S, T, 2)``, log-weights the flexibility prior only.
    """
    dtype = history.dtype
    dev = history.device
    if frame is None:
        frame = goal_frame(history, goal)
    cur, _, unit, perp = frame
    moves, cos, sin = escape_moves(headings, speed, horizon, dt, dtype, dev)
    if cov is None:
        cov = evasive_posterior(hyper, history, dt, horizon, moves, goal_noise, traceable, frame)[1]
    dirs = unit.unsqueeze(-2) * cos.unsqueeze(-1) + perp.unsqueeze(-2) * sin.unsqueeze(-1)  # shape: (..., D, 2)
    t = (torch.arange(horizon, dtype=dtype, device=dev) + 1.0) * dt  # shape: (T,)
    line = cur.unsqueeze(-2).unsqueeze(-2) + speed * dirs.unsqueeze(-2) * t.unsqueeze(-1)  # shape: (..., D, T, 2)
    loglik = torch.zeros(line.shape[:-2], dtype=dtype, device=dev)
    return expand_flexibility_shared(line, cov, loglik, flex, log_flex_prior)


def escape_moves(headings: int, speed: float, horizon: int, dt: float, dtype: torch.dtype, dev: torch.device
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The moves ``(D, 3)`` (``evasive_bases_hyper``'s rows) to the escape lines' endpoints
    and the cosines and sines ``(D,)`` of their headings (``escape_bases_hyper``)."""
    span = horizon * dt
    ang = torch.arange(headings, dtype=dtype, device=dev) * (2.0 * 3.141592653589793 / headings)  # shape: (D,)
    cos = torch.cos(ang)
    sin = torch.sin(ang)
    moves = torch.stack((speed * span * cos, speed * span * sin, torch.full_like(cos, span)), -1)  # shape: (D, 3)
    return moves, cos, sin


# Public entry points taking a ``TimeKernel`` module; the ``*_hyper`` twins take
# its ``hyper()`` tensor and are what scripted (TorchScript) code calls.
