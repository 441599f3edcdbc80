"""The robot's bases, regular and fallback, built in its goal frame.

``robot_bases_all`` (the core's entry) turns the robot's history into the frame
with the robot at the origin and its goal on the positive x axis, conditions
there (``robot_frame``: ``bases.robot_bases_hyper``, then the evasive moves and
escape lines of ``fallback_bases``) and turns the means back into the world.
With a history of one position and the goal beyond every speed's reach, the
frame's bases are the same in every scene: ``robot_frame_bases`` computes them
once, kept in ``PlannerParams`` (its ``robot_frame_*`` tensors, see
``ROBOT_FRAME_FIELDS``), and plans read them instead of conditioning (eager
and TorchScript by a Python branch; ``torch.export`` programs, which cannot
branch on a value in Python, by a ``torch.cond``).
"""
from typing import List, Optional, Tuple

import torch

from .bases import Bases, goal_frame, has_goal_direction, robot_bases_hyper
from .fallback_bases import escape_bases_hyper, escape_moves, evasive_bases_of, evasive_posterior
from .numerics import as_dtype
from .plan_settings import PlannerParams, PlanSettings

ROBOT_FRAME_FIELDS = ("robot_frame_mean", "robot_frame_cov", "robot_frame_var", "robot_frame_log_w",
                      "robot_frame_loglik", "robot_frame_reach")  # robot_frame_bases' outputs, in order


def robot_bases_all(p: PlannerParams, s: PlanSettings, rh: torch.Tensor, rg: torch.Tensor,
                    with_evasive: bool) -> Bases:
    """Regular robot bases ``(B, L, ...)`` then, ``with_evasive``, the evasive ones ``(B, E, ...)``.

    Computed in the goal frame (``robot_frame``: the robot at the origin, its
    goal on the positive x axis) and turned back into the world: the robot's GP
    treats both coordinates alike, so this is the world-frame conditioning up
    to rounding. Far from the goal (every speed's reach within the horizon
    short of it) with a history of one position, the goal-frame bases are the
    same in every scene: they are then taken from ``PlannerParams``'
    ``robot_frame_*`` tensors (``robot_frame_bases``, kept with the parameters;
    bit for bit what this function computes, tested on the CPU; the regular
    ones alone without ``with_evasive``). Under ``traceable`` (``torch.export``)
    the choice is a ``torch.cond`` (``_traced_frame_bases``), except for a
    planner without any fallback basis, which conditions (torch.export fails
    to trace that ``cond``)."""
    m_r = min(s.robot_history, rh.shape[-2])
    rh = rh[..., rh.shape[-2] - m_r:, :]
    cur, dist, unit, _ = goal_frame(rh, rg)
    turn = torch.where(has_goal_direction(dist).unsqueeze(-1), unit, _x_axis(dist))  # shape: (B, 2)
    kept = m_r == 1 and p.robot_frame_mean.dim() == 3 and p.robot_frame_mean.shape[-2] == s.horizon \
        and p.robot_frame_mean.dtype == rh.dtype
    if kept and s.traceable and (p.evasive.shape[0] > 0 or s.escape_headings > 0):
        # (without any fallback basis torch.export cannot trace the cond: it conditions)
        local = _traced_frame_bases(p, s, rh, dist, turn, with_evasive)
    elif kept and not s.traceable and bool(_out_of_reach(p, dist)):
        local = _kept_frame_bases(p, rh.shape[0], with_evasive)
    else:
        local = robot_frame(p, s, rh, cur, dist, turn, with_evasive)
    mean = local.mean
    perp_t = torch.stack((-turn[..., 1], turn[..., 0]), -1)
    world = cur.unsqueeze(-2).unsqueeze(-2) + mean[..., 0:1] * turn.unsqueeze(-2).unsqueeze(-2) \
        + mean[..., 1:2] * perp_t.unsqueeze(-2).unsqueeze(-2)  # shape: (B, L + E, T, 2)
    return Bases(world, local.cov, local.var, local.log_w, local.intent_loglik)


def _out_of_reach(p: PlannerParams, dist: torch.Tensor) -> torch.Tensor:
    """``()`` bool: every scene's goal (at ``dist (B,)``) beyond the kept bases' reach."""
    return ((dist >= p.robot_frame_reach) & has_goal_direction(dist)).all()


