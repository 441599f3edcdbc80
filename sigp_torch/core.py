"""The planning core: pure, scriptable functions from checked tensors to the plan.

Every path runs these and nothing else: ``SIGPPlanner.plan`` / ``soft_plan``
(eager, differentiable), the TorchScript and ``torch.export`` modules of
``export.py`` (which hold a ``PlannerParams`` as buffers) and the training
terms of ``learn.py``. Inputs have one leading batch dim ``B`` and are the
output of ``validate.check_tensors`` (masked entries zeroed).

Data flow (one call each, the proposer called in between by the owner of the
proposer module, since TorchScript cannot pass a module to a function)::

    ph, pm, noise, valid, current, endpoint = pedestrian_inputs(p, s, ph, pm)
    goals, log_prior = proposer(ph, pm, current, endpoint)
    terms = joint_terms(p, s, rh, rg, ph, pm, noise, valid, goals, log_prior, current, endpoint, True, True)
    vel, mean, var, l, k, score, log_z, feasible, risk = select_plan(s, rh, terms, generator)

``PlannerParams`` holds every learned or tabulated tensor (differentiable when
built by ``SIGPPlanner.params()``); ``PlanSettings`` every scalar of the
configuration (``settings_from_config``).
"""
from typing import NamedTuple, Optional, Tuple

import torch

from .bases import Bases, constant_velocity_estimate_hyper, cv_times, observed_speed, ped_bases_times, \
    ped_noise_var, pedestrian_bases_hyper, speed_flex_factor
from .fallback_bases import escape_moves, evasive_factor
from .posterior import gp_kernel_all
from .overlap import _per_step, log_noncollision_small_radius, log_overlap_paper_joint, refine_steps
from .overlap_sparse import sparse_pointwise
from .numerics import as_dtype, eps, logsumexp_dim, safe_norm
from .plan_settings import PlannerParams, PlanSettings, settings_from_config  # noqa: F401 (re-exported)
from .robot_frame import ROBOT_FRAME_FIELDS, robot_bases_all, robot_frame, robot_frame_bases  # noqa: F401
from .select import joint_score, logsumexp_star, marginal_per_robot, select_sampled, star_pick, star_scores


class CoreTerms(NamedTuple):
    """The scored terms of the star joint mixture of ``B`` scenes.

    robot: ``Bases`` ``(B, L + E, ...)`` (the first ``num_regular = L`` are the
    regular bases, the rest the evasive fallbacks, ``E = 0`` in training);
    peds: ``Bases`` ``(B, n, K, ...)``; log_lambda ``(B, L + E, n, K)`` =
    ``beta log Lambda``; log_free ``(B, L + E, n, K, H)``: per-step
    ``log(1 - P(contact))`` over the safety window (``H = 0`` when it is off); valid
    ``(B, n)``: pedestrians with bases.
    """

    robot: Bases
    peds: Bases
    log_lambda: torch.Tensor
    log_free: torch.Tensor
    valid: torch.Tensor
    num_regular: int


