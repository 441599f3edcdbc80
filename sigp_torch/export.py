"""Export a trained ``SIGPPlanner`` as a self-contained module (``sigp export``).

::

    sigp export [--checkpoint PATH] --out planner.pt [--format torchscript|export|aoti]
                [--overlap ...] [--pointwise-method ...] [--selection ...] [--parity N]
    python -m sigp_torch.export --parity 1000      # parity check only (exit 1 on a mismatch)

Formats:

``torchscript`` (default, ``.pt``)
    ``torch.jit.script`` of ``ScriptedPlanner`` (scripted, not traced: ``n``,
    the history lengths and the masks vary at run time). Loads with
    ``torch.jit.load(path)`` in Python without ``sigp_torch``, or
    ``torch::jit::load(path)`` in C++ (``tests/cpp``). Selection ``"star"``
    and ``"sampled"``; overlap ``"pointwise"`` (table and exact, any
    ``overlap_substeps``), ``"paper-joint"``, ``"small-radius"``. The
    planner's proposer is scripted with it.
``export`` (``.pt2``)
    ``torch.export`` of ``ExportPlanner`` (the forward-compatible path): loads
    with ``torch.export.load(path).module()``; ``n`` is dynamic (``torch.export.Dim``,
    0 to 4096). Limits (see ``ExportPlanner``): selection ``"star"`` only; the
    configuration, dtype and device are fixed; ``m >= history`` and
    ``m_r >= robot_history``; ``peds_mask`` required; no ``plan_batch``;
    finiteness errors do not name the pedestrian/step. The graph is optimised
    by ``export_passes`` (exact: constants folded, no-ops removed).
``aoti`` (``.pt2``)
    the ``export`` program compiled by AOTInductor (``export_aoti``): loads with
    ``torch._inductor.aoti_load_package(path)``; the ``export`` limits.

Calling convention (float32 unless the planner's dtype is float64; other real
dtypes are converted)::

    velocity, robot_mean, robot_basis, ped_bases, score = module(
        robot_history,  # (m_r, 2) the robot's past positions, oldest first, dt apart; last row = now
        robot_goal,     # (2,)
        peds_history,   # (n, m, 2) pedestrians' past positions, last column = now; n = 0 allowed
        peds_mask,      # (n, m) bool, True where observed (masked entries may hold anything, even NaN);
                        # TorchScript: optional, default all observed
        peds_radius)    # (n,) each person's body radius (m); TorchScript: optional (default: everybody
                        # ped_radius); export/aoti: only in programs exported with --peds-radius
    # velocity (2,) m/s with |v| <= max_speed; robot_mean (T, 2) the chosen robot basis' mean;
    # robot_basis () int64 in [0, L); ped_bases (n,) int64 in [0, K), -1 for a pedestrian
    # never observed; score () log alpha of the chosen joint basis.

    velocity, robot_mean, robot_basis, ped_bases, score = module.plan_batch(
        robot_history,  # (B, m_r, 2)
        robot_goal,     # (B, 2)
        peds_history,   # (B, n, m, 2), padded to the largest crowd
        peds_mask,      # (B, n, m) bool (or None)
        agent_mask,     # (B, n) bool, False = padding (or None)
        peds_radius)    # (B, n) or None
    # the same outputs with a leading B (TorchScript only).

The outputs equal ``SIGPPlanner.plan`` / ``plan_batch`` (``parity``; measured
bit-identical on CPU). Inputs are validated inside the module as
``SIGPPlanner.plan`` does (shapes; finiteness of the robot history and goal
and of the observed pedestrian entries), raising an error whose message names
the argument, the scene, the pedestrian and the step (in Python a
``torch.jit.Error`` carrying the ``ValueError`` message; in C++ a
``c10::Error``). Selection ``"sampled"`` is stateless in the exported module:
each call draws from a generator seeded with ``seed`` (the eager planner's
generator carries over between calls), so it equals a freshly seeded eager
planner.

The trained parameters are buffers: ``robot_hyper``, ``ped_hyper``
(``TimeKernel.hyper()``), ``robot_flex``, ``ped_flex``, ``robot_log_flex_prior``,
``ped_log_flex_prior``, ``robot_speeds``, ``robot_laterals``,
``noncollision_table`` (and the proposer's own). Every ``SIGPConfig`` field is
an attribute of the same name (tuples as lists; ``dt``, ``horizon``,
``history``, ``robot_radius``, ..., ``overlap``, ``selection``), with
``contact_distance``, ``num_robot_bases``, ``num_ped_bases`` and
``config_json`` (``SIGPConfig.to_dict()`` as JSON).
"""
import copy
import dataclasses
import json
import os
import sys
import tempfile
import time
from typing import Optional, Tuple

