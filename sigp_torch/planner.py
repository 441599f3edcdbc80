"""``SIGPPlanner``: observations -> bases -> log-overlap -> selection -> action."""
import copy
import dataclasses
import time
from dataclasses import dataclass
from typing import List, Optional, Tuple

import torch
from torch import nn

from .bases import Bases, HeuristicProposer, constant_velocity_estimate, pedestrian_bases, robot_bases
from .config import SIGPConfig
from .kernels import TimeKernel
from .numerics import inv_softplus
from .overlap import log_overlap_marginals, log_overlap_paper_joint, noncollision_table, refine_steps
from .select import argmax_star, coordinate_ascent, enumerate_full, logsumexp_star, select_sampled
from .validate import check_scene


@dataclass
class PlanOutput:
    """Result of one plan (leading ``B`` dim only from ``plan_batch``).

    velocity ``(2,)`` commanded velocity (m/s), ``|v| <= max_speed``;
    robot_mean ``(T, 2)`` and robot_var ``(T,)`` of the chosen robot basis;
    robot_basis ``()`` int64 in ``[0, L)``; ped_bases ``(n,)`` int64 in
    ``[0, K)``, -1 for pedestrians with no observation; score ``()`` its
    ``log alpha``; log_normaliser ``()`` the star mixture's log-normaliser;
    method: how the selection was made ("star", "sampled",
    "exact-enumeration", "coordinate-ascent"); seconds: wall time of the plan.
    """

    velocity: torch.Tensor
    robot_mean: torch.Tensor
    robot_var: torch.Tensor
    robot_basis: torch.Tensor
    ped_bases: torch.Tensor
    score: torch.Tensor
    log_normaliser: torch.Tensor
    method: str
    seconds: float = 0.0