# ----------------------------------------------------------------- bases
def fixed_factors(robot_hyper: torch.Tensor, ped_hyper: torch.Tensor, evasive: torch.Tensor, s: PlanSettings
                  ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``PlannerParams``' fixed-time factors for settings ``s`` (histories of
    ``s.robot_history`` and ``s.history`` steps): the evasive moves' and escape
    lines' ``gp_factor`` (empty without evasive moves) and the pedestrian kernel
    matrices of the constant-velocity estimate and of the bases. What a plan
    computes of them is the same; they only spare it the work."""
    dtype = robot_hyper.dtype
    dev = robot_hyper.device
    empty = torch.zeros([0], dtype=dtype, device=dev)
    chol, v, cov = empty, empty, empty
    if evasive.shape[0] > 0:
        moves = as_dtype(evasive, dtype)
        if s.escape_headings > 0:  # as robot_bases_all conditions them: one call
            moves = torch.cat((moves, escape_moves(s.escape_headings, s.escape_velocity, s.horizon, s.dt, dtype,
                                                   dev)[0]))
        chol, v, cov = evasive_factor(robot_hyper, s.robot_history, s.dt, s.horizon, moves, s.robot_goal_noise, dtype)
    t_c, t_p = cv_times(s.history, s.horizon, s.dt, dtype, dev)
    k_cv = gp_kernel_all(ped_hyper, t_c, t_p)
    t_c, t_p = ped_bases_times(s.history, s.horizon, s.dt, dtype, dev)
    return chol, v, cov, k_cv, gp_kernel_all(ped_hyper, t_c, t_p)


def _kernel_of(k: torch.Tensor, size: int) -> Optional[torch.Tensor]:
    """``k`` when it is a ``size x size`` matrix (a fixed-time kernel for this call), else None."""
    if k.dim() == 2 and k.shape[-1] == size:
        return k
    return None


def pedestrian_inputs(p: PlannerParams, s: PlanSettings, ph: torch.Tensor, pm: torch.Tensor
                      ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The last ``history`` steps of ``ph (B, n, m, 2)``, ``pm (B, n, m)``, the noise
    variances of those observations ``noise (B, n, m)`` (``bases.ped_noise_var``: the
    kernel's plus, with ``ped_track_noise > 0``, each agent's own track-noise estimate;
    computed once here, used by the constant-velocity estimate and the bases), the
    observed pedestrians ``valid (B, n)`` and the constant-velocity position now
    and at the horizon ``(B, n, 2)`` each (the proposer's inputs)."""
    m = min(s.history, ph.shape[-2])
    ph = ph[..., ph.shape[-2] - m:, :]
    pm = pm[..., pm.shape[-1] - m:]
    valid = pm.any(-1)  # shape: (B, n)
    noise = ped_noise_var(p.ped_hyper, ph, pm, s.ped_track_noise)
    current, endpoint = constant_velocity_estimate_hyper(p.ped_hyper, ph, pm, s.dt, s.horizon, s.traceable,
                                                         s.ped_track_noise, noise, _kernel_of(p.ped_k_cv, m + 2))
    return ph, pm, noise, valid, current, endpoint


def ped_speed_scale(p: PlannerParams, s: PlanSettings, current: torch.Tensor, endpoint: torch.Tensor
                    ) -> Optional[torch.Tensor]:
    """Each pedestrian's covariance factor ``(B, n)`` of the speed-dependent flexibility
    (``bases.speed_flex_factor`` of the speed of ``pedestrian_inputs``' constant-velocity
    estimate), or ``None`` when it is off (``p.ped_speed_offset`` empty)."""
    if p.ped_speed_offset.shape[0] == 0:
        return None
    speed = observed_speed(current, endpoint, s.horizon, s.dt)
    return speed_flex_factor(speed, as_dtype(p.ped_speed_offset, speed.dtype), s.ped_speed_ref)


def pedestrian_bases(p: PlannerParams, s: PlanSettings, ph: torch.Tensor, pm: torch.Tensor, noise: torch.Tensor,
                     goals: torch.Tensor, log_prior: torch.Tensor, current: torch.Tensor, endpoint: torch.Tensor
                     ) -> Bases:
    """Pedestrian bases ``(B, n, K, ...)`` from ``pedestrian_inputs``' history, mask,
    noise and constant-velocity ``current``, ``endpoint (B, n, 2)`` (the speed-dependent
    flexibility, ``ped_speed_scale``) and the proposer's ``goals (B, n, I, 2)`` and
    ``log_prior (B, n, I)``."""
    k_all = _kernel_of(p.ped_k_bases, ph.shape[-2] + 1 + s.horizon)
    return pedestrian_bases_hyper(p.ped_hyper, ph, pm, s.dt, s.horizon, goals, s.ped_goal_noise, p.ped_flex,
                                  p.ped_log_flex_prior, log_prior, s.traceable, s.ped_track_noise, noise, k_all,
                                  ped_speed_scale(p, s, current, endpoint))