import torch
from torch import nn

from . import core, export_aoti, export_inputs, export_passes
from .config import OVERLAP_MODES, POINTWISE_METHODS, SIGPConfig
from .robots import robot_command
from .validate import _vals_str, check_radius, check_tensors

FORMATS = ("torchscript", "export", "aoti")
#: Selection modes the exported module supports, per format.
SUPPORTED_SELECTION = {"torchscript": ("star", "sampled"), "export": ("star",), "aoti": ("star",)}

Out = Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class ExportError(RuntimeError):
    """The planner cannot be exported as asked (the message says why)."""


# ------------------------------------------------------------------ helpers
def _plain(v):
    """A config value as a TorchScript-typed attribute: numbers in tuples become floats."""
    if isinstance(v, tuple):
        return [_plain(x) if isinstance(x, tuple) else float(x) for x in v]
    return v


# ------------------------------------------------------------------ modules
class _PlannerCore(nn.Module):
    """Trained parameters (a ``core.PlannerParams`` as buffers), configuration
    (attributes) and the proposer; ``_plan`` runs the core's functions, the
    same ones ``SIGPPlanner.plan`` runs."""

    def __init__(self, planner, fmt: str) -> None:
        super().__init__()
        cfg: SIGPConfig = planner.config
        if cfg.selection not in SUPPORTED_SELECTION[fmt]:
            raise ExportError(f"selection '{cfg.selection}' cannot be exported with --format {fmt} "
                              f"(supported: {', '.join(SUPPORTED_SELECTION[fmt])}); "
                              f"re-export with --selection star")
        dt = cfg.torch_dtype
        with torch.no_grad():
            params = planner.params()
            for name in core.PlannerParams._fields:
                buf_name = "noncollision_table" if name == "table" else name
                buf_name = "evasive_moves" if name == "evasive" else buf_name
                self.register_buffer(buf_name, getattr(params, name).detach().to(dt).clone().contiguous())
        proposer = copy.deepcopy(planner.proposer).eval()
        for p in proposer.parameters():
            p.requires_grad_(False)
        self.proposer = proposer
        # configuration, as plain attributes (readable after loading, from C++ too);
        # tuples become lists (of lists) of floats; robot_speeds/robot_laterals/evasive_moves are buffers
        for f in dataclasses.fields(cfg):
            if f.name in self._buffers:
                continue
            setattr(self, f.name, _plain(getattr(cfg, f.name)))
        # the robot profile (``SIGPPlanner.for_robot``; none: a holonomic robot, no acceleration limit)
        prof = getattr(planner, "profile", None)
        self.robot_profile = prof.name if prof is not None else "none"
        self.kinematics = prof.kinematics if prof is not None else "holonomic"
        self.max_acceleration = float(prof.max_acceleration or 0.0) if prof is not None else 0.0
        self.max_angular_speed = float(prof.max_angular_speed or 0.0) if prof is not None else 0.0
        self.num_robot_bases = int(cfg.num_robot_bases)
        self.num_ped_bases = int(cfg.num_ped_bases)
        self.config_json = json.dumps(cfg.to_dict(), sort_keys=True)
        self.format = fmt
        # every PlanSettings field as an attribute of the same name (``_settings`` reads them back)
        settings = core.settings_from_config(cfg, traceable=fmt == "export")
        for name in core.PlanSettings._fields:
            setattr(self, name, getattr(settings, name))

    def _params(self) -> core.PlannerParams:
        return core.PlannerParams(self.robot_hyper, self.ped_hyper, self.robot_flex, self.ped_flex,
                                  self.robot_log_flex_prior, self.ped_log_flex_prior, self.robot_speeds,
                                  self.robot_laterals, self.evasive_moves, self.noncollision_table,
                                  self.ped_speed_offset, self.evasive_chol, self.evasive_v, self.evasive_cov,
                                  self.ped_k_cv, self.ped_k_bases, self.robot_frame_mean, self.robot_frame_cov,
                                  self.robot_frame_var, self.robot_frame_log_w, self.robot_frame_loglik,
                                  self.robot_frame_reach)

    def _settings(self) -> core.PlanSettings:
        return core.PlanSettings(self.dt, self.horizon, self.history, self.robot_history, self.max_speed,
                                 self.ped_goal_noise, self.robot_goal_noise, self.robot_via_noise,
                                 self.robot_progress_weight, self.robot_retime, self.contact_distance,
                                 self.ped_contact_distance,
                                 self.overlap, self.pointwise_method, self.overlap_substeps,
                                 self.interaction_weight, self.selection, self.num_samples, self.seed,
                                 self.safety_steps, self.max_collision_prob, self.risk_weights, self.traceable,
                                 self.risk_contact_distance, self.risk_velocity_std, self.escape_headings,
                                 self.escape_velocity, self.robot_retime_min, self.ped_track_noise,
                                 self.ped_speed_ref, self.horizon_risk_weight, self.ped_radius)

    def _plan(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor,
              radius: Optional[torch.Tensor]) -> Out:
        """The core's plan of checked ``(B, ...)`` inputs (``radius (B, n)`` or None)."""
        p = self._params()
        s = self._settings()
        ph, pm, noise, valid, current, endpoint = core.pedestrian_inputs(p, s, ph, pm)
        goals, log_prior = self.proposer(ph, pm, current, endpoint)
        terms = core.joint_terms(p, s, rh, rg, ph, pm, noise, valid, goals, log_prior, current, endpoint, True,
                                 True, core.radius_extra(s, radius, valid))
        gen: Optional[torch.Generator] = None
        if s.selection == "sampled":
            # stateless: a generator seeded with ``seed`` on every call (the
            # eager planner's generator instead carries over between calls)
            gen = torch.Generator()
            gen.manual_seed(s.seed)
        vel, mean, _, l_idx, k_idx, score, _, feasible, risk = core.select_plan(s, rh, terms, gen)
        return vel, mean, l_idx, k_idx, score, feasible, risk