@torch.jit.unused
def _traced_frame_bases(p: PlannerParams, s: PlanSettings, rh: torch.Tensor, dist: torch.Tensor, turn: torch.Tensor,
                        with_evasive: bool) -> Bases:
    """``robot_bases_all``'s choice for ``torch.export``: a ``torch.cond`` between
    the kept goal-frame bases (``_kept_frame_bases``), where every goal is out
    of reach, and conditioning (``robot_frame``), so that the program, like the
    eager plan, only turns the kept bases while the goal is out of reach. Every
    tensor a branch reads is an operand (the branches hold no constants of
    their own, so the program serialises), no two operands alias (the robot's
    position is taken from its history inside; AOTInductor refuses aliasing
    operands), and the branches return new tensors. Not scripted (TorchScript
    never takes this path)."""
    def kept_fn(rh_: torch.Tensor, dist_: torch.Tensor, turn_: torch.Tensor, mean: torch.Tensor,
                cov: torch.Tensor, var: torch.Tensor, log_w: torch.Tensor, loglik: torch.Tensor
                ) -> Tuple[torch.Tensor, ...]:
        frame = p._replace(robot_frame_mean=mean, robot_frame_cov=cov, robot_frame_var=var,
                           robot_frame_log_w=log_w, robot_frame_loglik=loglik)
        return tuple(_kept_frame_bases(frame, rh_.shape[0], with_evasive))

    def conditioned_fn(rh_: torch.Tensor, dist_: torch.Tensor, turn_: torch.Tensor, mean: torch.Tensor,
                       cov: torch.Tensor, var: torch.Tensor, log_w: torch.Tensor, loglik: torch.Tensor
                       ) -> Tuple[torch.Tensor, ...]:
        return tuple(robot_frame(p, s, rh_, rh_[..., -1, :], dist_, turn_, with_evasive))

    out = torch.cond(_out_of_reach(p, dist), kept_fn, conditioned_fn,
                     (rh, dist, turn, p.robot_frame_mean, p.robot_frame_cov, p.robot_frame_var,
                      p.robot_frame_log_w, p.robot_frame_loglik))
    return Bases(out[0], out[1], out[2], out[3], out[4])


def _kept_frame_bases(p: PlannerParams, b: int, with_evasive: bool) -> Bases:
    """``PlannerParams``' goal-frame bases for ``b`` scenes (copies: the bases a caller
    gets are its own to write to, as when they are conditioned); without
    ``with_evasive`` the regular ones, which come first (each part of
    ``_cat_bases`` keeps its own normalisation)."""
    n_i = p.robot_frame_loglik.shape[0]
    n_l = p.robot_frame_mean.shape[0]
    if not with_evasive:
        n_i = p.robot_speeds.shape[0] * p.robot_laterals.shape[0]
        n_l = n_i * p.robot_flex.shape[0]
    return Bases(p.robot_frame_mean[:n_l].expand([b, n_l] + list(p.robot_frame_mean.shape[1:])).clone(),
                 p.robot_frame_cov[:n_l].expand([b, n_l] + list(p.robot_frame_cov.shape[1:])).clone(),
                 p.robot_frame_var[:n_l].expand([b, n_l] + list(p.robot_frame_var.shape[1:])).clone(),
                 p.robot_frame_log_w[:n_l].expand([b, n_l]).clone(),
                 p.robot_frame_loglik[:n_i].expand([b, n_i]).clone())


def _x_axis(dist: torch.Tensor) -> torch.Tensor:
    """``(1, 0)`` per entry of ``dist (B,)``: ``(B, 2)``."""
    return torch.stack((torch.ones_like(dist), torch.zeros_like(dist)), -1)