# --------------------------------------------------------------- overlap
def _pointwise_sparse(p: PlannerParams, s: PlanSettings, robot: Bases, peds: Bases, valid: torch.Tensor,
                      steps: int, window: int, contact_distance: float,
                      velocity_std: float = 0.0, rho_extra: Optional[torch.Tensor] = None
                      ) -> Tuple[torch.Tensor, torch.Tensor]:
    """``sum_tau log(1 - P_tau)`` ``(B, L, n, K)`` over the first ``steps``
    refined steps and the per-step values of the first ``window`` of them
    ``(B, L, n, K, H)``, contact within ``contact_distance``, sparse
    (``overlap_sparse.sparse_pointwise``: only the steps within reach are evaluated,
    found coarse to fine; gaps once per pair of intentions, the flexibility
    scales sharing a mean). ``velocity_std > 0`` raises each pedestrian basis's
    variance ``t`` s ahead by ``(velocity_std t)^2`` (refined step ``j`` is
    ``t = dt (1 + j / substeps)``). ``rho_extra (B, n)``: each person's addition to
    ``contact_distance`` (``radius_extra``), or None."""
    r_mean, r_var = refine_steps(robot.mean, robot.var, s.overlap_substeps)
    p_mean, p_var = refine_steps(peds.mean, peds.var, s.overlap_substeps)
    if velocity_std > 0.0:
        j = torch.arange(p_var.shape[-1], dtype=p_var.dtype, device=p_var.device)
        t = s.dt * (1.0 + j / s.overlap_substeps)  # shape: (T',)
        p_var = p_var + (velocity_std * t) ** 2
    table: Optional[torch.Tensor] = None
    if s.pointwise_method == "table":
        table = p.table
    return sparse_pointwise(r_mean, r_var, p_mean, p_var, valid, p.robot_flex.shape[0], p.ped_flex.shape[0],
                            contact_distance, s.pointwise_method, table, steps, window, rho_extra)


def separate_risk(s: PlanSettings) -> bool:
    """Whether the chance constraint's window needs its own pass (its contact
    distance or pedestrian variance differ from the overlap's)."""
    return s.risk_velocity_std > 0.0 or abs(s.risk_contact_distance - s.contact_distance) > 1e-12


def radius_extra(s: PlanSettings, radius: Optional[torch.Tensor], valid: torch.Tensor) -> Optional[torch.Tensor]:
    """Each person's addition to every contact distance ``(B, n)``: their own
    radius ``radius (B, n)`` (metres, checked: ``validate.check_radius``) minus
    the configured ``ped_radius`` the contact distances were built with, 0 for
    pedestrians not ``valid``; None without radii (everybody ``ped_radius``)."""
    if radius is None:
        return None
    return torch.where(valid, radius - s.ped_radius, torch.zeros_like(radius))