class ScriptedPlanner(_PlannerCore):
    """The planner as a TorchScript-able module (see the module docstring for
    the calling convention). Build with ``export_torchscript``."""

    def __init__(self, planner) -> None:
        super().__init__(planner, "torchscript")
        # False: every call runs under no_grad (a robot needs no autograd graph); set
        # ``module.differentiable = True`` after loading for gradients through the plan
        self.differentiable = False

    def _checked_out(self, out: Out, rh: torch.Tensor, rg: torch.Tensor) -> Out:
        vel, mean, l_idx, k_idx, score, feasible, risk = out
        names = ["velocity", "robot_mean", "score"]
        tensors = [vel, mean, score]
        for i in range(3):
            if not bool(torch.isfinite(tensors[i]).all()):
                raise ValueError("plan produced a non-finite " + names[i] + "; inputs: robot at "
                                 + _vals_str(rh[:, -1]) + ", goal " + _vals_str(rg) + " (please report this scene)")
        return out

    def forward(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                peds_mask: Optional[torch.Tensor] = None, peds_radius: Optional[torch.Tensor] = None) -> Out:
        """Plan one step in one scene: ``(m_r, 2), (2,), (n, m, 2), (n, m) bool, (n,)`` ->
        velocity ``(2,)``, robot_mean ``(T, 2)``, robot_basis ``()``, ped_bases ``(n,)``, score ``()``,
        feasible ``()`` bool, risk ``()``."""
        if self.differentiable:
            return self._one(self._planned(robot_history, robot_goal, peds_history, peds_mask, None, False,
                                           peds_radius))
        return self._one(self._planned_no_grad(robot_history, robot_goal, peds_history, peds_mask, None, False,
                                               peds_radius))

    def _planned_no_grad(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                         peds_mask: Optional[torch.Tensor], agent_mask: Optional[torch.Tensor], batched: bool,
                         peds_radius: Optional[torch.Tensor]) -> Out:
        # a separate method: TorchScript fails on a ``with`` block after an early return
        with torch.no_grad():
            out = self._planned(robot_history, robot_goal, peds_history, peds_mask, agent_mask, batched, peds_radius)
        return out

    def _one(self, out: Out) -> Out:
        vel, mean, l_idx, k_idx, score, feasible, risk = out
        return vel[0], mean[0], l_idx[0], k_idx[0], score[0], feasible[0], risk[0]

    def _planned(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                 peds_mask: Optional[torch.Tensor], agent_mask: Optional[torch.Tensor], batched: bool,
                 peds_radius: Optional[torch.Tensor]) -> Out:
        # planned in the robot's local frame (origin subtracted in float64), the mean returned in the world's
        dtype = self.robot_hyper.dtype
        rh, rg, ph, pm, agents, origin = check_tensors(robot_history, robot_goal, peds_history, peds_mask,
                                                       agent_mask, dtype, batched, True, self.history)
        radius = check_radius(peds_radius, agents, dtype, batched)
        vel, mean, l_idx, k_idx, score, feasible, risk = self._checked_out(self._plan(rh, rg, ph, pm, radius), rh,
                                                                           rg)
        mean = (mean.to(torch.float64) + origin.unsqueeze(1)).to(dtype)
        return vel, mean, l_idx, k_idx, score, feasible, risk

    @torch.jit.export
    def command(self, velocity: torch.Tensor, robot_history: torch.Tensor,
                robot_heading: Optional[torch.Tensor] = None) -> torch.Tensor:
        """The robot profile's command for a planned ``velocity`` (``robots.robot_command``):
        ``(vx, vy)`` limited by ``max_acceleration``, or ``(v, omega)`` for a unicycle."""
        return robot_command(velocity.to(self.robot_hyper.dtype), robot_history.to(self.robot_hyper.dtype),
                             robot_heading, self.kinematics, self.max_speed, self.max_acceleration,
                             self.max_angular_speed, self.dt)

    @torch.jit.export
    def plan_batch(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                   peds_mask: Optional[torch.Tensor] = None, agent_mask: Optional[torch.Tensor] = None,
                   peds_radius: Optional[torch.Tensor] = None) -> Out:
        """``B`` scenes padded to ``n`` pedestrians: ``(B, m_r, 2), (B, 2), (B, n, m, 2),
        (B, n, m) bool, (B, n) bool, (B, n)`` -> the outputs of ``forward`` with a leading ``B``."""
        if self.differentiable:
            return self._planned(robot_history, robot_goal, peds_history, peds_mask, agent_mask, True, peds_radius)
        return self._planned_no_grad(robot_history, robot_goal, peds_history, peds_mask, agent_mask, True,
                                     peds_radius)