class SIGPPlanner(nn.Module):
    """Sparse interacting GP planner.

    Learnable parts (plain parameters, softplus-constrained): the robot's and
    the pedestrians' time kernels, the flexibility scales (stored raw) and
    their log-priors, and the intention proposer (``HeuristicProposer`` by
    default; any module with the same ``forward`` can replace it).

    Example::

        planner = SIGPPlanner(SIGPConfig())
        out = planner.plan(robot_history, robot_goal, peds_history, peds_mask)
        out.velocity  # (2,)
    """

    def __init__(self, config: Optional[SIGPConfig] = None, ped_kernel: Optional[TimeKernel] = None,
                 robot_kernel: Optional[TimeKernel] = None, proposer: Optional[nn.Module] = None) -> None:
        super().__init__()
        cfg = config if config is not None else SIGPConfig()
        self.config = cfg
        dt = cfg.torch_dtype
        self.ped_kernel = ped_kernel if ped_kernel is not None else TimeKernel()
        self.robot_kernel = robot_kernel if robot_kernel is not None else TimeKernel()
        self.ped_kernel.to(dt)
        self.robot_kernel.to(dt)
        self.raw_ped_flex = nn.Parameter(inv_softplus(torch.tensor(cfg.ped_flex_scales, dtype=dt)))
        self.raw_robot_flex = nn.Parameter(inv_softplus(torch.tensor(cfg.robot_flex_scales, dtype=dt)))
        self.ped_flex_logits = nn.Parameter(torch.zeros(len(cfg.ped_flex_scales), dtype=dt))
        self.robot_flex_logits = nn.Parameter(torch.zeros(len(cfg.robot_flex_scales), dtype=dt))
        self.proposer = proposer if proposer is not None else HeuristicProposer(
            torch.tensor(cfg.ped_intent_table, dtype=dt))
        self.register_buffer("robot_speeds", torch.tensor(cfg.robot_speeds, dtype=dt), persistent=False)
        self.register_buffer("robot_laterals", torch.tensor(cfg.robot_laterals, dtype=dt), persistent=False)
        self._generator = torch.Generator().manual_seed(cfg.seed)

    # ----------------------------------------------------------------- parts
    def ped_flex(self) -> torch.Tensor:
        """Pedestrian flexibility scales ``(S,)``."""
        return nn.functional.softplus(self.raw_ped_flex)

    def robot_flex(self) -> torch.Tensor:
        """Robot flexibility scales ``(S_r,)``."""
        return nn.functional.softplus(self.raw_robot_flex)

    def pedestrian_bases(self, history: torch.Tensor, mask: torch.Tensor) -> Bases:
        """Bases ``(..., n, K, T, 2)`` of pedestrians ``(..., n, m, 2)``."""
        cfg = self.config
        m = min(cfg.history, history.shape[-2])
        history = history[..., -m:, :]
        mask = mask[..., -m:]
        current, endpoint = constant_velocity_estimate(self.ped_kernel, history, mask, cfg.dt, cfg.horizon)
        goals, log_prior = self.proposer(history, mask, current, endpoint)
        return pedestrian_bases(self.ped_kernel, history, mask, cfg.dt, cfg.horizon, goals, cfg.ped_goal_noise,
                                self.ped_flex(), torch.log_softmax(self.ped_flex_logits, -1), log_prior)

    def robot_bases(self, history: torch.Tensor, goal: torch.Tensor) -> Bases:
        """Bases ``(..., L, T, 2)`` of the robot from its history ``(..., m, 2)``."""
        cfg = self.config
        m = min(cfg.robot_history, history.shape[-2])
        return robot_bases(self.robot_kernel, history[..., -m:, :], goal, cfg.dt, cfg.horizon, cfg.max_speed,
                           self.robot_speeds, self.robot_laterals, cfg.robot_goal_noise, cfg.robot_via_noise,
                           self.robot_flex(), torch.log_softmax(self.robot_flex_logits, -1), cfg.robot_progress_weight)

    def log_lambda(self, robot: Bases, peds: Bases) -> torch.Tensor:
        """Robot-pedestrian log-overlaps ``(..., L, n, K)``."""
        cfg = self.config
        rm = robot.mean.unsqueeze(-3).unsqueeze(-3)  # shape: (..., L, 1, 1, T, 2)
        pm = peds.mean.unsqueeze(-5)  # shape: (..., 1, n, K, T, 2)
        if cfg.overlap == "paper-joint":
            return log_overlap_paper_joint(rm, robot.cov.unsqueeze(-3).unsqueeze(-3), pm, peds.cov.unsqueeze(-5))
        table = noncollision_table(rm.dtype, rm.device) if cfg.pointwise_method == "table" else None
        r_mean, r_var = refine_steps(robot.mean, robot.var, cfg.overlap_substeps)
        p_mean, p_var = refine_steps(peds.mean, peds.var, cfg.overlap_substeps)
        rm = r_mean.unsqueeze(-3).unsqueeze(-3)  # shape: (..., L, 1, 1, T', 2)
        pm = p_mean.unsqueeze(-5)  # shape: (..., 1, n, K, T', 2)
        rv = r_var.unsqueeze(-2).unsqueeze(-2)  # shape: (..., L, 1, 1, T')
        pv = p_var.unsqueeze(-4)  # shape: (..., 1, n, K, T')
        return log_overlap_marginals(rm, rv, pm, pv, cfg.contact_distance, cfg.overlap, cfg.pointwise_method, table)

    def log_lambda_peds(self, peds: Bases) -> torch.Tensor:
        """Pedestrian-pedestrian log-overlaps ``(..., n, K, n, K)`` (symmetric)."""
        cfg = self.config
        a_m = peds.mean.unsqueeze(-3).unsqueeze(-3)  # shape: (..., n, K, 1, 1, T, 2)
        b_m = peds.mean.unsqueeze(-5).unsqueeze(-5)  # shape: (..., 1, 1, n, K, T, 2)
        if cfg.overlap == "paper-joint":
            return log_overlap_paper_joint(a_m, peds.cov.unsqueeze(-3).unsqueeze(-3), b_m,
                                           peds.cov.unsqueeze(-5).unsqueeze(-5))
        table = noncollision_table(a_m.dtype, a_m.device) if cfg.pointwise_method == "table" else None
        f_mean, f_var = refine_steps(peds.mean, peds.var, cfg.overlap_substeps)
        a_m = f_mean.unsqueeze(-3).unsqueeze(-3)  # shape: (..., n, K, 1, 1, T', 2)
        b_m = f_mean.unsqueeze(-5).unsqueeze(-5)  # shape: (..., 1, 1, n, K, T', 2)
        a_v = f_var.unsqueeze(-2).unsqueeze(-2)  # shape: (..., n, K, 1, 1, T')
        b_v = f_var.unsqueeze(-4).unsqueeze(-4)  # shape: (..., 1, 1, n, K, T')
        return log_overlap_marginals(a_m, a_v, b_m, b_v, 2.0 * cfg.ped_radius, cfg.overlap,
                                     cfg.pointwise_method, table)

    # ------------------------------------------------------------- inference
    @torch.no_grad()
    def plan(self, robot_history, robot_goal, peds_history, peds_mask=None) -> PlanOutput:
        """Plan one step in one scene.

        Args:
            robot_history: ``(m_r, 2)`` the robot's past positions, oldest
                first, ``config.dt`` apart; the last row is its position now.
            robot_goal: ``(2,)``.
            peds_history: ``(n, m, 2)`` pedestrians' past positions, aligned
                so that the last column is "now"; ``n`` may be 0.
            peds_mask: ``(n, m)`` bool, True where observed (default: all).

        Returns:
            ``PlanOutput`` without batch dims.
        """
        out = self.plan_batch(robot_history, robot_goal, peds_history, peds_mask, _batched=False)
        return PlanOutput(out.velocity[0], out.robot_mean[0], out.robot_var[0], out.robot_basis[0],
                          out.ped_bases[0], out.score[0], out.log_normaliser[0], out.method, out.seconds)

    @torch.no_grad()
    def plan_batch(self, robot_history, robot_goal, peds_history, peds_mask=None, agent_mask=None,
                   _batched: bool = True) -> PlanOutput:
        """Plan one step in each of ``B`` scenes padded to ``n`` pedestrians.

        Args:
            robot_history ``(B, m_r, 2)``, robot_goal ``(B, 2)``,
            peds_history ``(B, n, m, 2)``, peds_mask ``(B, n, m)`` bool or None,
            agent_mask ``(B, n)`` bool (False = padding) or None.

        Returns:
            ``PlanOutput`` with a leading ``B`` dim; method is the
            comma-joined per-scene methods when they differ.
        """
        start = time.perf_counter()
        rh, rg, ph, pm, _ = check_scene(robot_history, robot_goal, peds_history, peds_mask,
                                        self.config.torch_dtype, batched=_batched, agent_mask=agent_mask)
        out = self._plan_checked(rh, rg, ph, pm)
        out.seconds = time.perf_counter() - start
        return out

    def joint_terms(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor
                    ) -> Tuple[Bases, Bases, torch.Tensor, torch.Tensor]:
        """The terms of the star joint mixture for checked inputs (``check_scene``):
        robot bases ``(..., L, ...)``, pedestrian bases ``(..., n, K, ...)``, the
        weighted log-overlaps ``beta log Lambda (..., L, n, K)`` and the mask of
        observed pedestrians ``(..., n)``. Every selection mode scores these."""
        cfg = self.config
        m = min(cfg.history, ph.shape[-2])
        pm = pm[..., -m:]
        ph = ph[..., -m:, :]
        valid = pm.any(-1)  # shape: (B, n)
        robot = self.robot_bases(rh, rg)
        peds = self.pedestrian_bases(ph, pm)
        log_lam = cfg.interaction_weight * self.log_lambda(robot, peds)  # shape: (B, L, n, K)
        return robot, peds, log_lam, valid

    def _plan_checked(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor) -> PlanOutput:
        cfg = self.config
        robot, peds, log_lam, valid = self.joint_terms(rh, rg, ph, pm)
        log_z, _ = logsumexp_star(robot.log_w, peds.log_w, log_lam, valid)
        methods: List[str] = []
        if cfg.selection == "star":
            l_idx, k_idx, score = argmax_star(robot.log_w, peds.log_w, log_lam, valid)
            methods.append("star")
        elif cfg.selection == "sampled":
            l_idx, k_idx, score = select_sampled(robot.log_w, peds.log_w, log_lam, cfg.num_samples,
                                                 self._generator, valid)
            methods.append("sampled")
        else:
            l_idx, k_idx, score, methods = self._select_full(robot, peds, log_lam, valid)
        bsz = rh.shape[0]
        ar = torch.arange(bsz)
        mean = robot.mean[ar, l_idx]  # shape: (B, T, 2)
        var = robot.var[ar, l_idx]  # shape: (B, T)
        vel = (mean[:, 0] - rh[:, -1]) / cfg.dt
        speed = torch.sqrt((vel * vel).sum(-1, keepdim=True))
        vel = vel * (cfg.max_speed / speed.clamp_min(cfg.max_speed))
        for name, t in (("velocity", vel), ("robot_mean", mean), ("score", score)):
            if not bool(torch.isfinite(t).all()):
                raise ValueError(f"plan produced a non-finite {name}; inputs: robot at {rh[:, -1].tolist()}, "
                                 f"goal {rg.tolist()} (please report this scene)")
        uniq = sorted(set(methods))
        return PlanOutput(vel, mean, var, l_idx, k_idx, score, log_z, ",".join(uniq))

    def _select_full(self, robot: Bases, peds: Bases, log_lam: torch.Tensor, valid: torch.Tensor
                     ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, List[str]]:
        cfg = self.config
        lam_pp = cfg.interaction_weight * self.log_lambda_peds(peds)  # shape: (B, n, K, n, K)
        l_star, k_star, _ = argmax_star(robot.log_w, peds.log_w, log_lam, valid)
        ls, ks, ss, methods = [], [], [], []
        big_l = robot.log_w.shape[-1]
        k = peds.log_w.shape[-1]
        for b in range(robot.log_w.shape[0]):
            n_act = int(valid[b].sum())
            if big_l * float(k) ** n_act <= cfg.max_enumeration:
                l_b, k_b, s_b = enumerate_full(robot.log_w[b], peds.log_w[b], log_lam[b], lam_pp[b], valid[b])
                methods.append("exact-enumeration")
            else:
                l_b, k_b, s_b, _ = coordinate_ascent(robot.log_w[b], peds.log_w[b], log_lam[b], lam_pp[b],
                                                     l_star[b], k_star[b], valid[b])
                methods.append("coordinate-ascent")
            ls.append(l_b)
            ks.append(k_b)
            ss.append(s_b)
        return torch.stack(ls), torch.stack(ks), torch.stack(ss), methods

    @classmethod
    def from_checkpoint(cls, path=None, crowd_only: bool = False, **config_changes) -> "SIGPPlanner":
        """A planner from a checkpoint file (tensors + config, ``weights_only``
        loadable); ``None``: the shipped default (``checkpoints/default.pt``).
        ``config_changes`` are applied with ``dataclasses.replace``.

        ``crowd_only=True``: only the learned crowd model (pedestrian kernel,
        flexibility scales, proposer; ``checkpoint.load_crowd_model``) on a
        robot side from ``SIGPConfig()`` plus ``config_changes``: what a robot
        uses, since the checkpoints are fitted with a pedestrian as the robot."""
        from .checkpoint import load_crowd_model, load_planner

        if crowd_only:
            return load_crowd_model(path, **config_changes)
        return load_planner(path, **config_changes)

    def replace(self, **changes) -> "SIGPPlanner":
        """A planner with ``dataclasses.replace(config, **changes)`` and these learned
        parameters, the proposer included (unless ``ped_intents`` changes, which
        asks for the heuristic proposer with those intents)."""
        proposer = None if "ped_intents" in changes else copy.deepcopy(self.proposer)
        new = SIGPPlanner(dataclasses.replace(self.config, **changes), proposer=proposer)
        own = self.state_dict()
        theirs = new.state_dict()
        new.load_state_dict({k: v for k, v in own.items() if k in theirs and theirs[k].shape == v.shape},
                            strict=False)
        return new
