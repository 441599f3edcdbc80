"""Learning the sIGP priors (SIGP.md section 7): plain ``nn.Module`` s, no Lightning.

* ``LearnedProposer``: maps each pedestrian's normalised history (and,
  optionally, its neighbours' current positions and velocities) to ``I`` goal
  proposals with log-priors. Drop-in replacement of ``HeuristicProposer``
  (same ``forward``); initialised to a fan of goals around the
  constant-velocity endpoint, so that an untrained one behaves like the
  heuristic fan.
* ``joint_terms`` / ``joint_log_likelihood`` / ``crowd_posterior``: the star
  joint mixture of one robot (the "ego") and a crowd, its exact log-likelihood
  of the true futures and the posterior over each crowd member's bases.
* ``JointNLL``: the training objective on a batch of windows; one agent of
  each window (the ego, index 0 by default) plays the robot conditioned on a
  goal taken from its own track (its position at the last step of the
  window), the others are the crowd (never given their goals).

The likelihood (SIGP.md section 7, star factorisation)::

    p(y_R, y_1..y_n) = (1/Z) sum_l w_l N(y_R; l) prod_i sum_k w_ik Lambda_lik N(y_i; ik)
    Z = sum_l w_l prod_i sum_k w_ik Lambda_lik

``N(y; b)`` is the density of the observed future positions under basis
``b = N(mu_b, I_2 (x) alpha_b K_b)``; unobserved future steps of a crowd
member are marginalised exactly (dropped from its Gaussian), a crowd member
with no observed history has no bases and is left out. The loss is reported in
nats per agent per observed future step (a 2-D position counts as one step).
"""
import math
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import torch
from torch import nn

from .bases import Bases, constant_velocity_estimate_hyper, last_observed, pedestrian_bases_hyper
from .select import logsumexp_star

#: The fan the proposer starts from: speed factors x lateral offsets (in units
#: of the constant-velocity distance), 4 x 5 = 20 goals.
FAN_SPEEDS: Tuple[float, ...] = (0.6, 0.8, 1.0, 1.2)
FAN_LATERALS: Tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Floor (m) of the distance unit of a speed-normalised proposer.
SPEED_FLOOR: float = 0.5


def fan_intents(speeds: Sequence[float] = FAN_SPEEDS,
                laterals: Sequence[float] = FAN_LATERALS) -> Tuple[Tuple[float, float], ...]:
    """The heuristic fan as ``HeuristicProposer`` intents ``(speed_factor, turn_angle)``.

    A goal at ``speed * (1, lateral)`` (constant-velocity frame, in units of the
    constant-velocity distance) is the endpoint scaled by
    ``speed * sqrt(1 + lateral^2)`` and turned by ``atan(lateral)``.
    """
    return tuple((float(s * math.sqrt(1.0 + q * q)), float(math.atan(q))) for s in speeds for q in laterals)


