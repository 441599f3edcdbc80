"""GP trajectory bases: intentions x flexibility scales, with log-weights.

A basis of an agent is ``N(mu_i, alpha_s K_i)``: the GP posterior ``(mu_i,
K_i)`` of one intention ``i`` (pseudo-observations it is conditioned on),
its covariance scaled by one flexibility ``alpha_s`` (SIGP.md section 3).
Basis index ``k = i * S + s`` (intention-major).

* Pedestrians: intentions from ``propose_pedestrian_goals`` (heuristic:
  constant-velocity endpoint turned by an angle and scaled in speed), weight
  = log-likelihood of the observed history given the goal.
* Robot: its goal (or the point it can reach within the horizon) through a
  lateral via-point at mid-course, at several speeds; weight = log-density of
  the via-point under the goal- and history-conditioned prior (a wild detour
  is improbable).
"""
from typing import NamedTuple, Optional, Tuple

import torch
from torch import nn

from .kernels import TimeKernel
from .numerics import as_dtype, eps, safe_norm
from .posterior import gp_condition_shared
from .track_noise import track_noise_var


class Bases(NamedTuple):
    """Bases of a set of agents.

    mean: ``(..., K, T, 2)``; cov: ``(..., K, T, T)``; var: ``(..., K, T)``
    (diagonal of ``cov``); log_w: ``(..., K)`` log-weights normalised over K;
    intent_loglik: ``(..., I)`` unnormalised log-likelihood per intention.
    """

    mean: torch.Tensor
    cov: torch.Tensor
    var: torch.Tensor
    log_w: torch.Tensor
    intent_loglik: torch.Tensor