def risk_window(p: PlannerParams, s: PlanSettings, robot: Bases, peds: Bases, valid: torch.Tensor,
                window: int, rho_extra: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Per-step ``log(1 - P(contact))`` ``(B, L, n, K, H)`` of the first ``window``
    refined steps for the chance constraint: contact within
    ``risk_contact_distance``, pedestrian variances raised by ``risk_velocity_std``."""
    return _pointwise_sparse(p, s, robot, peds, valid, window, window, s.risk_contact_distance,
                             s.risk_velocity_std, rho_extra)[1]


def _pair_means(robot: Bases, peds: Bases) -> Tuple[torch.Tensor, torch.Tensor]:
    return robot.mean.unsqueeze(2).unsqueeze(2), peds.mean.unsqueeze(1)  # (B, L, 1, 1, T, 2), (B, 1, n, K, T, 2)


def robot_crowd_overlap(p: PlannerParams, s: PlanSettings, robot: Bases, peds: Bases, valid: torch.Tensor,
                        risk_steps: int, rho_extra: Optional[torch.Tensor] = None
                        ) -> Tuple[torch.Tensor, torch.Tensor]:
    """``log Lambda`` ``(B, L, n, K)`` of every robot and pedestrian basis (0 for
    pedestrians not ``valid``) and the per-step ``log(1 - P(contact))`` of the
    first ``risk_steps`` steps ``(B, L, n, K, H)`` (``H = (risk_steps - 1)
    substeps + 1``, or 0; for overlap modes other than ``"pointwise"`` computed
    by the pointwise method, which the others do not have per step). ``rho_extra
    (B, n)``: each person's addition to the contact distances (``radius_extra``;
    ``"paper-joint"`` has no contact distance: there it reaches the window only)."""
    h = 0 if risk_steps <= 0 else (risk_steps - 1) * s.overlap_substeps + 1
    if s.overlap == "pointwise":
        if h > 0 and separate_risk(s):
            lam = _pointwise_sparse(p, s, robot, peds, valid, robot.mean.shape[-2] * s.overlap_substeps, 0,
                                    s.contact_distance, 0.0, rho_extra)[0]
            return lam, risk_window(p, s, robot, peds, valid, h, rho_extra)
        return _pointwise_sparse(p, s, robot, peds, valid, robot.mean.shape[-2] * s.overlap_substeps, h,
                                 s.contact_distance, 0.0, rho_extra)
    vmask = valid.unsqueeze(1).unsqueeze(-1).to(robot.mean.dtype)  # shape: (B, 1, n, 1)
    rm, pmn = _pair_means(robot, peds)
    if s.overlap == "paper-joint":
        lam = log_overlap_paper_joint(rm, robot.cov.unsqueeze(2).unsqueeze(2), pmn, peds.cov.unsqueeze(1),
                                      s.traceable)
    elif s.overlap == "small-radius":
        r_mean, r_var = refine_steps(robot.mean, robot.var, s.overlap_substeps)
        p_mean, p_var = refine_steps(peds.mean, peds.var, s.overlap_substeps)
        gap = safe_norm(r_mean.unsqueeze(2).unsqueeze(2) - p_mean.unsqueeze(1))
        var = r_var.unsqueeze(2).unsqueeze(2) + p_var.unsqueeze(1)
        extra: Optional[torch.Tensor] = None
        if rho_extra is not None:
            extra = rho_extra.unsqueeze(1).unsqueeze(-1).unsqueeze(-1)  # shape: (B, 1, n, 1, 1)
        lam = log_noncollision_small_radius(gap, var, s.contact_distance, extra).sum(-1)
    else:
        raise ValueError("unknown overlap mode '" + s.overlap + "'")
    if h > 0:  # the other modes have no per-step values of their own: the window is always its own pass
        contact = risk_window(p, s, robot, peds, valid, h, rho_extra)
    else:
        contact = torch.zeros(list(lam.shape) + [0], dtype=lam.dtype, device=lam.device)
    return lam * vmask, contact


def crowd_crowd_overlap(p: PlannerParams, s: PlanSettings, peds: Bases, rho_extra: Optional[torch.Tensor] = None
                        ) -> torch.Tensor:
    """Pedestrian-pedestrian ``log Lambda`` ``(B, n, K, n, K)`` (symmetric, dense;
    for the ``"full"`` selection); ``rho_extra (B, n)`` (``radius_extra``): the
    contact distance of people ``i, j`` is ``ped_contact_distance + extra_i + extra_j``."""
    if s.overlap == "paper-joint":
        return log_overlap_paper_joint(peds.mean.unsqueeze(-3).unsqueeze(-3), peds.cov.unsqueeze(-3).unsqueeze(-3),
                                       peds.mean.unsqueeze(-5).unsqueeze(-5), peds.cov.unsqueeze(-5).unsqueeze(-5),
                                       s.traceable)
    f_mean, f_var = refine_steps(peds.mean, peds.var, s.overlap_substeps)
    gap = safe_norm(f_mean.unsqueeze(-3).unsqueeze(-3) - f_mean.unsqueeze(-5).unsqueeze(-5))
    var = f_var.unsqueeze(-2).unsqueeze(-2) + f_var.unsqueeze(-4).unsqueeze(-4)
    rho = s.ped_contact_distance
    extra: Optional[torch.Tensor] = None
    if rho_extra is not None:
        bsz = rho_extra.shape[0]
        n = rho_extra.shape[1]
        extra = rho_extra.reshape(bsz, n, 1, 1, 1, 1) + rho_extra.reshape(bsz, 1, 1, n, 1, 1)
    if s.overlap == "small-radius":
        return log_noncollision_small_radius(gap, var, rho, extra).sum(-1)
    inv = 1.0 / torch.sqrt(var.clamp_min(eps(var.dtype)))
    table: Optional[torch.Tensor] = None
    if s.pointwise_method == "table":
        table = p.table
    rho_t = inv * rho if extra is None else inv * (extra + rho)
    return _per_step(gap * inv, rho_t, s.pointwise_method, table).sum(-1)


def joint_terms(p: PlannerParams, s: PlanSettings, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor,
                pm: torch.Tensor, noise: torch.Tensor, valid: torch.Tensor, goals: torch.Tensor,
                log_prior: torch.Tensor, current: torch.Tensor, endpoint: torch.Tensor, with_evasive: bool,
                interaction: bool, rho_extra: Optional[torch.Tensor] = None) -> CoreTerms:
    """Robot bases, pedestrian bases (``pedestrian_inputs``' ``ph``, ``pm``, ``noise``,
    ``current``, ``endpoint``;
    from the proposer's ``goals (B, n, I, 2)``
    and ``log_prior (B, n, I)``), ``beta log Lambda`` and the contact
    probabilities of the safety window; ``interaction=False`` gives zeros.
    With ``horizon_risk_weight = gamma > 0`` the robot's log-weights gain
    ``gamma sum_i log sum_k w_ik Lambda_lik`` (unweighted ``Lambda``, the prior
    weights: ``select.marginal_per_robot``), so every selection, the soft plan and
    training see the same reweighted robot prior. ``rho_extra (B, n)``: each person's
    addition to the contact distances (``radius_extra``), or None."""
    robot = robot_bases_all(p, s, rh, rg, with_evasive)
    peds = pedestrian_bases(p, s, ph, pm, noise, goals, log_prior, current, endpoint)
    num_regular = p.robot_speeds.shape[0] * p.robot_laterals.shape[0] * p.robot_flex.shape[0]
    if interaction:
        lam, contact = robot_crowd_overlap(p, s, robot, peds, valid, s.safety_steps, rho_extra)
        if s.horizon_risk_weight > 0.0:
            robot = Bases(robot.mean, robot.cov, robot.var,
                          robot.log_w + s.horizon_risk_weight
                          * marginal_per_robot(peds.log_w.unsqueeze(1) + lam, valid),
                          robot.intent_loglik)
        lam = s.interaction_weight * lam
    else:
        shape = [robot.mean.shape[0], robot.mean.shape[1], peds.mean.shape[1], peds.mean.shape[2]]
        lam = torch.zeros(shape, dtype=robot.mean.dtype, device=robot.mean.device)
        contact = torch.zeros(shape + [0], dtype=robot.mean.dtype, device=robot.mean.device)
    return CoreTerms(robot, peds, lam, contact, valid, num_regular)


# -------------------------------------------------------------- selection
def window_log_free(s: PlanSettings, terms: CoreTerms) -> torch.Tensor:
    """``log P(no contact with anybody at step tau)`` ``(B, L + E, H)`` of each
    robot basis over the safety window: ``sum_i log sum_k w_ik (1 - P_lik(tau))``
    (people independent given the robot basis), computed in log space so that
    it does not saturate where contact is near-certain. ``w``: the prior
    weights (``risk_weights="prior"``) or the weights conditioned on the robot
    basis (``"conditional"``: ``w_ik Lambda_lik^beta / sum_k'``).

    With the prior weights, sparse: a (robot basis, pedestrian) pair whose
    window is all 0 (out of reach) has the pedestrian's ``logsumexp_k log w_ik``,
    computed once per pedestrian; only the other pairs are evaluated."""
    lf = terms.log_free
    bsz = lf.shape[0]
    l_all = lf.shape[1]
    n = lf.shape[2]
    k_all = lf.shape[3]
    h = lf.shape[4]
    if h == 0:
        return torch.zeros([bsz, l_all, 0], dtype=lf.dtype, device=lf.device)
    if s.risk_weights == "conditional":
        log_w = torch.log_softmax(terms.peds.log_w.unsqueeze(1) + terms.log_lambda, -1)  # shape: (B, L, n, K)
        per_ped = torch.logsumexp(log_w.unsqueeze(-1) + lf, -2)  # shape: (B, L, n, H)
    else:
        log_w = terms.peds.log_w.unsqueeze(1).unsqueeze(-1)  # shape: (B, 1, n, K, 1)
        # the all-zero rows, as the dense formula computes them (the same reduction layout)
        zero = torch.zeros([h], dtype=lf.dtype, device=lf.device)
        per_ped = torch.logsumexp(log_w + zero, -2).expand(bsz, l_all, n, h).reshape(bsz * l_all * n, h)
        rows_lf = lf.reshape(bsz * l_all * n, k_all * h)
        # rows with a nonzero entry (a NaN counts: it propagates as in the dense formula)
        rows = torch.nonzero(torch.logical_not(rows_lf.amin(-1) >= 0.0)).squeeze(-1)  # shape: (R,)
        w_rows = terms.peds.log_w.reshape(bsz * n, k_all).index_select(0, (rows // (l_all * n)) * n + rows % n)
        lf_rows = rows_lf.index_select(0, rows).reshape(-1, k_all, h)  # shape: (R, K, H)
        per_ped = per_ped.index_copy(0, rows, logsumexp_dim(w_rows.unsqueeze(-1) + lf_rows, -2))
        per_ped = per_ped.reshape(bsz, l_all, n, h)
    per_ped = torch.where(terms.valid.unsqueeze(1).unsqueeze(-1), per_ped, torch.zeros_like(per_ped))
    return per_ped.sum(-2).clamp_max(0.0)


def contact_risk(s: PlanSettings, terms: CoreTerms) -> torch.Tensor:
    """Worst near-term probability of contact with anybody ``(B, L + E)``:
    ``max_tau 1 - prod_i (1 - sum_k w_ik P_lik(tau))`` (``window_log_free``)."""
    lf = terms.log_free
    if lf.shape[-1] == 0:
        return torch.zeros(lf.shape[:2], dtype=lf.dtype, device=lf.device)
    return -torch.expm1(window_log_free(s, terms).amin(-1))


def allowed_bases(s: PlanSettings, terms: CoreTerms, per_robot: torch.Tensor
                  ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Which robot bases the argmax may take ``(B, L + E)``, whether a regular
    basis is feasible ``(B,)`` and each basis's risk ``(B, L + E)``.

    Feasible: a regular basis whose risk is at most ``max_collision_prob``.
    If one is, the allowed set is the feasible regular bases (evasive bases
    are never taken then). If none is, it is the single least risky basis of
    all (evasive ones included): the lowest worst-step risk; among bases
    within 1e-3 of it, the highest log-probability of no contact over the
    whole window (``sum_tau window_log_free``, which still ranks bases where
    the worst step's risk saturates at 1); remaining ties (within 1e-6 nats)
    broken by ``per_robot``.
    """
    total = per_robot.shape[-1]
    regular = torch.arange(total, device=per_robot.device) < terms.num_regular  # shape: (L + E,)
    if s.safety_steps <= 0 or terms.log_free.shape[-1] == 0:
        risk = torch.zeros_like(per_robot)
        feas = regular.unsqueeze(0).expand(risk.shape)
        safety = torch.zeros_like(risk)
    else:
        log_free = window_log_free(s, terms)  # shape: (B, L + E, H)
        risk = -torch.expm1(log_free.amin(-1))  # as contact_risk
        feas = (risk <= s.max_collision_prob) & regular
        safety = log_free.sum(-1)  # shape: (B, L + E)
    any_feas = feas.any(-1)  # shape: (B,)
    low = torch.full_like(per_robot, -1e30)
    least = risk <= risk.amin(-1, keepdim=True) + 1e-3
    safety = torch.where(least, safety, low)
    safest = safety >= safety.amax(-1, keepdim=True) - 1e-6
    fallback = torch.where(safest, per_robot, low).argmax(-1)  # shape: (B,)
    one_hot = torch.arange(total, device=risk.device).unsqueeze(0) == fallback.unsqueeze(-1)
    allowed = torch.where(any_feas.unsqueeze(-1), feas, one_hot)
    return allowed, any_feas, risk


def velocity_of(s: PlanSettings, rh: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
    """First-step velocity of means ``(B, ..., T, 2)`` from ``rh (B, m_r, 2)``,
    scaled down to ``max_speed``: ``(B, ..., 2)``."""
    cur = rh[:, -1]
    for _ in range(mean.dim() - 3):
        cur = cur.unsqueeze(1)
    vel = (mean[..., 0, :] - cur) / s.dt
    speed = safe_norm(vel).unsqueeze(-1)
    return vel * (s.max_speed / speed.clamp_min(s.max_speed))


class FeasibleStar(NamedTuple):
    """The star scores and the chance constraint of ``B`` scenes (``feasible_star``).

    per_robot ``(B, L + E)``: best ``log alpha`` per robot basis (``select.star_scores``);
    best_k ``(B, L + E, n)``: its pedestrian bases; allowed ``(B, L + E)``;
    restricted_log_w ``(B, L + E)``: robot log-weights, ``-1e30`` where not allowed;
    feasible ``(B,)``; risk ``(B, L + E)``.
    """

    per_robot: torch.Tensor
    best_k: torch.Tensor
    allowed: torch.Tensor
    restricted_log_w: torch.Tensor
    feasible: torch.Tensor
    risk: torch.Tensor


def feasible_star(s: PlanSettings, terms: CoreTerms) -> FeasibleStar:
    """Star scores and the robot bases the chance constraint allows (``allowed_bases``),
    computed once for every selection mode."""
    per_robot, best_k = star_scores(terms.robot.log_w, terms.peds.log_w, terms.log_lambda, terms.valid)
    allowed, feasible, risk = allowed_bases(s, terms, per_robot)
    lw = terms.robot.log_w
    return FeasibleStar(per_robot, best_k, allowed, torch.where(allowed, lw, torch.full_like(lw, -1e30)),
                        feasible, risk)


def regular_log_normaliser(terms: CoreTerms) -> torch.Tensor:
    """Log-normaliser ``(B,)`` of the regular robot bases' star mixture."""
    nreg = terms.num_regular
    return logsumexp_star(terms.robot.log_w[:, :nreg], terms.peds.log_w, terms.log_lambda[:, :nreg],
                          terms.valid)[0]


def chosen_basis(s: PlanSettings, rh: torch.Tensor, terms: CoreTerms, l_idx: torch.Tensor
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Velocity ``(B, 2)``, mean ``(B, T, 2)`` and variances ``(B, T)`` of robot basis ``l_idx (B,)``."""
    ar = torch.arange(rh.shape[0], device=rh.device)
    mean = terms.robot.mean[ar, l_idx]  # shape: (B, T, 2)
    return velocity_of(s, rh, mean), mean, terms.robot.var[ar, l_idx]


def select_plan(s: PlanSettings, rh: torch.Tensor, terms: CoreTerms, generator: Optional[torch.Generator]
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor,
                           torch.Tensor, torch.Tensor, torch.Tensor]:
    """The plan of each scene by ``s.selection`` (``"star"`` or ``"sampled"``).

    Returns velocity ``(B, 2)``, robot_mean ``(B, T, 2)``, robot_var ``(B, T)``,
    robot_basis ``(B,)``, ped_bases ``(B, n)``, score ``(B,)`` (``log alpha``
    of the chosen joint basis), log_normaliser ``(B,)`` (of the regular
    bases' star mixture), feasible ``(B,)`` bool and the chosen basis's worst
    near-term contact probability ``(B,)``.
    """
    fs = feasible_star(s, terms)
    if s.selection == "sampled":
        l_idx, k_idx, _ = select_sampled(fs.restricted_log_w, terms.peds.log_w, terms.log_lambda, s.num_samples,
                                         generator, terms.valid)
        score = joint_score(terms.robot.log_w, terms.peds.log_w, terms.log_lambda, l_idx.unsqueeze(-1),
                            k_idx.unsqueeze(-2), terms.valid).squeeze(-1)
    elif s.selection == "star":
        # an allowed basis's restricted score is its true score
        l_idx, k_idx, score = star_pick(torch.where(fs.allowed, fs.per_robot, torch.full_like(fs.per_robot, -1e30)),
                                        fs.best_k, terms.valid)
    else:
        raise ValueError("selection '" + s.selection + "' is not in the core (supported: 'star', 'sampled')")
    vel, mean, var = chosen_basis(s, rh, terms, l_idx)
    risk = torch.gather(fs.risk, 1, l_idx.unsqueeze(-1)).squeeze(-1)
    return vel, mean, var, l_idx, k_idx, score, regular_log_normaliser(terms), fs.feasible, risk


def soft_select(s: PlanSettings, rh: torch.Tensor, terms: CoreTerms, temperature: float
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The differentiable plan: velocity ``(B, 2)`` expected under the tempered
    star posterior over the allowed robot bases,
    ``p_T(l) ~ exp(log w_l / T + sum_i logsumexp_k((log w_ik + log Lambda_lik) / T))``
    (the joint mixture raised to ``1 / T``, pedestrians summed out: ``T = 1`` is
    the star posterior, ``T -> 0`` puts all mass on ``select_plan``'s basis),
    its log-normaliser ``(B,)`` and ``log p_T (B, L + E)``."""
    inv_t = 1.0 / temperature
    t = (terms.peds.log_w.unsqueeze(1) + terms.log_lambda) * inv_t  # shape: (B, L + E, n, K)
    logits = terms.robot.log_w * inv_t + marginal_per_robot(t, terms.valid)  # shape: (B, L + E)
    logits = torch.where(feasible_star(s, terms).allowed, logits, torch.full_like(logits, -1e30))
    log_norm = torch.logsumexp(logits, -1)
    log_p = logits - log_norm.unsqueeze(-1)
    vel = velocity_of(s, rh, terms.robot.mean)  # shape: (B, L + E, 2)
    return (torch.exp(log_p).unsqueeze(-1) * vel).sum(-2), log_norm, log_p
