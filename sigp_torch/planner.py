"""``SIGPPlanner``: observations -> bases -> log-overlap -> selection -> action."""
import copy
import dataclasses
import math
import warnings
import time
from dataclasses import dataclass
from typing import Optional, Tuple

import torch
from torch import nn

from . import checkpoint_format, core
from .bases import Bases
from .config import SIGPConfig
from .crowd_model import CrowdModel
from .core import CoreTerms, PlannerParams, PlanSettings, settings_from_config
from .kernels import TimeKernel
from .numerics import inv_softplus
from .overlap import noncollision_table
from .robots import config_for_robot, load_robot_profile, profile_command
from .select import coordinate_ascent, enumerate_full, star_pick
from .validate import check_peds_radius, check_scene


@dataclass
class PlanOutput:
    """Result of one plan (leading ``B`` dim only from ``plan_batch``).

    velocity ``(2,)`` commanded velocity (m/s), ``|v| <= max_speed``;
    robot_mean ``(T, 2)`` and robot_var ``(T,)`` of the chosen robot basis;
    robot_basis ``()`` int64 in ``[0, L)``; ped_bases ``(n,)`` int64 in
    ``[0, K)``, -1 for pedestrians with no observation; score ``()`` its
    ``log alpha``; log_normaliser ``()`` the star mixture's log-normaliser;
    method: how the selection was made ("star", "sampled",
    "exact-enumeration", "coordinate-ascent", "soft-star"); seconds: wall
    time of the plan; feasible ``()`` bool: a regular basis met the chance
    constraint (else the robot took the least risky basis, possibly evasive);
    risk ``()``: the chosen basis's worst contact probability over the safety
    window (0 when the constraint is off); origin ``(2,)`` float64: the
    robot's position, which the plan was computed relative to (every input
    is shifted by it in float64 first, so map-scale coordinates plan like
    the same scene at the origin); command: ``(2,)`` ``(v, omega)`` for a
    unicycle robot (``SIGPPlanner.for_robot``), else None.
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
    feasible: Optional[torch.Tensor] = None
    risk: Optional[torch.Tensor] = None
    origin: Optional[torch.Tensor] = None
    command: Optional[torch.Tensor] = None

    def squeeze0(self) -> "PlanOutput":
        """The single scene of a batch of one."""
        def first(t: Optional[torch.Tensor]) -> Optional[torch.Tensor]:
            return None if t is None else t[0]

        return PlanOutput(self.velocity[0], self.robot_mean[0], self.robot_var[0], self.robot_basis[0],
                          self.ped_bases[0], self.score[0], self.log_normaliser[0], self.method, self.seconds,
                          first(self.feasible), first(self.risk), first(self.origin), first(self.command))


def _check_spacing(history_dt: Optional[float], dt: float) -> None:
    """Warn when the caller's history spacing is not the planner's step."""
    if history_dt is None:
        return
    if not (isinstance(history_dt, (int, float)) and math.isfinite(history_dt) and history_dt > 0):
        raise ValueError(f"history_dt: must be a number of seconds > 0, got {history_dt!r}")
    if abs(history_dt - dt) > 0.1 * dt:
        warnings.warn(f"history_dt={history_dt:g} s differs from the planner's step config.dt={dt:g} s by more "
                      f"than 10%: the planner reads the histories as {dt:g} s apart (velocities "
                      f"{dt / history_dt:.2g}x off); resample them first (sigp_torch.tracks.TrackBuffer)",
                      stacklevel=3)


def _to_world(mean: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
    """A mean ``(B, T, 2)`` planned in the robot's local frame, in the world frame
    (added in float64, returned in the mean's dtype)."""
    return (mean.to(torch.float64) + origin.unsqueeze(1)).to(mean.dtype)


class SIGPPlanner(nn.Module):
    """Sparse interacting GP planner.

    Learnable parts (plain parameters, softplus-constrained): the robot's time
    kernel and flexibility scales (stored raw) with their log-prior, and the
    crowd model ``crowd`` (``CrowdModel``: the pedestrians' kernel, flexibility
    scales and log-prior, and the intention proposer, ``HeuristicProposer`` by
    default; any module with the same ``forward`` can replace it), which is
    what ``load_crowd_model`` takes from a checkpoint.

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
        self.crowd = CrowdModel(cfg.part("crowd"), dt, kernel=ped_kernel, proposer=proposer)
        self.robot_kernel = robot_kernel if robot_kernel is not None else TimeKernel()
        self.robot_kernel.to(dt)
        self.raw_robot_flex = nn.Parameter(inv_softplus(torch.tensor(cfg.robot_flex_scales, dtype=dt)))
        self.robot_flex_logits = nn.Parameter(torch.zeros(len(cfg.robot_flex_scales), dtype=dt))
        self.register_buffer("robot_speeds", torch.tensor(cfg.robot_speeds, dtype=dt), persistent=False)
        self.register_buffer("robot_laterals", torch.tensor(cfg.robot_laterals, dtype=dt), persistent=False)
        self.register_buffer("evasive_moves", torch.tensor(cfg.evasive_moves, dtype=dt).reshape(-1, 3),
                             persistent=False)
        self._generator = torch.Generator().manual_seed(cfg.seed)

    # ----------------------------------------------------------------- parts
    # The crowd model's members, by the names they had before it was a sub-module.
    @property
    def ped_kernel(self) -> TimeKernel:
        """The crowd model's pedestrian kernel (``crowd.kernel``)."""
        return self.crowd.kernel

    @property
    def raw_ped_flex(self) -> nn.Parameter:
        """``crowd.raw_flex``."""
        return self.crowd.raw_flex

    @property
    def ped_flex_logits(self) -> nn.Parameter:
        """``crowd.flex_logits``."""
        return self.crowd.flex_logits

    @property
    def proposer(self) -> nn.Module:
        """The crowd model's intention proposer (``crowd.proposer``)."""
        return self.crowd.proposer

    def ped_flex(self) -> torch.Tensor:
        """Pedestrian flexibility scales ``(S,)``."""
        return self.crowd.flex()

    def robot_flex(self) -> torch.Tensor:
        """Robot flexibility scales ``(S_r,)``."""
        return nn.functional.softplus(self.raw_robot_flex)

    def params(self) -> PlannerParams:
        """The core's ``PlannerParams`` from this planner's parameters
        (differentiable: gradients flow back to the parameters).

        Without gradients (``plan``) the tensors of the previous call are reused
        while every parameter and buffer is the same tensor, unmodified (its
        version counter and storage unchanged; an optimiser step, ``load_state_dict``
        or ``.to()`` changes them, an in-place write through ``.data`` does not) and
        the dtype, pointwise method and plan settings (which the fixed-time factors
        of ``core.fixed_factors`` are computed for) are the same."""
        if torch.is_grad_enabled():
            return self._build_params()
        state = []
        stack = [self]
        while stack:  # every module's parameters and buffers (a plain walk: parameters() costs 4x more)
            mod = stack.pop()
            for tensors in (mod._parameters, mod._buffers):
                for t in tensors.values():
                    if t is not None:
                        state.append((t, t._version, t.data_ptr()))
            stack.extend(mod._modules.values())
        key = (self.config.torch_dtype, self.config.pointwise_method, self.settings())
        cached = self.__dict__.get("_params_cache")
        if cached is not None and cached[1] == key and len(cached[0]) == len(state) and all(
                a[0] is b[0] and a[1] == b[1] and a[2] == b[2] for a, b in zip(cached[0], state)):
            return cached[2]
        params = self._build_params()
        self.__dict__["_params_cache"] = (state, key, params)  # (not a module attribute: no state_dict entry)
        return params

    def _build_params(self) -> PlannerParams:
        """Without gradients with the fixed-time factors (``core.fixed_factors``) and,
        for a one-position robot history, the goal-frame robot bases
        (``core.robot_frame_bases``); with gradients without either (each call then
        conditions: the same operations in the same order, so the same gradients)."""
        cfg = self.config
        dt = cfg.torch_dtype
        table = noncollision_table(dt, self.robot_speeds.device) if cfg.pointwise_method == "table" \
            else self.robot_speeds.new_zeros(0)
        robot_hyper, ped_hyper = self.robot_kernel.hyper(), self.crowd.kernel.hyper()
        empty = self.robot_speeds.new_zeros(0)
        grad = torch.is_grad_enabled()
        settings = self.settings()
        fixed = (empty,) * 5 if grad else core.fixed_factors(robot_hyper, ped_hyper, self.evasive_moves, settings)
        params = PlannerParams(robot_hyper, ped_hyper, self.robot_flex(), self.crowd.flex(),
                               torch.log_softmax(self.robot_flex_logits, -1), self.crowd.log_flex_prior(),
                               self.robot_speeds, self.robot_laterals, self.evasive_moves, table,
                               self.crowd.speed_offset(), *fixed, *((empty,) * len(core.ROBOT_FRAME_FIELDS)))
        if grad or cfg.robot_history != 1:
            return params
        return params._replace(**dict(zip(core.ROBOT_FRAME_FIELDS, core.robot_frame_bases(params, settings))))

    def settings(self) -> PlanSettings:
        """The core's ``PlanSettings`` of this planner's config."""
        return settings_from_config(self.config)

    def pedestrian_bases(self, history: torch.Tensor, mask: torch.Tensor) -> Bases:
        """Bases ``(B, n, K, T, 2)`` of pedestrians ``(B, n, m, 2)`` (one leading batch dim)."""
        p, s = self.params(), self.settings()
        ph, pm, noise, _, current, endpoint = core.pedestrian_inputs(p, s, history, mask)
        goals, log_prior = self.proposer(ph, pm, current, endpoint)
        return core.pedestrian_bases(p, s, ph, pm, noise, goals, log_prior, current, endpoint)

    def robot_bases(self, history: torch.Tensor, goal: torch.Tensor, with_evasive: bool = False) -> Bases:
        """Bases ``(B, L, T, 2)`` of the robot from its history ``(B, m, 2)`` (``L + E`` with the evasive ones)."""
        return core.robot_bases_all(self.params(), self.settings(), history, goal, with_evasive)

    def log_lambda(self, robot: Bases, peds: Bases) -> torch.Tensor:
        """Robot-pedestrian log-overlaps ``(B, L, n, K)`` (unweighted)."""
        valid = torch.ones(peds.mean.shape[:2], dtype=torch.bool, device=peds.mean.device)
        return core.robot_crowd_overlap(self.params(), self.settings(), robot, peds, valid, 0)[0]

    def log_lambda_peds(self, peds: Bases, radius: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Pedestrian-pedestrian log-overlaps ``(B, n, K, n, K)`` (symmetric); ``radius
        (B, n)``: each person's radius (default: ``config.ped_radius``)."""
        s = self.settings()
        extra = None if radius is None else core.radius_extra(s, radius, torch.ones_like(radius, dtype=torch.bool))
        return core.crowd_crowd_overlap(self.params(), s, peds, extra)

    def terms(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor,
              with_evasive: bool = True, interaction: bool = True, valid: Optional[torch.Tensor] = None,
              risk: bool = True, radius: Optional[torch.Tensor] = None) -> CoreTerms:
        """The core's terms for checked inputs (``check_scene``): bases, weighted
        log-overlaps and (``risk``) the contact probabilities of the safety
        window. ``valid (B, n)`` restricts the pedestrians (default: every
        observed one); ``radius (B, n)``: each person's body radius (m, checked:
        ``check_peds_radius``; default: ``config.ped_radius`` for everybody)."""
        p, s = self.params(), self.settings()
        if not risk:
            s = s._replace(safety_steps=0)
        ph, pm, noise, observed, current, endpoint = core.pedestrian_inputs(p, s, ph, pm)
        goals, log_prior = self.proposer(ph, pm, current, endpoint)
        use = observed if valid is None else observed & valid
        return core.joint_terms(p, s, rh, rg, ph, pm, noise, use, goals, log_prior, current, endpoint, with_evasive,
                                interaction, core.radius_extra(s, radius, use))

    def joint_terms(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor
                    ) -> Tuple[Bases, Bases, torch.Tensor, torch.Tensor]:
        """The regular terms of the star joint mixture for checked inputs:
        robot bases ``(B, L, ...)``, pedestrian bases ``(B, n, K, ...)``, the
        weighted log-overlaps ``beta log Lambda (B, L, n, K)`` and the mask of
        observed pedestrians ``(B, n)``."""
        t = self.terms(rh, rg, ph, pm, with_evasive=False)
        return t.robot, t.peds, t.log_lambda, t.valid

    # ------------------------------------------------------------- inference
    def warmup(self) -> float:
        """Pay the first call's one-off costs now (the overlap table is built and
        cached per dtype and device, torch's kernels are loaded): one plan of a
        small scene. Returns the seconds it took; call it before the robot moves,
        so that the first real ``plan()`` costs what every later one does."""
        start = time.perf_counter()
        dt = self.config.torch_dtype
        m, m_r = self.config.history, self.config.robot_history
        t = torch.arange(m_r, dtype=dt).unsqueeze(-1) * self.config.dt
        robot = torch.cat((torch.zeros_like(t), t), -1)
        peds = torch.stack([torch.tensor([[1.0, 3.0 - 0.4 * j] for j in range(m)], dtype=dt)] * 2)
        peds[1, :, 0] = -1.0
        self.plan(robot, torch.tensor([0.0, 5.0], dtype=dt), peds)
        return time.perf_counter() - start

    @torch.no_grad()
    def plan(self, robot_history, robot_goal, peds_history, peds_mask=None, robot_heading=None,
             history_dt: Optional[float] = None, peds_radius=None) -> PlanOutput:
        """Plan one step in one scene.

        Args:
            robot_history: ``(m_r, 2)`` the robot's past positions, oldest
                first, ``config.dt`` apart; the last row is its position now.
            robot_goal: ``(2,)``.
            peds_history: ``(n, m, 2)`` pedestrians' past positions, aligned
                so that the last column is "now"; ``n`` may be 0.
            peds_mask: ``(n, m)`` bool, True where observed (default: all).
            robot_heading: ``()`` rad, a unicycle robot's heading (planners
                from ``for_robot``; default: the direction of its last move).
            history_dt: the spacing (s) of the histories given, if known: a
                warning when it differs from ``config.dt`` by more than 10%.
            peds_radius: ``(n,)`` each person's body radius (m), or one number
                for everybody (default: ``config.ped_radius``): every contact
                distance with person ``i`` is ``robot_radius + peds_radius[i]
                + margin``.

        Returns:
            ``PlanOutput`` without batch dims. Runs without gradients; see
            ``soft_plan`` for the differentiable plan.
        """
        out = self.plan_batch(robot_history, robot_goal, peds_history, peds_mask, _batched=False,
                              history_dt=history_dt, robot_heading=robot_heading, peds_radius=peds_radius)
        return out.squeeze0()

    @torch.no_grad()
    def plan_batch(self, robot_history, robot_goal, peds_history, peds_mask=None, agent_mask=None,
                   _batched: bool = True, history_dt: Optional[float] = None,
                   robot_heading=None, peds_radius=None) -> PlanOutput:
        """Plan one step in each of ``B`` scenes padded to ``n`` pedestrians.

        Args:
            robot_history ``(B, m_r, 2)``, robot_goal ``(B, 2)``,
            peds_history ``(B, n, m, 2)``, peds_mask ``(B, n, m)`` bool or None,
            agent_mask ``(B, n)`` bool (False = padding) or None.
            history_dt: the histories' spacing (s) if known; a warning when it
                differs from ``config.dt`` by more than 10% (the planner reads
                the steps as ``config.dt`` apart: resample, e.g. ``TrackBuffer``).
            robot_heading: ``(B,)`` rad, a unicycle robot's headings (see ``plan``).
            peds_radius: ``(B, n)`` each person's body radius (m; see ``plan``).

        Returns:
            ``PlanOutput`` with a leading ``B`` dim; method is the
            comma-joined per-scene methods when they differ; ``command`` for
            planners with a robot profile (``for_robot``).
        """
        start = time.perf_counter()
        _check_spacing(history_dt, self.config.dt)
        rh, rg, ph, pm, agents, origin = check_scene(robot_history, robot_goal, peds_history, peds_mask,
                                                     self.config.torch_dtype, batched=_batched,
                                                     agent_mask=agent_mask, local=True, history=self.config.history)
        radius = check_peds_radius(peds_radius, agents, self.config.torch_dtype, _batched)
        out = self._plan_checked(rh, rg, ph, pm, radius)
        if getattr(self, "profile", None) is not None:  # from the checked, local-frame history
            heading = None if robot_heading is None else \
                torch.as_tensor(robot_heading, dtype=rh.dtype).reshape(rh.shape[0])
            out.command = self.command(out.velocity, rh, heading)
        out.robot_mean = _to_world(out.robot_mean, origin)
        out.origin = origin
        out.seconds = time.perf_counter() - start
        return out

    def soft_plan(self, robot_history, robot_goal, peds_history, peds_mask=None, temperature: float = 1.0,
                  peds_radius=None) -> PlanOutput:
        """The differentiable plan of one scene.

        ``velocity`` is the first-step velocity expected under the star
        posterior over the (feasible) robot bases at ``1 / temperature``
        (``core.soft_select``), differentiable with respect to every input
        tensor and every parameter; it tends to ``plan()``'s velocity as
        ``temperature -> 0``. ``score`` and ``log_normaliser`` are the tempered
        mixture's log-normaliser; the other fields describe the most likely basis.
        ``peds_radius``: as in ``plan`` (differentiable too).
        """
        if not temperature > 0:
            raise ValueError(f"temperature: must be > 0, got {temperature!r}")
        rh, rg, ph, pm, agents, origin = check_scene(robot_history, robot_goal, peds_history, peds_mask,
                                                     self.config.torch_dtype, batched=False, local=True,
                                                     history=self.config.history)
        s = self.settings()
        terms = self.terms(rh, rg, ph, pm, radius=check_peds_radius(peds_radius, agents, self.config.torch_dtype))
        vel, log_norm, log_p = core.soft_select(s, rh, terms, float(temperature))
        hard = core.select_plan(s._replace(selection="star"), rh, terms, None)
        return PlanOutput(vel, _to_world(hard[1], origin), hard[2], hard[3], hard[4], log_norm, log_norm,
                          "soft-star", feasible=hard[7], risk=hard[8], origin=origin).squeeze0()

    def _plan_checked(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor,
                      radius: Optional[torch.Tensor] = None) -> PlanOutput:
        cfg = self.config
        s = self.settings()
        terms = self.terms(rh, rg, ph, pm, radius=radius)
        if cfg.selection == "full":
            vel, mean, var, l_idx, k_idx, score, log_z, feasible, risk, methods = self._select_full(s, rh, terms,
                                                                                                    radius)
        else:
            vel, mean, var, l_idx, k_idx, score, log_z, feasible, risk = core.select_plan(s, rh, terms,
                                                                                          self._generator)
            methods = [cfg.selection]
        # one screen of the three (a non-finite entry makes the sum non-finite), then the one to name
        finite = bool(torch.isfinite(vel.sum() + mean.sum() + score.sum()))
        for name, t in (("velocity", vel), ("robot_mean", mean), ("score", score)):
            if not finite and not bool(torch.isfinite(t).all()):
                raise ValueError(f"plan produced a non-finite {name}; inputs: robot at {rh[:, -1].tolist()}, "
                                 f"goal {rg.tolist()} (please report this scene)")
        uniq = sorted(set(methods))
        return PlanOutput(vel, mean, var, l_idx, k_idx, score, log_z, ",".join(uniq), feasible=feasible, risk=risk)

    def _select_full(self, s: PlanSettings, rh: torch.Tensor, terms: CoreTerms, radius: Optional[torch.Tensor]):
        """Selection with the pedestrian-pedestrian terms (exact enumeration when
        small, coordinate ascent from the star solution otherwise), over the
        robot bases the chance constraint allows."""
        cfg = self.config
        peds, log_lam, valid = terms.peds, terms.log_lambda, terms.valid
        lam_pp = cfg.interaction_weight * self.log_lambda_peds(peds, radius)  # shape: (B, n, K, n, K)
        fs = core.feasible_star(s, terms)
        lw = fs.restricted_log_w
        l_star, k_star, _ = star_pick(torch.where(fs.allowed, fs.per_robot, torch.full_like(lw, -1e30)),
                                      fs.best_k, valid)
        ls, ks, ss, methods = [], [], [], []
        big_l = lw.shape[-1]
        k = peds.log_w.shape[-1]
        for b in range(lw.shape[0]):
            n_act = int(valid[b].sum())
            if big_l * float(k) ** n_act <= cfg.max_enumeration:
                l_b, k_b, s_b = enumerate_full(lw[b], peds.log_w[b], log_lam[b], lam_pp[b], valid[b])
                methods.append("exact-enumeration")
            else:
                l_b, k_b, s_b, _ = coordinate_ascent(lw[b], peds.log_w[b], log_lam[b], lam_pp[b],
                                                     l_star[b], k_star[b], valid[b])
                methods.append("coordinate-ascent")
            ls.append(l_b)
            ks.append(k_b)
            ss.append(s_b)
        l_idx, k_idx, score = torch.stack(ls), torch.stack(ks), torch.stack(ss)
        vel, mean, var = core.chosen_basis(s, rh, terms, l_idx)
        risk = torch.gather(fs.risk, 1, l_idx.unsqueeze(-1)).squeeze(-1)
        return vel, mean, var, l_idx, k_idx, score, core.regular_log_normaliser(terms), fs.feasible, risk, methods

    @classmethod
    def for_robot(cls, profile=None, checkpoint=None, **config_changes) -> "SIGPPlanner":
        """The planner for one robot: its profile's robot side (``robots.RobotProfile``,
        a shipped name such as ``"default"`` or ``"differential_drive"``, or a YAML
        path; ``None``: ``"default"``) and a crowd model: ``checkpoint=None`` the
        heuristic priors, a path or a shipped checkpoint's name (``"default"``,
        ``"sim_crowdnav_pp"``, ...) the learned crowd model of that
        checkpoint (``checkpoint.load_crowd_model``, with the navigation settings tuned
        with that crowd model). ``config_changes`` (``SIGPConfig`` fields) are applied
        last (with a checkpoint, a field that sets a learned value, such as
        ``ped_flex_scales``, replaces it: ``checkpoint.load_crowd_model``). ``plan()``
        then also returns ``command``: the first-step velocity limited by the
        profile's acceleration and, for a unicycle, tracked as ``(v, omega)``."""
        prof = load_robot_profile(profile)
        cfg = dataclasses.replace(config_for_robot(prof), **config_changes)
        if checkpoint is None:
            planner = cls(cfg)
        else:
            # config_changes keep their values over the checkpoint's crowd part and navigation settings
            planner = checkpoint_format.load_crowd_model(checkpoint, cls, config=cfg, **config_changes)
        planner.profile = prof
        planner.eval()
        return planner

    def command(self, velocity: torch.Tensor, robot_history: torch.Tensor,
                robot_heading: Optional[torch.Tensor] = None) -> Optional[torch.Tensor]:
        """The profile's command for a planned ``velocity`` ``(..., 2)`` (None without a profile):
        ``robots.robot_command`` (acceleration limit from the history's last velocity, then
        ``(v, omega)`` for a unicycle; its heading defaults to the direction of the last move)."""
        prof = getattr(self, "profile", None)
        if prof is None:
            return None
        rh = torch.as_tensor(robot_history, dtype=velocity.dtype)
        heading = None if robot_heading is None else torch.as_tensor(robot_heading, dtype=velocity.dtype)
        return profile_command(velocity, rh, heading, prof, self.config.dt)

    @classmethod
    def from_checkpoint(cls, path=None, crowd_only: bool = False, **config_changes) -> "SIGPPlanner":
        """A planner from a checkpoint file (tensors + config, ``weights_only``
        loadable); ``None``: the shipped default (``checkpoints/default.pt``).
        ``config_changes`` are applied with ``dataclasses.replace``.

        ``crowd_only=True``: only the learned crowd model (pedestrian kernel,
        flexibility scales, proposer; ``checkpoint.load_crowd_model``) on a
        robot side from ``SIGPConfig()`` plus ``config_changes``: what a robot
        uses, since the checkpoints are fitted with a pedestrian as the robot."""
        if crowd_only:
            return checkpoint_format.load_crowd_model(path, cls, **config_changes)
        return checkpoint_format.load_planner(path, cls, **config_changes)

    def replace(self, **changes) -> "SIGPPlanner":
        """A planner with ``dataclasses.replace(config, **changes)`` and these learned
        parameters, the proposer included (unless ``ped_intents`` changes, which
        asks for the heuristic proposer with those intents). A changed field that
        sets a parameter's value (``ped_flex_scales``, ``ped_speed_offset``,
        ``ped_noise_scale``, ``ped_acceleration``, ``robot_flex_scales``) gives
        that parameter the new config's value, so config and model agree."""
        proposer = None if "ped_intents" in changes else copy.deepcopy(self.proposer)
        new = SIGPPlanner(dataclasses.replace(self.config, **changes), proposer=proposer)
        own = self.state_dict()
        theirs = new.state_dict()  # what the new config does not change the shape of is carried over
        fresh = checkpoint_format.value_keys(changes)  # ...except what the change sets
        new.load_state_dict({**theirs, **{k: v for k, v in own.items()
                                          if k in theirs and theirs[k].shape == v.shape and k not in fresh}})
        if getattr(self, "profile", None) is not None:
            new.profile = self.profile
        return new