def _fan_offsets(num_intents: int) -> torch.Tensor:
    """``(I, 2)`` initial goals in the constant-velocity frame (units of its distance)."""
    fan = [(s, q * s) for s in FAN_SPEEDS for q in FAN_LATERALS]
    if num_intents <= len(fan):
        # spread the chosen ones over the fan: straight ones first
        order = sorted(range(len(fan)), key=lambda j: (abs(fan[j][1]) > 0, abs(fan[j][0] - 1.0), abs(fan[j][1])))
        pick = sorted(order[:num_intents])
        return torch.tensor([fan[j] for j in pick], dtype=torch.float64)
    extra = [(1.0 + 0.1 * (j // 2 + 1) * (1 if j % 2 else -1), 0.0) for j in range(num_intents - len(fan))]
    return torch.tensor(fan + extra, dtype=torch.float64)


def _frame(current: torch.Tensor, endpoint: torch.Tensor, history: torch.Tensor,
           mask: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """Heading unit vector ``(..., 2)`` and constant-velocity distance ``(...)``.

    Heading: towards the constant-velocity endpoint; for (nearly) standing
    agents, the direction of their last observed displacement, else ``+x``.
    """
    d = endpoint - current
    dist = torch.sqrt((d * d).sum(-1) + 1e-12)
    m = history.shape[-2]
    last = last_observed(history, mask)
    if m > 1:
        prev = last_observed(history[..., :-1, :], mask[..., :-1])
        disp = last - prev
        has = mask[..., :-1].any(-1) & mask.any(-1)
        disp = torch.where(has.unsqueeze(-1), disp, torch.zeros_like(disp))
    else:
        disp = torch.zeros_like(last)
    dn = torch.sqrt((disp * disp).sum(-1) + 1e-12)
    x_axis = torch.zeros_like(d)
    x_axis[..., 0] = 1.0
    alt = torch.where((dn > 1e-3).unsqueeze(-1), disp / dn.unsqueeze(-1), x_axis)
    unit = torch.where((dist > 0.05).unsqueeze(-1), d / dist.unsqueeze(-1), alt)
    return unit.detach(), dist


def _rotate_in(v: torch.Tensor, unit: torch.Tensor) -> torch.Tensor:
    """World vectors ``(..., 2)`` into the frame whose x axis is ``unit``."""
    ux, uy = unit[..., 0], unit[..., 1]
    return torch.stack((ux * v[..., 0] + uy * v[..., 1], -uy * v[..., 0] + ux * v[..., 1]), -1)


def _rotate_out(v: torch.Tensor, unit: torch.Tensor) -> torch.Tensor:
    """Frame vectors ``(..., 2)`` back to the world."""
    ux, uy = unit[..., 0], unit[..., 1]
    return torch.stack((ux * v[..., 0] - uy * v[..., 1], uy * v[..., 0] + ux * v[..., 1]), -1)


class LearnedProposer(nn.Module):
    """Intention-proposal network: ``I`` goals and log-priors per pedestrian.

    Each pedestrian's history is expressed in its own frame (origin: the
    GP's estimate of its position now; x axis: towards its constant-velocity
    endpoint), so the network is invariant to translation and rotation. Goal
    ``i`` in that frame is ``dist * (a0_i + a_i) + b_i``: ``a0`` is the
    heuristic fan (speed x lateral, in units of the constant-velocity distance
    ``dist``), ``a_i, b_i`` (metres) and the log-prior logits come from an MLP
    whose output layer starts at (nearly) zero, so an untrained proposer is the fan.

    With ``social=True`` the MLP also reads a pooled summary of the other
    pedestrians of the same scene (their position and velocity relative to the
    agent, in its frame; pedestrians more than ``social_range`` metres away
    are ignored). The robot is not among them (its influence is the sIGP
    interaction term).

    Args:
        num_intents: ``I`` goal proposals per pedestrian.
        hidden: width of the MLP.
        depth: hidden layers of the MLP (>= 1).
        history: number of history steps read (the last ones).
        social: read the neighbours.
        social_hidden: width of the neighbour encoder.
        social_range: neighbour cut-off (m).
        horizon_s: time from now to the goal (s), scales the velocity features.
        speed_normalised: express the agent's own history, its goal offsets
            and the neighbours' velocities in units of its constant-velocity
            distance ``s = sqrt(dist^2 + 0.5^2)`` instead of metres, so that
            the network sees a faster walker (or a recording whose time step
            is longer than labelled, like ETH's) as it sees a slower one;
            goal ``i`` is then ``dist * (a0_i + a_i) + s * b_i``.
    """

    def __init__(self, num_intents: int = 20, hidden: int = 128, depth: int = 2, history: int = 8,
                 social: bool = True, social_hidden: int = 32, social_range: float = 6.0,
                 horizon_s: float = 4.8, speed_normalised: bool = False) -> None:
        super().__init__()
        if num_intents < 1 or hidden < 1 or depth < 1 or history < 1:
            raise ValueError("LearnedProposer: num_intents, hidden, depth and history must be >= 1")
        self.num_intents = int(num_intents)
        self.history = int(history)
        self.social = bool(social)
        self.social_range = float(social_range)
        self.horizon_s = float(horizon_s)
        self.speed_normalised = bool(speed_normalised)
        self.spec_kwargs = {"num_intents": int(num_intents), "hidden": int(hidden), "depth": int(depth),
                            "history": int(history), "social": bool(social), "social_hidden": int(social_hidden),
                            "social_range": float(social_range), "horizon_s": float(horizon_s),
                            "speed_normalised": bool(speed_normalised)}
        n_in = 3 * self.history + 2
        if self.social:
            self.social_net = nn.Sequential(nn.Linear(6, social_hidden), nn.SiLU(),
                                            nn.Linear(social_hidden, social_hidden), nn.SiLU())
            n_in += social_hidden
        layers = []
        width = n_in
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.SiLU()]
            width = hidden
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(hidden, 5 * self.num_intents)
        nn.init.normal_(self.head.weight, std=1e-3)  # ~0, but every weight gets a gradient
        nn.init.zeros_(self.head.bias)
        self._fan = _fan_offsets(self.num_intents)  # float64 constant, cast per call
        #: The straight-ahead member of the fan (the constant-velocity goal
        #: before training): ``JointNLL(anchor_weight=...)`` fits its goal by
        #: regression, so that one intention is the best single guess.
        self.anchor_index = int(((self._fan - torch.tensor([1.0, 0.0], dtype=torch.float64)) ** 2).sum(-1).argmin())
        #: Runtime switch (not saved): the anchor goal is returned detached, so
        #: that a loss sees it as a constant (``JointNLL(detach_anchor=True)``).
        self.detach_anchor = False

    def spec(self) -> Dict[str, object]:
        """Plain description (for checkpoints): ``{"name": "learned", "kwargs": {...}}``."""
        return {"name": "learned", "kwargs": dict(self.spec_kwargs)}

    def features(self, history: torch.Tensor, mask: torch.Tensor, current: torch.Tensor,
                 endpoint: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """MLP input ``(..., n, F)``, heading ``(..., n, 2)`` and distance ``(..., n)``."""
        m = self.history
        if history.shape[-2] < m:  # pad at the front (unobserved)
            pad = m - history.shape[-2]
            history = torch.cat((history.new_zeros(history.shape[:-2] + (pad, 2)), history), -2)
            mask = torch.cat((mask.new_zeros(mask.shape[:-1] + (pad,)), mask), -1)
        history = history[..., -m:, :]
        mask = mask[..., -m:]
        unit, dist = _frame(current, endpoint, history, mask)
        local = _rotate_in(history - current.unsqueeze(-2), unit.unsqueeze(-2))  # shape: (..., n, m, 2)
        maskf = mask.to(local.dtype)
        if self.speed_normalised:
            scale = self._scale(dist)
            local = local * maskf.unsqueeze(-1) / scale.unsqueeze(-1).unsqueeze(-1)
            speed_feat = 0.5 / scale  # SPEED_FLOOR
        else:
            scale = None
            local = local * maskf.unsqueeze(-1) / 2.0
            speed_feat = dist / 4.0
        feats = [local.flatten(-2), maskf, speed_feat.unsqueeze(-1), mask.any(-1, keepdim=True).to(local.dtype)]
        if self.social:
            feats.append(self._social(current, endpoint, mask, unit, scale))
        return torch.cat(feats, -1), unit, dist

    @staticmethod
    def _scale(dist: torch.Tensor) -> torch.Tensor:
        floor = 0.5  # = SPEED_FLOOR (TorchScript cannot read float globals)
        return torch.sqrt(dist * dist + floor * floor)

    def _social(self, current: torch.Tensor, endpoint: torch.Tensor, mask: torch.Tensor,
                unit: torch.Tensor, scale: Optional[torch.Tensor] = None) -> torch.Tensor:
        disp = endpoint - current  # shape: (..., n, 2) constant-velocity displacement over the horizon
        rel_p = current.unsqueeze(-3) - current.unsqueeze(-2)  # shape: (..., n, n, 2) [i, j] = j - i
        rel_d = disp.unsqueeze(-3) - disp.unsqueeze(-2)
        if scale is None:
            rel_v = rel_d / self.horizon_s  # m/s
        else:  # row i: in units of agent i's own (floored) distance
            rel_v = rel_d / scale.unsqueeze(-1).unsqueeze(-1)
        u = unit.unsqueeze(-2)
        p = _rotate_in(rel_p, u)
        v = _rotate_in(rel_v, u)
        dist = torch.sqrt((p * p).sum(-1) + 1e-12)
        n = mask.shape[-2]
        valid = mask.any(-1)
        pair = valid.unsqueeze(-1) & valid.unsqueeze(-2) & ~torch.eye(n, dtype=torch.bool, device=mask.device)
        pair = pair & (dist < self.social_range)
        f = torch.cat((p / 4.0, v, (dist / 4.0).unsqueeze(-1), torch.exp(-dist).unsqueeze(-1)), -1)
        h = self.social_net(f.to(self.head.weight.dtype))  # shape: (..., n, n, H)
        h = h * pair.unsqueeze(-1).to(h.dtype)
        # One zero row more: the pool is defined for n = 0, and unchanged otherwise
        # (the masked self-pair already contributes a 0 to every row's max).
        h = torch.cat((h, torch.zeros(list(h.shape[:-2]) + [1, h.shape[-1]], dtype=h.dtype, device=h.device)), -2)
        return h.amax(-2).to(current.dtype)  # SiLU >= -0.28, masked entries 0: max-pool

    def forward(self, history: torch.Tensor, mask: torch.Tensor, current: torch.Tensor,
                endpoint: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Goals ``(..., n, I, 2)`` (world frame) and log-priors ``(..., n, I)``."""
        feats, unit, dist = self.features(history, mask, current, endpoint)
        wdt = self.head.weight.dtype
        out = self.head(self.trunk(feats.to(wdt))).to(current.dtype)
        out = out.reshape(out.shape[:-1] + (self.num_intents, 5))
        fan = self._fan.to(device=current.device, dtype=current.dtype)
        if self.speed_normalised:
            offset = self._scale(dist).unsqueeze(-1).unsqueeze(-1) * out[..., 2:4]
        else:
            offset = out[..., 2:4]
        local = dist.unsqueeze(-1).unsqueeze(-1) * (fan + out[..., 0:2]) + offset
        goals = current.unsqueeze(-2) + _rotate_out(local, unit.unsqueeze(-2))
        if self.detach_anchor:
            a = self.anchor_index
            goals = torch.cat((goals[..., :a, :], goals[..., a:a + 1, :].detach(), goals[..., a + 1:, :]), -2)
        log_prior = torch.log_softmax(out[..., 4], -1)
        return goals, log_prior


# --------------------------------------------------------------------- likelihood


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
    current, endpoint = constant_velocity_estimate_hyper(hyper, hist, hmask, cfg.dt, cfg.horizon)
    a = int(planner.proposer.anchor_index)
    goals, log_prior = planner.proposer(hist, hmask, current, endpoint)
    flex = planner.ped_flex()[:1].detach()
    bases = pedestrian_bases_hyper(hyper, hist, hmask, cfg.dt, cfg.horizon, goals[..., a:a + 1, :],
                                   cfg.ped_goal_noise, flex, torch.zeros_like(flex), log_prior[..., a:a + 1])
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