class ExportPlanner(_PlannerCore):
    """The planner for ``torch.export`` (``export_program``); same calling
    convention as ``ScriptedPlanner.forward``.

    Fixed at export time (baked into the program): the configuration (overlap
    mode, selection ("star" only), radii, horizon, ...), the trained
    parameters, the dtype and the device (CPU). The history lengths have
    lower bounds: ``m >= history`` and ``m_r >= robot_history`` (the planner
    reads only the last ``history`` / ``robot_history`` steps anyway).
    Dynamic: ``n`` (0 allowed) and, above those bounds, ``m`` and ``m_r``.
    Validation: finiteness (of the whole robot history and goal and of the
    observed pedestrian entries) by ``torch._assert_async``, whose message
    names the argument but not the pedestrian or step (an exported graph
    cannot format tensor values into a message); shapes and dtypes by the
    program's input checks (torch.export's; ``load`` puts ``export_inputs``' one-line ones first).
    ``peds_mask`` is required; ``peds_radius`` ``(n,)`` is a fifth input only in programs exported
    with ``peds_radius=True``; there is no ``plan_batch``. The planning itself is the core's, run
    with ``PlanSettings.traceable`` (no Python branch on tensor values).
    """

    def __init__(self, planner) -> None:
        super().__init__(planner, "export")

    def forward(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                peds_mask: torch.Tensor, peds_radius: Optional[torch.Tensor] = None) -> Out:
        dtype = self.robot_hyper.dtype
        torch._assert_async(torch.isfinite(robot_history).all(), "robot_history: a step is not finite")
        torch._assert_async(torch.isfinite(robot_goal).all(), "robot_goal: is not finite")
        torch._assert_async((~peds_mask | torch.isfinite(peds_history).all(-1)).all(),
                            "peds_history: an observed entry (peds_mask True) is not finite; "
                            "mark missing observations False in peds_mask instead")
        # the last ``history`` / ``robot_history`` steps, gathered (a sliced view would make
        # torch.export specialise m); ``m >= history`` is guaranteed by the input spec
        m = peds_history.shape[1]
        m_r = robot_history.shape[0]
        dev = peds_history.device
        keep_r = torch.arange(self.robot_history, device=dev) + (m_r - self.robot_history)
        keep = torch.arange(self.history, device=dev) + (m - self.history)
        # the robot's local frame: the origin (its position now) subtracted in float64
        origin = robot_history[-1].to(torch.float64)
        rh = (robot_history.index_select(0, keep_r).to(torch.float64) - origin).to(dtype).unsqueeze(0)
        rg = (robot_goal.to(torch.float64) - origin).to(dtype).unsqueeze(0)
        ph = (peds_history.index_select(1, keep).to(torch.float64) - origin).to(dtype).unsqueeze(0)
        pm = peds_mask.index_select(1, keep).unsqueeze(0)
        ph = torch.where(pm.unsqueeze(-1), ph, torch.zeros_like(ph))
        radius: Optional[torch.Tensor] = None
        if peds_radius is not None:
            torch._assert_async((torch.isfinite(peds_radius) & (peds_radius >= 0.0)).all(),
                                "peds_radius: a radius is not finite or negative")
            radius = peds_radius.to(dtype).unsqueeze(0)
        vel, mean, l_idx, k_idx, score, feasible, risk = self._plan(rh, rg, ph, pm, radius)
        mean = (mean.to(torch.float64) + origin).to(dtype)
        torch._assert_async(torch.isfinite(vel).all() & torch.isfinite(mean).all() & torch.isfinite(score).all(),
                            "plan produced a non-finite velocity, robot_mean or score (please report this scene)")
        return vel[0], mean[0], l_idx[0], k_idx[0], score[0], feasible[0], risk[0]