def history_times(m: int, dt: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Times of the ``m`` history steps, ``0 .. (m - 1) dt``: ``(m,)``."""
    return torch.arange(m, dtype=dtype, device=device) * dt


def future_times(m: int, horizon: int, dt: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Times of the ``T`` future steps, ``(m - 1 + tau) dt`` for ``tau = 1..T``: ``(T,)``."""
    return (torch.arange(horizon, dtype=dtype, device=device) + float(m)) * dt


def last_observed(history: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Last observed position ``(..., 2)`` of ``history (..., m, 2)`` under ``mask (..., m)``.

    Rows with no observation give zeros (callers mask those agents out).
    """
    m = history.shape[-2]
    steps = torch.arange(m, device=history.device).expand(mask.shape)
    last = torch.where(mask, steps, torch.full_like(steps, -1)).max(-1).values.clamp_min(0)  # shape: (...)
    idx = last.unsqueeze(-1).unsqueeze(-1).expand(list(last.shape) + [1, 2])
    return torch.gather(history, -2, idx).squeeze(-2)


def expand_flexibility(mean: torch.Tensor, cov: torch.Tensor, intent_loglik: torch.Tensor,
                       flex: torch.Tensor, log_flex_prior: torch.Tensor) -> Bases:
    """Cross intentions ``(..., I, T, 2)`` with flexibility scales ``(S,)``.

    Returns bases with ``K = I * S`` and log-weights ``loglik_i + log_prior_s``
    normalised over ``K``.
    """
    i = mean.shape[-3]
    s = flex.shape[0]
    t = mean.shape[-2]
    batch = list(mean.shape[:-3])
    mean_k = mean.unsqueeze(-3).expand(batch + [i, s, t, 2]).reshape(batch + [i * s, t, 2])
    cov_k = (cov.unsqueeze(-3) * flex.view(s, 1, 1)).reshape(batch + [i * s, t, t])
    log_w = (intent_loglik.unsqueeze(-1) + log_flex_prior).reshape(batch + [i * s])
    log_w = log_w - torch.logsumexp(log_w, -1, keepdim=True)
    var_k = torch.diagonal(cov_k, dim1=-2, dim2=-1)
    return Bases(mean_k, cov_k, var_k, log_w, intent_loglik)


def expand_flexibility_shared(mean: torch.Tensor, cov: torch.Tensor, intent_loglik: torch.Tensor,
                              flex: torch.Tensor, log_flex_prior: torch.Tensor) -> Bases:
    """``expand_flexibility`` for groups of intentions sharing one covariance:
    means ``(..., G * R, T, 2)`` (group-major), ``cov (..., G, T, T)``; the same result."""
    i = mean.shape[-3]
    s = flex.shape[0]
    t = mean.shape[-2]
    g = cov.shape[-3]
    batch = list(mean.shape[:-3])
    # (a single scale, or a group per intention: the same views in fewer steps)
    mean_k = mean if s == 1 else mean.unsqueeze(-3).expand(batch + [i, s, t, 2]).reshape(batch + [i * s, t, 2])
    cov_s = cov.unsqueeze(-3) * flex.view(s, 1, 1)  # shape: (..., G, S, T, T)
    if g == i:
        cov_k = cov_s.reshape(batch + [i * s, t, t])
    else:
        cov_k = cov_s.unsqueeze(-4).expand(batch + [g, i // g, s, t, t]).reshape(batch + [i * s, t, t])
    var_k = torch.diagonal(cov_k, dim1=-2, dim2=-1)
    log_w = (intent_loglik.unsqueeze(-1) + log_flex_prior).reshape(batch + [i * s])
    log_w = log_w - torch.logsumexp(log_w, -1, keepdim=True)
    return Bases(mean_k, cov_k, var_k, log_w, intent_loglik)


def speed_flex_factor(speed: torch.Tensor, offset: torch.Tensor, ref: float) -> torch.Tensor:
    """The speed-dependent flexibility ``g(s) = ((c + s) / (c + ref))^2`` of speeds
    ``speed (...)`` (m/s) with offset ``offset`` (``c > 0``, any shape broadcasting
    against ``speed``): 1 at ``ref``, ``(c / (c + ref))^2`` for a person standing,
    smooth in ``s`` and ``c``."""
    return ((offset + speed) / (offset + ref)) ** 2


def observed_speed(current: torch.Tensor, endpoint: torch.Tensor, horizon: int, dt: float) -> torch.Tensor:
    """Speed ``(...)`` (m/s) of the constant-velocity estimate: ``|endpoint - current|``
    over the horizon's ``horizon * dt`` seconds (``safe_norm``: a zero gradient at rest)."""
    return safe_norm(endpoint - current) / (float(horizon) * dt)


def propose_pedestrian_goals(current: torch.Tensor, endpoint: torch.Tensor,
                             intents: torch.Tensor) -> torch.Tensor:
    """Heuristic goal proposals around the constant-velocity endpoint.

    Args:
        current: ``(..., 2)`` estimated current position.
        endpoint: ``(..., 2)`` constant-velocity position at the horizon.
        intents: ``(I, 2+)`` rows ``(speed_factor, turn_angle_rad, ...)``.

    Returns:
        ``(..., I, 2)`` goals: ``current + speed * R(angle) (endpoint - current)``.
    """
    d = (endpoint - current).unsqueeze(-2)  # shape: (..., 1, 2)
    speed = as_dtype(intents[:, 0], current.dtype)
    ang = as_dtype(intents[:, 1], current.dtype)
    cos = torch.cos(ang)
    sin = torch.sin(ang)
    dx = d[..., 0]
    dy = d[..., 1]
    rx = (cos * dx - sin * dy) * speed
    ry = (sin * dx + cos * dy) * speed
    return current.unsqueeze(-2) + torch.stack((rx, ry), -1)


class HeuristicProposer(nn.Module):
    """Untrained intention proposer: the constant-velocity endpoint turned by
    ``turn_angle`` and scaled by ``speed_factor``, each with a fixed
    log-prior: ``intents (I, 3)`` rows ``(speed_factor, turn_angle, log_prior)``
    (``(I, 2)``: flat prior). Learned proposers implement the same ``forward``."""

    def __init__(self, intents: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("intents", intents.clone(), persistent=False)

    @property
    def num_intents(self) -> int:
        return int(self.intents.shape[0])

    def forward(self, history: torch.Tensor, mask: torch.Tensor, current: torch.Tensor,
                endpoint: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Goals ``(..., n, I, 2)`` and log-priors ``(..., n, I)``.

        Args:
            history ``(..., n, m, 2)`` and mask ``(..., n, m)``: the observations
            (unused here); current, endpoint ``(..., n, 2)``: the no-goal GP
            position now and at the horizon (constant velocity).
        """
        goals = propose_pedestrian_goals(current, endpoint, self.intents)
        log_prior = torch.zeros(goals.shape[:-1], dtype=goals.dtype, device=goals.device)
        if self.intents.shape[1] > 2:
            log_prior = log_prior + as_dtype(self.intents[:, 2], goals.dtype)
        return goals, log_prior


def ped_noise_var(hyper: torch.Tensor, history: torch.Tensor, mask: torch.Tensor,
                  track_noise: float = 0.0) -> torch.Tensor:
    """Noise variance of each pedestrian's observations ``(..., n, m)``: the kernel's,
    plus ``track_noise`` times the agent's own ``track_noise.track_noise_var`` if > 0."""
    noise = as_dtype(hyper[3], history.dtype).expand(mask.shape)
    if track_noise > 0.0:
        noise = noise + track_noise * track_noise_var(history, mask).unsqueeze(-1)
    return noise


def constant_velocity_estimate_hyper(hyper: torch.Tensor, history: torch.Tensor, mask: torch.Tensor, dt: float,
                                     horizon: int, traceable: bool = False, track_noise: float = 0.0,
                                     noise: Optional[torch.Tensor] = None, k_all: Optional[torch.Tensor] = None
                                     ) -> Tuple[torch.Tensor, torch.Tensor]:
    """No-goal GP posterior mean now and at the horizon: ``(..., n, 2)`` each (world frame).

    ``hyper (4,)`` is ``TimeKernel.hyper()``; ``track_noise``: ``ped_noise_var``;
    ``noise (..., n, m)``: that ``ped_noise_var``, when the caller has it already
    (the core computes it once per plan for this and ``pedestrian_bases_hyper``);
    ``k_all``: ``cv_kernel`` of ``m``, when the caller has it (it depends on no scene)."""
    dtype = history.dtype
    dev = history.device
    m = history.shape[-2]
    ref = last_observed(history, mask)
    t_hist, t_two = cv_times(m, horizon, dt, dtype, dev) if k_all is None else (history, history)  # (k_all: unused)
    obs_noise = ped_noise_var(hyper, history, mask, track_noise) if noise is None else noise
    free_mean, _, _ = gp_condition_shared(hyper, t_hist, (history - ref.unsqueeze(-2)).unsqueeze(-3), obs_noise, mask,
                                          None, t_two, traceable, False, k_all)
    return free_mean[..., 0, 0, :] + ref, free_mean[..., 0, 1, :] + ref


def cv_times(m: int, horizon: int, dt: float, dtype: torch.dtype, device: torch.device
             ) -> Tuple[torch.Tensor, torch.Tensor]:
    """The conditioning ``(m,)`` and prediction times ``(2,)`` (now, the horizon) of
    ``constant_velocity_estimate_hyper``."""
    t_hist = history_times(m, dt, dtype, device)
    t_fut = future_times(m, horizon, dt, dtype, device)
    return t_hist, torch.stack((t_hist[-1], t_fut[-1]))


def ped_bases_times(m: int, horizon: int, dt: float, dtype: torch.dtype, device: torch.device
                    ) -> Tuple[torch.Tensor, torch.Tensor]:
    """The conditioning ``(m + 1,)`` (the goal at the horizon, then the history) and
    prediction times ``(T,)`` of ``pedestrian_bases_hyper``."""
    t_hist = history_times(m, dt, dtype, device)
    t_fut = future_times(m, horizon, dt, dtype, device)
    return torch.cat((t_fut[-1:], t_hist)), t_fut


def pedestrian_bases_hyper(hyper: torch.Tensor, history: torch.Tensor, mask: torch.Tensor,
                     dt: float, horizon: int, goals: torch.Tensor, goal_noise: float,
                     flex: torch.Tensor, log_flex_prior: torch.Tensor,
                     log_intent_prior: Optional[torch.Tensor] = None, traceable: bool = False,
                     track_noise: float = 0.0, noise: Optional[torch.Tensor] = None,
                     k_all: Optional[torch.Tensor] = None, cov_scale: Optional[torch.Tensor] = None) -> Bases:
    """Bases of pedestrians from their masked histories and goal proposals.

    Args:
        history: ``(..., n, m, 2)`` observed positions (world frame).
        mask: ``(..., n, m)`` bool, True where observed. Agents with no
            observation get finite dummy bases (mask them in the selection).
        goals: ``(..., n, I, 2)`` goal proposals at the horizon (world frame),
            e.g. from ``HeuristicProposer``.
        goal_noise: std (m) of the goal pseudo-observation.
        flex: ``(S,)`` flexibility scales; log_flex_prior ``(S,)``.
        log_intent_prior: optional ``(..., n, I)`` log-prior of each goal,
            added to the history likelihood.
        track_noise: weight of the agents' own noise estimate (``ped_noise_var``).
        noise: ``(..., n, m)`` that ``ped_noise_var`` when the caller has it
            already (``None``: computed here from ``track_noise``).
        k_all: the kernel matrix of ``ped_bases_times`` of ``m`` when the caller
            has it (``posterior.gp_kernel_all``; it depends on no scene).
        cov_scale: optional ``(..., n)`` factor of each pedestrian's covariances
            (``speed_flex_factor``; ``None``: 1).

    Returns:
        ``Bases`` with ``(..., n, K, T, 2)`` means, ``K = I * S``; the weight of
        intention ``i`` is ``log p(history | goal_i) + log_intent_prior_i``.
    """
    dtype = history.dtype
    dev = history.device
    m = history.shape[-2]
    ref = last_observed(history, mask)  # shape: (..., n, 2)
    centred = history - ref.unsqueeze(-2)
    n_int = goals.shape[-2]
    lead = list(mask.shape[:-1])  # (..., n)
    # the intentions of one pedestrian share times, noises and mask: one factor per pedestrian
    # shape: (C,), C = m + 1; (T,) (given the kernel matrix, unused)
    t_cond, t_fut = ped_bases_times(m, horizon, dt, dtype, dev) if k_all is None else (history, history)
    y_cond = torch.cat(((goals - ref.unsqueeze(-2)).unsqueeze(-2),
                        centred.unsqueeze(-3).expand(lead + [n_int, m, 2])), -2)  # shape: (..., n, I, C, 2)
    goal_var = torch.full(lead + [1], goal_noise * goal_noise, dtype=dtype, device=dev)
    obs_noise = ped_noise_var(hyper, history, mask, track_noise) if noise is None else noise
    n_cond = torch.cat((goal_var, obs_noise), -1)  # shape: (..., n, C)
    c_mask = torch.cat((torch.ones(lead + [1], dtype=torch.bool, device=dev), mask), -1)
    weighted = torch.arange(m + 1, device=dev) > 0  # the history: log p(history | goal)
    mean, cov, loglik = gp_condition_shared(hyper, t_cond, y_cond, n_cond, c_mask, weighted, t_fut, traceable, True,
                                            k_all)
    mean = mean + ref.unsqueeze(-2).unsqueeze(-2)  # shape: (..., n, I, T, 2); cov (..., n, T, T)
    if log_intent_prior is not None:
        loglik = loglik + log_intent_prior
    if cov_scale is not None:
        cov = cov * as_dtype(cov_scale, dtype).unsqueeze(-1).unsqueeze(-1)
    return expand_flexibility_shared(mean, cov.unsqueeze(-3), loglik, flex, log_flex_prior)


def has_goal_direction(dist: torch.Tensor) -> torch.Tensor:
    """Where a robot ``dist`` (m) from its goal has a direction to it (``dist > 1e-6``;
    closer, ``goal_frame`` gives zero vectors): a bool tensor of ``dist``'s shape."""
    return dist > 1e-6


def goal_frame(history: torch.Tensor, goal: torch.Tensor
               ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The robot's position now ``(..., 2)``, its distance to the goal ``(...)``,
    the unit vector to the goal and its left normal ``(..., 2)`` each (zeros at
    the goal: ``has_goal_direction`` false). Finite gradients everywhere (``safe_norm``)."""
    cur = history[..., -1, :]
    to_goal = goal - cur
    dist = safe_norm(to_goal)
    unit = to_goal / dist.clamp_min(eps(history.dtype) ** 0.5).unsqueeze(-1)
    unit = torch.where(has_goal_direction(dist).unsqueeze(-1), unit, torch.zeros_like(unit))
    perp = torch.stack((-unit[..., 1], unit[..., 0]), -1)
    return cur, dist, unit, perp


def robot_bases_hyper(hyper: torch.Tensor, history: torch.Tensor, goal: torch.Tensor, dt: float, horizon: int,
                      max_speed: float, speeds: torch.Tensor, laterals: torch.Tensor, goal_noise: float,
                      via_noise: float, flex: torch.Tensor, log_flex_prior: torch.Tensor,
                      progress_weight: float = 0.0, traceable: bool = False,
                      frame: Optional[Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = None,
                      retime: int = 0, retime_min: float = 1.0) -> Bases:
    """Bases of the robot: its goal through lateral via-points at several speeds.

    Args:
        history: ``(..., m, 2)`` the robot's own past positions (all valid).
        goal: ``(..., 2)``.
        speeds: ``(P,)`` fractions of ``max_speed`` (> 0).
        laterals: ``(Q,)`` lateral offsets (m) of the via-point at mid-course.
        goal_noise, via_noise: std (m) of the target and via pseudo-observations.
        progress_weight: log-prior ``progress_weight * speed`` per intention,
            the robot's preference for progress (0: none).
        frame: ``goal_frame(history, goal)`` if already computed.
        retime: 0: the target is reached at ``reach / v`` whatever the
            detour (a wide via-point then needs more than ``v``, and more than
            ``max_speed``). ``r >= 1``: each intention is timed for its own
            route (``retimed_robot_bases``): the target at ``path / v`` (the
            length of the polyline now -> via -> target), then ``r`` passes
            stretching that time by the mean's peak step speed over
            ``max_speed``, so that the mean the robot executes keeps within
            its speed limit, from its current velocity.
        retime_min: with ``retime``, the smallest factor of a pass (1: a time
            is only ever stretched; ``< 1``: a mean whose peak step speed falls
            short of ``v``, as one slowing into a near target does, is also
            shortened by ``peak / v``, down to this factor).

    Returns:
        ``Bases`` with ``(..., L, T, 2)`` means, ``L = P * Q * S``, intention
        index ``p * Q + q``.
    """
    dtype = history.dtype
    dev = history.device
    m = history.shape[-2]
    if frame is None:
        frame = goal_frame(history, goal)
    cur, dist, unit, perp = frame
    t_hist = history_times(m, dt, dtype, dev)
    t_fut = future_times(m, horizon, dt, dtype, dev)
    t_now = t_hist[-1]
    n_p = speeds.shape[0]
    n_q = laterals.shape[0]
    v = as_dtype(speeds, dtype) * max_speed  # shape: (P,)
    span = horizon * dt
    reach = torch.minimum(dist.unsqueeze(-1), v * span)  # shape: (..., P)
    t_hit = t_now + (reach / v).clamp_min(dt)  # shape: (..., P)
    target = cur.unsqueeze(-2) + unit.unsqueeze(-2) * reach.unsqueeze(-1)  # shape: (..., P, 2)
    # via-point halfway (in time and along the line), offset sideways
    lat = as_dtype(laterals, dtype)
    via = (cur.unsqueeze(-2) + 0.5 * unit.unsqueeze(-2) * reach.unsqueeze(-1)).unsqueeze(-2) \
        + perp.unsqueeze(-2).unsqueeze(-2) * lat.view(n_q, 1)  # shape: (..., P, Q, 2)
    t_via = t_now + 0.5 * (t_hit - t_now)  # shape: (..., P)
    batch = list(cur.shape[:-1])
    if retime > 0:
        return retimed_robot_bases(hyper, history, cur, dist, reach, target, via, t_hist, t_fut, v, lat, max_speed,
                                   dt, goal_noise, via_noise, flex, log_flex_prior,
                                   progress_weight * as_dtype(speeds, dtype), retime, traceable, retime_min)
    # conditioning order: history, target at t_hit, target held at the horizon, via (weighted);
    # the times depend on the speed only: one factor per speed, the laterals its right-hand sides
    centred = (history - cur.unsqueeze(-2)).unsqueeze(-3).unsqueeze(-3).expand(batch + [n_p, n_q, m, 2])
    tgt = (target - cur.unsqueeze(-2)).unsqueeze(-2).unsqueeze(-2).expand(batch + [n_p, n_q, 1, 2])
    y_cond = torch.cat((centred, tgt, tgt, (via - cur.unsqueeze(-2).unsqueeze(-2)).unsqueeze(-2)),
                       -2)  # shape: (..., P, Q, C, 2), C = m + 3
    t_cond = torch.cat((t_hist.expand(batch + [n_p, m]), t_hit.unsqueeze(-1), t_fut[-1].expand(batch + [n_p, 1]),
                        t_via.unsqueeze(-1)), -1)  # shape: (..., P, C)
    n_cond = torch.cat((as_dtype(hyper[3], dtype).expand([m]),
                        torch.full([2], goal_noise * goal_noise, dtype=dtype, device=dev),
                        torch.full([1], via_noise * via_noise, dtype=dtype, device=dev)), -1)  # shape: (C,)
    weighted = torch.arange(m + 3, device=dev) == m + 2  # the via-point
    mean, cov, loglik = gp_condition_shared(hyper, t_cond, y_cond, n_cond, None, weighted, t_fut, traceable)
    mean = mean + cur.unsqueeze(-2).unsqueeze(-2).unsqueeze(-2)  # shape: (..., P, Q, T, 2); cov (..., P, T, T)
    loglik = loglik + progress_weight * as_dtype(speeds, dtype).view(n_p, 1)
    i = n_p * n_q
    return expand_flexibility_shared(mean.reshape(batch + [i, horizon, 2]), cov, loglik.reshape(batch + [i]), flex,
                                     log_flex_prior)


def retimed_robot_bases(hyper: torch.Tensor, history: torch.Tensor, cur: torch.Tensor, dist: torch.Tensor,
                        reach: torch.Tensor, target: torch.Tensor, via: torch.Tensor, t_hist: torch.Tensor, t_fut: torch.Tensor,
                        v: torch.Tensor, lat: torch.Tensor, max_speed: float, dt: float, goal_noise: float,
                        via_noise: float, flex: torch.Tensor, log_flex_prior: torch.Tensor,
                        log_progress: torch.Tensor, passes: int, traceable: bool,
                        retime_min: float = 1.0) -> Bases:
    """The robot's bases timed for their own routes (``robot_bases_hyper`` with ``retime``).

    ``reach (..., P)`` (m) and ``target (..., P, 2)``, ``via (..., P, Q, 2)`` (world frame), ``v (P,)``
    the speeds (m/s), ``lat (Q,)``, ``log_progress (P,)`` the progress prior.
    Intention ``(p, q)`` is conditioned on its history, the target at
    ``t_hit``, held from ``max(t_hit, end of the horizon)``, and the via-point
    at the middle of the way, ``t_now + (t_hit - t_now) / 2`` (weighted).
    ``t_hit - t_now`` starts at ``path / v`` with ``path = 2 sqrt((reach / 2)^2
    + lat^2)`` (at least one step) and is multiplied ``passes`` times by
    ``clamp(peak / max_speed, 1, 4)``, ``peak`` the largest step speed of the
    mean over the horizon (from the position now): one factor per
    intention, the times now depending on the lateral too. ``retime_min < 1``
    also shortens a time whose mean peaks below ``v``: the factor is then
    ``clamp(peak / v, retime_min, 1)``.

    With ``retime_min < 1`` the conditioning and the passes run in float64
    whatever the inputs' dtype (the bases are returned in it): a pass feeds
    the mean of the pass before into its times, and the shortening lets that
    feedback act on every basis; in float32 the rounding of the solve (up to
    6 cm against float64 at ``test_retime``'s scenes) then reaches the times,
    so that two scenes one float32 ulp apart (one in a map-scale frame) would
    time, and plan, differently by ~1e-5 m/s (``test_local_frame``). The
    stretch-only re-timing (``retime_min`` 1) keeps the inputs' dtype (its
    factor is exactly 1 wherever the mean keeps within ``max_speed``).
    """
    out_dtype = history.dtype
    dtype = torch.float64 if retime_min < 1.0 else out_dtype
    dev = history.device
    hyper = as_dtype(hyper, dtype)
    history = as_dtype(history, dtype)
    cur = as_dtype(cur, dtype)
    dist = as_dtype(dist, dtype)
    reach = as_dtype(reach, dtype)
    target = as_dtype(target, dtype)
    via = as_dtype(via, dtype)
    t_hist = as_dtype(t_hist, dtype)
    t_fut = as_dtype(t_fut, dtype)
    v = as_dtype(v, dtype)
    lat = as_dtype(lat, dtype)
    m = history.shape[-2]
    n_p = v.shape[0]
    n_q = lat.shape[0]
    horizon = t_fut.shape[0]
    batch = list(cur.shape[:-1])
    t_now = t_hist[-1]
    # at the goal the frame has no lateral direction: the route is the (zero) reach
    on = has_goal_direction(dist).to(dtype).unsqueeze(-1).unsqueeze(-1)  # shape: (..., 1, 1)
    legs = torch.stack((0.5 * reach.unsqueeze(-1).expand(batch + [n_p, n_q]), lat * on.expand(batch + [n_p, n_q])),
                       -1)
    path = 2.0 * safe_norm(legs)  # shape: (..., P, Q)
    span = (path / v.view(n_p, 1)).clamp_min(dt)  # shape: (..., P, Q): t_hit - t_now
    centred = (history - cur.unsqueeze(-2)).unsqueeze(-3).unsqueeze(-3).expand(batch + [n_p, n_q, m, 2])
    tgt = (target - cur.unsqueeze(-2)).unsqueeze(-2).unsqueeze(-2).expand(batch + [n_p, n_q, 1, 2])
    y_cond = torch.cat((centred, tgt, tgt, (via - cur.unsqueeze(-2).unsqueeze(-2)).unsqueeze(-2)),
                       -2).unsqueeze(-3)  # shape: (..., P, Q, 1, C, 2), C = m + 3
    n_cond = torch.cat((as_dtype(hyper[3], dtype).expand([m]),
                        torch.full([2], goal_noise * goal_noise, dtype=dtype, device=dev),
                        torch.full([1], via_noise * via_noise, dtype=dtype, device=dev)), -1)  # shape: (C,)
    weighted = torch.arange(m + 3, device=dev) == m + 2  # the via-point
    t_h = t_hist.expand(batch + [n_p, n_q, m])
    zero = torch.zeros(batch + [n_p, n_q, 1, 2], dtype=dtype, device=dev)
    mean = zero
    cov = zero
    loglik = zero
    for it in range(passes + 1):
        t_hit = t_now + span
        t_cond = torch.cat((t_h, t_hit.unsqueeze(-1), torch.maximum(t_hit, t_fut[-1]).unsqueeze(-1),
                            (t_now + 0.5 * span).unsqueeze(-1)), -1)  # shape: (..., P, Q, C)
        last = it == passes  # (the passes before only time the route: their means, no covariance or weight)
        mean, cov, loglik = gp_condition_shared(hyper, t_cond, y_cond, n_cond, None, weighted if last else None,
                                                t_fut, traceable, last)
        if it < passes:
            steps = torch.cat((zero, mean.squeeze(-3)), -2)  # shape: (..., P, Q, T + 1, 2), from the position now
            peak = safe_norm(steps[..., 1:, :] - steps[..., :-1, :]).amax(-1) / dt  # shape: (..., P, Q)
            factor = (peak / max_speed).clamp(1.0, 4.0)
            if retime_min < 1.0:
                factor = factor * (peak / v.view(n_p, 1)).clamp(retime_min, 1.0)
            span = span * factor
    mean = as_dtype(mean.squeeze(-3) + cur.unsqueeze(-2).unsqueeze(-2).unsqueeze(-2), out_dtype)  # (..., P, Q, T, 2)
    loglik = as_dtype(loglik.squeeze(-1), out_dtype) + log_progress.view(n_p, 1)  # shape: (..., P, Q)
    cov = as_dtype(cov, out_dtype)
    i = n_p * n_q
    return expand_flexibility_shared(mean.reshape(batch + [i, horizon, 2]), cov.reshape(batch + [i, horizon, horizon]),
                                     loglik.reshape(batch + [i]), flex, log_flex_prior)


def constant_velocity_estimate(kernel: TimeKernel, history: torch.Tensor, mask: torch.Tensor, dt: float,
                               horizon: int) -> Tuple[torch.Tensor, torch.Tensor]:
    """See ``constant_velocity_estimate_hyper``."""
    return constant_velocity_estimate_hyper(kernel.hyper(), history, mask, dt, horizon)


def pedestrian_bases(kernel: TimeKernel, history: torch.Tensor, mask: torch.Tensor, dt: float, horizon: int,
                     goals: torch.Tensor, goal_noise: float, flex: torch.Tensor, log_flex_prior: torch.Tensor,
                     log_intent_prior: Optional[torch.Tensor] = None) -> Bases:
    """See ``pedestrian_bases_hyper``."""
    return pedestrian_bases_hyper(kernel.hyper(), history, mask, dt, horizon, goals, goal_noise, flex,
                                  log_flex_prior, log_intent_prior)


def robot_bases(kernel: TimeKernel, history: torch.Tensor, goal: torch.Tensor, dt: float, horizon: int,
                max_speed: float, speeds: torch.Tensor, laterals: torch.Tensor, goal_noise: float,
                via_noise: float, flex: torch.Tensor, log_flex_prior: torch.Tensor,
                progress_weight: float = 0.0, retime: int = 0) -> Bases:
    """See ``robot_bases_hyper``."""
    return robot_bases_hyper(kernel.hyper(), history, goal, dt, horizon, max_speed, speeds, laterals, goal_noise,
                             via_noise, flex, log_flex_prior, progress_weight, retime=retime)
