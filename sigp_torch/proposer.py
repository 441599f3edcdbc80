"""The learned intention proposer (SIGP.md section 7): pedestrians' goals with log-priors.

``LearnedProposer`` maps each pedestrian's normalised history (and,
optionally, its neighbours' current positions and velocities) to ``I`` goal
proposals with log-priors. Drop-in replacement of ``HeuristicProposer``
(same ``forward``); initialised to a fan of goals around the
constant-velocity endpoint, so that an untrained one behaves like the
heuristic fan (``fan_intents``).
"""
import math
from typing import Dict, Optional, Sequence, Tuple

import torch
from torch import nn

from .bases import last_observed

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
        scene_speed: (needs ``speed_normalised``) the one input that still
            carries the agent's absolute speed (``0.5 / s``) is replaced by its
            speed relative to its scene: ``log(s / s_ref)``, ``s_ref`` the
            geometric mean of ``s`` over the scene's observed pedestrians (the
            agent included; 0 for one alone). The proposer is then unchanged
            when every pedestrian of a scene walks ``c`` times faster (far
            above the floor), so a site whose crowd is faster or slower as a
            whole (Grand Central, zara2) looks like the training sites.
        prior_temperature: the log-prior logits are multiplied by it before the
            softmax: 1 (the default) the learned priors, 0 flat, in between
            shrunk toward flat (``training.prior_temperature`` picks it on the
            validation split after training; it is not trained).
    """

    def __init__(self, num_intents: int = 20, hidden: int = 128, depth: int = 2, history: int = 8,
                 social: bool = True, social_hidden: int = 32, social_range: float = 6.0,
                 horizon_s: float = 4.8, speed_normalised: bool = False, prior_temperature: float = 1.0,
                 scene_speed: bool = False) -> None:
        super().__init__()
        if num_intents < 1 or hidden < 1 or depth < 1 or history < 1:
            raise ValueError("LearnedProposer: num_intents, hidden, depth and history must be >= 1")
        self.prior_temperature = self._checked_temperature(prior_temperature)
        if scene_speed and not speed_normalised:
            raise ValueError("LearnedProposer: scene_speed needs speed_normalised=True")
        self.scene_speed = bool(scene_speed)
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
        self.set_prior_temperature(self.prior_temperature)
        if self.scene_speed:  # written only when on: older checkpoints' specs read as before
            self.spec_kwargs["scene_speed"] = True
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

    #: Bounds on the sizes a checkpoint may declare (checked before anything is allocated).
    SIZE_LIMITS = {"num_intents": 512, "hidden": 4096, "depth": 32, "history": 128, "social_hidden": 1024}
    #: The constructor's arguments and their types.
    KWARG_TYPES = {"num_intents": int, "hidden": int, "depth": int, "history": int, "social": bool,
                   "social_hidden": int, "social_range": float, "horizon_s": float, "speed_normalised": bool,
                   "prior_temperature": float, "scene_speed": bool}

    @staticmethod
    def state_shapes(**kwargs) -> Dict[str, Tuple[int, ...]]:
        """The ``state_dict`` shapes ``LearnedProposer(**kwargs)`` has, computed without
        building it (a checkpoint's declared sizes are checked against its tensors first)."""
        full = {"num_intents": 20, "hidden": 128, "depth": 2, "history": 8, "social": True, "social_hidden": 32}
        full.update({k: v for k, v in kwargs.items() if k in full})
        hidden, sh = int(full["hidden"]), int(full["social_hidden"])
        shapes: Dict[str, Tuple[int, ...]] = {}
        width = 3 * int(full["history"]) + 2
        if full["social"]:
            shapes.update({"social_net.0.weight": (sh, 6), "social_net.0.bias": (sh,),
                           "social_net.2.weight": (sh, sh), "social_net.2.bias": (sh,)})
            width += sh
        for i in range(int(full["depth"])):
            shapes[f"trunk.{2 * i}.weight"] = (hidden, width)
            shapes[f"trunk.{2 * i}.bias"] = (hidden,)
            width = hidden
        shapes["head.weight"] = (5 * int(full["num_intents"]), hidden)
        shapes["head.bias"] = (5 * int(full["num_intents"]),)
        return shapes

    def set_prior_temperature(self, temperature: float) -> None:
        """Set ``prior_temperature`` (saved with the proposer's spec; not written when 1,
        so that checkpoints of the default read as before)."""
        self.prior_temperature = self._checked_temperature(temperature)
        self.spec_kwargs.pop("prior_temperature", None)
        if self.prior_temperature != 1.0:
            self.spec_kwargs["prior_temperature"] = self.prior_temperature

    @staticmethod
    def _checked_temperature(temperature: float) -> float:
        if not temperature >= 0.0:
            raise ValueError(f"LearnedProposer: prior_temperature must be >= 0, got {temperature}")
        return float(temperature)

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
            if self.scene_speed:
                speed_feat = self._scene_log_speed(scale, mask.any(-1))
            else:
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

    @staticmethod
    def _scene_log_speed(scale: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """``log(scale / geometric mean of scale over the valid agents)`` along the agents
        axis ``(..., n)``; 0 for invalid agents (and for an agent alone)."""
        w = valid.to(scale.dtype)
        logs = torch.log(scale)
        ref = (logs * w).sum(-1, keepdim=True) / w.sum(-1, keepdim=True).clamp_min(1.0)
        return (logs - ref) * w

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
        logits = out[..., 4]
        if self.prior_temperature != 1.0:
            logits = logits * self.prior_temperature
        log_prior = torch.log_softmax(logits, -1)
        return goals, log_prior


# --------------------------------------------------------------------- likelihood