# --------------------------------------------------------------- exporters
def _check_planner(planner) -> None:
    cfg = planner.config
    if cfg.overlap not in OVERLAP_MODES or cfg.pointwise_method not in POINTWISE_METHODS:
        raise ExportError(f"unknown overlap mode {cfg.overlap!r} / method {cfg.pointwise_method!r}")


def export_torchscript(planner):
    """``torch.jit.script`` of the planner (``torch.jit.ScriptModule``)."""
    _check_planner(planner)
    module = ScriptedPlanner(planner).eval()
    try:
        torch.jit.script(module.proposer)
    except Exception as err:  # noqa: BLE001 - re-raised with context
        raise ExportError(f"planner.proposer ({type(planner.proposer).__name__}) cannot be scripted with "
                          f"torch.jit.script; make its forward(history, mask, current, endpoint) -> "
                          f"(goals, log_prior) TorchScript-compatible. TorchScript said: {err}") from None
    return torch.jit.script(module)


def _export_example(planner, n: int = 3, peds_radius: bool = False) -> Tuple[torch.Tensor, ...]:
    cfg = planner.config
    from .scenes import random_scene

    rh, rg, ph, pm = random_scene(n, cfg.history, cfg.dt, seed=0, dtype=cfg.torch_dtype)
    if peds_radius:
        return rh[-cfg.history:], rg, ph, pm, torch.full([n], cfg.ped_radius, dtype=cfg.torch_dtype)
    return rh[-cfg.history:], rg, ph, pm