def robot_frame(p: PlannerParams, s: PlanSettings, rh: torch.Tensor, cur: torch.Tensor, dist: torch.Tensor,
                turn: torch.Tensor, with_evasive: bool) -> Bases:
    """``robot_bases_all``'s bases in the goal frame: history ``rh (B, m_r, 2)``
    less ``cur (B, 2)`` turned by ``turn (B, 2)`` (the unit vector to the goal,
    or the x axis at the goal) onto the x axis, the goal at ``(dist, 0)``
    (``dist (B,)``); at the goal the frame has no goal direction, as in the world."""
    d = rh - cur.unsqueeze(-2)  # shape: (B, m_r, 2)
    tx = turn[..., 0].unsqueeze(-1)
    ty = turn[..., 1].unsqueeze(-1)
    rh_f = torch.stack((d[..., 0] * tx + d[..., 1] * ty, d[..., 1] * tx - d[..., 0] * ty), -1)
    on = has_goal_direction(dist).to(rh.dtype)
    zero = torch.zeros_like(on)
    frame = (torch.zeros_like(cur), dist, torch.stack((on, zero), -1), torch.stack((zero, on), -1))
    rg_f = torch.stack((dist, zero), -1)
    robot = robot_bases_hyper(p.robot_hyper, rh_f, rg_f, s.dt, s.horizon, s.max_speed, p.robot_speeds,
                              p.robot_laterals, s.robot_goal_noise, s.robot_via_noise, p.robot_flex,
                              p.robot_log_flex_prior, s.robot_progress_weight, s.traceable, frame, s.robot_retime,
                              s.robot_retime_min)
    if not with_evasive:
        return robot
    m_r = rh.shape[-2]
    n_e = p.evasive.shape[0]
    esc_cov: Optional[torch.Tensor] = None
    parts = [robot]
    if n_e > 0:
        moves = p.evasive
        if s.escape_headings > 0:  # the escape lines' covariances in the same conditioning call
            esc_moves = escape_moves(s.escape_headings, s.escape_velocity, s.horizon, s.dt, rh.dtype, rh.device)[0]
            moves = torch.cat((as_dtype(p.evasive, rh.dtype), esc_moves))
        factor: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = None
        if p.evasive_chol.dim() == 3 and p.evasive_chol.shape[0] == moves.shape[0] \
                and p.evasive_chol.shape[-1] == m_r + 2 and p.evasive_v.shape[-1] == s.horizon:
            factor = (p.evasive_chol, p.evasive_v, p.evasive_cov)  # fixed_factors'
        mean, cov = evasive_posterior(p.robot_hyper, rh_f, s.dt, s.horizon, moves, s.robot_goal_noise, s.traceable,
                                      frame, factor)
        if s.escape_headings > 0:
            esc_cov = cov[..., n_e:, :, :]
            mean = mean[..., :n_e, :, :]
            cov = cov[..., :n_e, :, :]
        parts.append(evasive_bases_of(mean, cov, p.robot_flex, p.robot_log_flex_prior))
    if s.escape_headings > 0:
        parts.append(escape_bases_hyper(p.robot_hyper, rh_f, rg_f, s.dt, s.horizon, s.escape_headings,
                                        s.escape_velocity, s.robot_goal_noise, p.robot_flex, p.robot_log_flex_prior,
                                        s.traceable, frame, esc_cov))
    if len(parts) == 1:
        return robot
    return _cat_bases(parts)


def robot_frame_bases(p: PlannerParams, s: PlanSettings
                      ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``PlannerParams``' ``robot_frame_*`` tensors: ``robot_frame`` of one
    position with its goal out of reach (every regular and fallback basis, the
    leading batch dim dropped: mean ``(L + E, T, 2)``, cov ``(L + E, T, T)``,
    var ``(L + E, T)``, log_w ``(L + E,)``, intent_loglik ``(I,)``) and the
    distance ``(1,)`` from which a goal is out of reach (the longest reach of
    ``bases.robot_bases_hyper``, ``max_speed speed T dt``)."""
    dtype = p.robot_hyper.dtype
    dev = p.robot_hyper.device
    v = as_dtype(p.robot_speeds, dtype) * s.max_speed  # as robot_bases_hyper computes it
    reach = (v * (s.horizon * s.dt)).max().reshape(1)
    cur = torch.zeros([1, 2], dtype=dtype, device=dev)
    dist = reach * 2.0 + 1.0
    b = robot_frame(p, s, cur.unsqueeze(-2), cur, dist, _x_axis(dist), True)
    return b.mean[0], b.cov[0], b.var[0], b.log_w[0], b.intent_loglik[0], reach


def _cat_bases(parts: List[Bases]) -> Bases:
    """Robot bases ``(B, L, ...)``, ``(B, E, ...)``, ... one after the other (one ``cat`` per field)."""
    return Bases(torch.cat([b.mean for b in parts], -3), torch.cat([b.cov for b in parts], -3),
                 torch.cat([b.var for b in parts], -2), torch.cat([b.log_w for b in parts], -1),
                 torch.cat([b.intent_loglik for b in parts], -1))