def export_program(planner, max_peds: int = 4096, optimise: bool = True, peds_radius: bool = False):
    """``torch.export.export`` of the planner (``torch.export.ExportedProgram``),
    ``n`` in ``[0, max_peds]`` dynamic; ``optimise``: with the exact graph passes
    of ``export_passes`` (constants folded, no-ops and duplicates removed);
    ``peds_radius``: the program takes each person's radius ``(n,)`` as a fifth
    input (else everybody has ``config.ped_radius``)."""
    _check_planner(planner)
    cfg = planner.config
    module = ExportPlanner(planner).eval()
    ex = _export_example(planner, peds_radius=peds_radius)
    n = torch.export.Dim("n", min=0, max=max_peds)
    m = torch.export.Dim("m", min=cfg.history, max=4096)
    m_r = torch.export.Dim("m_r", min=cfg.robot_history, max=4096)
    dyn = {"robot_history": {0: m_r}, "robot_goal": None, "peds_history": {0: n, 1: m}, "peds_mask": {0: n, 1: m}}
    if peds_radius:
        dyn["peds_radius"] = {0: n}
    with torch.no_grad():
        try:
            program = torch.export.export(module, ex, dynamic_shapes=dyn, strict=False)
        except Exception as err:  # noqa: BLE001 - re-raised with context
            raise ExportError(f"torch.export failed for this planner ({type(err).__name__}): {err}") from err
        return export_passes.optimise(program) if optimise else program


def compile_package(planner, path: str, max_peds: int = 4096, peds_radius: bool = False) -> str:
    """Compile ``planner`` into the AOTInductor package ``path`` (returned; ``export_aoti``;
    ``peds_radius``: as ``export_program``)."""
    if planner.config.selection != "star":
        raise ExportError(f"selection '{planner.config.selection}' cannot be exported with --format aoti "
                          f"(supported: star); re-export with --selection star")
    missing = export_aoti.compiler_missing()
    if missing is not None:
        raise ExportError(missing)
    program = export_program(planner, max_peds=max_peds, peds_radius=peds_radius)
    try:
        return export_aoti.compile_program(program, path, export_inputs.package_metadata(program))
    except Exception as err:  # noqa: BLE001 - re-raised with context
        raise ExportError(f"AOTInductor failed to compile the planner ({type(err).__name__}): {err}") from err


def save(planner, path: str, fmt: str = "torchscript", peds_radius: bool = False) -> None:
    """Export ``planner`` to ``path`` in format ``fmt`` (``peds_radius``: the ``export`` and
    ``aoti`` programs take each person's radius as a fifth input; TorchScript always may)."""
    if fmt == "torchscript":
        torch.jit.save(export_torchscript(planner), path)
    elif fmt == "export":
        torch.export.save(export_program(planner, peds_radius=peds_radius), path)
    elif fmt == "aoti":
        compile_package(planner, path, peds_radius=peds_radius)
    else:
        raise ExportError(f"unknown format {fmt!r} (valid: {', '.join(FORMATS)})")


def load(path: str):
    """Load an exported planner as a callable (any format; a ``torch.export`` program as
    ``export_passes.direct_module``, values identical to ``torch.export.load(path).module()``,
    with bad input refused in one line naming the argument: ``export_inputs``)."""
    try:
        return torch.jit.load(path)
    except Exception:  # noqa: BLE001 - not TorchScript: an AOTInductor package or torch.export
        if export_aoti.is_package(path):
            return export_inputs.guard_runner(export_aoti.load_package(path))
        program = torch.export.load(path)
        return export_inputs.guard(export_passes.direct_module(program), program)


from .parity import parity, parity_scene  # noqa: E402,F401  (sigp export --parity; re-exported)


# --------------------------------------------------------------------- CLI
def load_planner_for_export(checkpoint: Optional[str] = "default", robot: Optional[str] = None):
    """The planner a robot runs: ``SIGPPlanner.for_robot(robot, checkpoint)``, the
    robot profile ``robot`` (``None``: the default robot) with the crowd model of
    ``checkpoint`` (a path or a shipped name, ``"default"`` the default one; ``"none"``/``None``: the
    heuristic priors). A checkpoint's own robot side (fitted with a pedestrian as
    the robot) is never exported."""
    from .planner import SIGPPlanner

    ckpt = None if checkpoint is None or str(checkpoint).lower() in ("none", "heuristic") else str(checkpoint)
    return SIGPPlanner.for_robot(robot, checkpoint=ckpt)


def cmd_export(args) -> int:
    if not args.out and not args.parity:
        raise ValueError("give --out FILE (and/or --parity N)")
    if args.out:  # before loading and scripting: an unwritable --out is a one-line error (exit 2)
        from .output_paths import check_output_file

        check_output_file(args.out, "--out")  # OutputPathError is a ValueError
    try:
        planner = load_planner_for_export(args.checkpoint, args.robot)
    except OSError as err:
        raise ValueError(f"--checkpoint {args.checkpoint}: {err}") from None
    from .cli_types import planner_changes

    changes = planner_changes(args)
    if changes:
        planner = planner.replace(**changes)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = args.out or os.path.join(tmp, "planner." + ("pt" if args.format == "torchscript" else "pt2"))
            t0 = time.perf_counter()
            save(planner, path, args.format, peds_radius=args.peds_radius)
            cfg = planner.config
            print(f"exported ({args.format}) to {path} in {time.perf_counter() - t0:.1f} s "
                  f"[robot {planner.profile.name}: radius {cfg.robot_radius} m, max speed {cfg.max_speed} m/s, "
                  f"margin {cfg.safety_margin} m; crowd model {args.checkpoint}; contact limit "
                  f"{cfg.max_collision_prob:g} within {cfg.safety_horizon:g} s; overlap "
                  f"{cfg.overlap}/{cfg.pointwise_method}, selection {cfg.selection}]", file=sys.stderr)
            if not args.parity:
                return 0
            module = load(path)
            log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
            res = parity(planner, module, args.parity, seed=args.seed, max_n=args.max_peds,
                         fixed_history=args.format != "torchscript", progress=log,
                         peds_radius=args.peds_radius)
    except ExportError as err:
        raise ValueError(str(err)) from None
    finally:
        torch.set_num_threads(threads)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        e = res["max_rel_err"]
        print(f"parity ({args.format}) on {res['scenes']} scenes (n in 0..{args.max_peds}, random masks): "
              f"{'PASS' if res['ok'] else 'FAIL'}: {res['mismatching']} mismatching; max rel. error "
              f"velocity {e['velocity']:.2e}, robot_mean {e['robot_mean']:.2e}, score {e['score']:.2e} "
              f"(tolerance {res['rtol']:g}); median after the first plan: eager {res['eager_ms_per_plan']:.2f} ms, "
              f"exported {res['module_ms_per_plan']:.2f} ms (first: {res['eager_first_ms']:.0f} and "
              f"{res['module_first_ms']:.0f} ms)")
        for line in res["mismatches"]:
            print("  " + line)
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    from .cli import main as _sigp  # one parser: python -m sigp_torch.export = sigp export

    sys.exit(_sigp(["export", *sys.argv[1:]]))
