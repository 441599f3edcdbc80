"""Export a trained ``SIGPPlanner`` as a self-contained module (``sigp export``).

::

    sigp export [--checkpoint PATH] --out planner.pt [--format torchscript|export]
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
    finiteness errors do not name the pedestrian/step.

Calling convention (float32 unless the planner's dtype is float64; other real
dtypes are converted)::

    velocity, robot_mean, robot_basis, ped_bases, score = module(
        robot_history,  # (m_r, 2) the robot's past positions, oldest first, dt apart; last row = now
        robot_goal,     # (2,)
        peds_history,   # (n, m, 2) pedestrians' past positions, last column = now; n = 0 allowed
        peds_mask)      # (n, m) bool, True where observed (masked entries may hold anything, even NaN);
                        # TorchScript: optional, default all observed
    # velocity (2,) m/s with |v| <= max_speed; robot_mean (T, 2) the chosen robot basis' mean;
    # robot_basis () int64 in [0, L); ped_bases (n,) int64 in [0, K), -1 for a pedestrian
    # never observed; score () log alpha of the chosen joint basis.

    velocity, robot_mean, robot_basis, ped_bases, score = module.plan_batch(
        robot_history,  # (B, m_r, 2)
        robot_goal,     # (B, 2)
        peds_history,   # (B, n, m, 2), padded to the largest crowd
        peds_mask,      # (B, n, m) bool (or None)
        agent_mask)     # (B, n) bool, False = padding (or None)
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
import argparse
import contextlib
import copy
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from typing import Dict, Iterator, List, Optional, Tuple

import torch
from torch import nn

from . import overlap as _overlap
from . import posterior as _posterior
from .bases import Bases, constant_velocity_estimate_hyper, pedestrian_bases_hyper, robot_bases_hyper
from .config import OVERLAP_MODES, POINTWISE_METHODS, SELECTION_MODES, SIGPConfig
from .numerics import eps, jitter
from .overlap import (_reach_for, _table_b_max, log_noncollision_normalised, log_noncollision_table,
                      log_noncollision_small_radius, log_overlap_marginals, log_overlap_paper_joint,
                      noncollision_table, refine_steps)
from .select import argmax_star, select_sampled

FORMATS = ("torchscript", "export")
#: Selection modes the exported module supports, per format.
SUPPORTED_SELECTION = {"torchscript": ("star", "sampled"), "export": ("star",)}

Out = Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class ExportError(RuntimeError):
    """The planner cannot be exported as asked (the message says why)."""


# ------------------------------------------------------------------ helpers
def _plain(v):
    """A config value as a TorchScript-typed attribute: numbers in tuples become floats."""
    if isinstance(v, tuple):
        return [_plain(x) if isinstance(x, tuple) else float(x) for x in v]
    return v


def _shape_str(shape: List[int]) -> str:
    if len(shape) == 1:
        return "(" + str(shape[0]) + ",)"
    return "(" + ", ".join([str(s) for s in shape]) + ")"


def _vals_str(t: torch.Tensor) -> str:
    vals: List[float] = t.reshape(-1).tolist()
    return "[" + ", ".join([str(v) for v in vals]) + "]"


def _dtype_str(d: torch.dtype) -> str:
    """``str(dtype)`` (TorchScript prints a dtype as its number)."""
    if d == torch.float32:
        return "torch.float32"
    if d == torch.float64:
        return "torch.float64"
    if d == torch.float16:
        return "torch.float16"
    if d == torch.bfloat16:
        return "torch.bfloat16"
    if d == torch.bool:
        return "torch.bool"
    if d == torch.uint8:
        return "torch.uint8"
    if d == torch.int8:
        return "torch.int8"
    if d == torch.int16:
        return "torch.int16"
    if d == torch.int32:
        return "torch.int32"
    if d == torch.int64:
        return "torch.int64"
    if d == torch.complex64:
        return "torch.complex64"
    if d == torch.complex128:
        return "torch.complex128"
    return "dtype " + str(d)


def _real(t: torch.Tensor, name: str, dtype: torch.dtype) -> torch.Tensor:
    if t.dtype == torch.bool or t.is_complex():
        raise ValueError(name + ": expected real numbers, got dtype " + _dtype_str(t.dtype))
    return t.to(dtype)


def _first_bad(bad: torch.Tensor) -> List[int]:
    idx: List[int] = torch.nonzero(bad)[0].tolist()
    return idx


def _check_scene(rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: Optional[torch.Tensor],
                 am: Optional[torch.Tensor], dtype: torch.dtype, batched: bool
                 ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """TorchScript twin of ``validate.check_scene`` (same checks and messages).

    Returns robot history, goal, pedestrian history (masked entries zeroed)
    and mask, each with a leading batch dim.
    """
    pre = "scene " if batched else ""
    lead = 1 if batched else 0
    rh = _real(rh, "robot_history", dtype)
    rg = _real(rg, "robot_goal", dtype)
    ph = _real(ph, "peds_history", dtype)
    if not batched:
        rh = rh.unsqueeze(0)
        rg = rg.unsqueeze(0)
        ph = ph.unsqueeze(0)
    if rh.dim() != 3 or rh.shape[-1] != 2 or rh.shape[-2] < 1:
        raise ValueError("robot_history: expected shape " + ("(B, m, 2)" if batched else "(m, 2)")
                         + " with m >= 1, got " + _shape_str(rh.shape[1 - lead:]))
    bsz = rh.shape[0]
    if rg.dim() != 2 or rg.shape[0] != bsz or rg.shape[1] != 2:
        raise ValueError("robot_goal: expected shape " + ("(B, 2)" if batched else "(2,)") + ", got "
                         + _shape_str(rg.shape[1 - lead:]))
    if ph.numel() == 0 and ph.dim() < 4:
        ph = ph.reshape(bsz, 0, rh.shape[1], 2)
    if ph.dim() != 4 or ph.shape[-1] != 2 or ph.shape[0] != bsz or ph.shape[-2] < 1:
        raise ValueError("peds_history: expected shape " + ("(B, n, m, 2)" if batched else "(n, m, 2)")
                         + ", got " + _shape_str(ph.shape[1 - lead:]))
    n = ph.shape[1]
    m = ph.shape[2]
    bad = ~torch.isfinite(rh).all(-1)
    if bool(bad.any()):
        ix = _first_bad(bad)
        raise ValueError("robot_history: " + (pre + str(ix[0]) + ", " if batched else "") + "step "
                         + str(ix[1]) + " is not finite: " + _vals_str(rh[ix[0], ix[1]]))
    bad = ~torch.isfinite(rg).all(-1)
    if bool(bad.any()):
        ix = _first_bad(bad)
        raise ValueError("robot_goal: " + (pre + str(ix[0]) + " " if batched else "") + "is not finite: "
                         + _vals_str(rg[ix[0]]))
    want = [bsz, n, m] if batched else [n, m]
    if pm is None:
        mask = torch.ones([bsz, n, m], dtype=torch.bool, device=ph.device)
    else:
        mask = pm
        if not batched:
            mask = mask.unsqueeze(0)
        if mask.dtype != torch.bool:
            raise ValueError("peds_mask: expected a bool tensor (True = observed), got dtype "
                             + _dtype_str(mask.dtype))
        if mask.numel() == 0 and n == 0:
            mask = mask.reshape(bsz, 0, m)
        if mask.dim() != 3 or mask.shape[0] != bsz or mask.shape[1] != n or mask.shape[2] != m:
            raise ValueError("peds_mask: expected shape " + _shape_str(want) + " matching peds_history, got "
                             + _shape_str(mask.shape[1 - lead:]))
    if am is not None:
        if am.dtype != torch.bool or am.dim() != 2 or am.shape[0] != bsz or am.shape[1] != n:
            raise ValueError("agent_mask: expected a bool tensor of shape " + _shape_str([bsz, n]) + ", got "
                             + _dtype_str(am.dtype) + " " + _shape_str(am.shape))
        mask = mask & am.unsqueeze(-1)
    bad = mask & ~torch.isfinite(ph).all(-1)
    if bool(bad.any()):
        ix = _first_bad(bad)
        where = (pre + str(ix[0]) + ", " if batched else "") + "pedestrian " + str(ix[1]) + ", step " + str(ix[2])
        raise ValueError("peds_history: " + where + " is not finite (" + _vals_str(ph[ix[0], ix[1], ix[2]])
                         + "); mark missing observations False in peds_mask instead")
    ph = torch.where(mask.unsqueeze(-1), ph, torch.zeros_like(ph))
    return rh, rg, ph, mask


# ------------------------------------------------------ torch.export twins
# ``torch.export`` cannot trace Python control flow on tensor values (``if
# bool(t.any())``, ``raise``), so these replace the three places of the eager
# path that have it. They compute the same values; they are also plain eager
# code (used only while tracing for ``torch.export``).
def _per_step_export(a: torch.Tensor, b: torch.Tensor, method: str, table: Optional[torch.Tensor]) -> torch.Tensor:
    """``overlap._per_step`` (which no longer branches on tensor values)."""
    return _overlap._per_step(a, b, method, table)


def log_overlap_marginals_export(mean_a: torch.Tensor, var_a: torch.Tensor, mean_b: torch.Tensor,
                                 var_b: torch.Tensor, radius: float, mode: str, method: str,
                                 table: Optional[torch.Tensor], sparse: bool = True) -> torch.Tensor:
    """``overlap.log_overlap_marginals`` for ``torch.export``: the same sparse
    skip of far pairs (``nonzero`` gives a data-dependent number of near
    pairs, which ``torch.export`` supports) or, with ``sparse=False``, a
    dense mask (every pair evaluated, far steps set to 0: same values, slower)."""
    diff = mean_a - mean_b
    gap = torch.sqrt((diff * diff).sum(-1))
    var = var_a + var_b
    gap, var = torch.broadcast_tensors(gap, var)
    if mode == "pointwise":
        sd = torch.sqrt(var.clamp_min(eps(var.dtype)))
        inv = 1.0 / sd
        if not sparse:
            return _per_step_export(gap * inv, inv * radius, method, table).sum(-1)
        a = (gap * inv).flatten(0, -2)  # shape: (P, T)
        b = (inv * radius).flatten(0, -2)
        near = ((a - b) < _reach_for(method)).any(-1)  # shape: (P,)
        idx = torch.nonzero(near).squeeze(-1)
        vals = _per_step_export(a.index_select(0, idx), b.index_select(0, idx), method, table).sum(-1)
        out = torch.zeros(a.shape[0], dtype=a.dtype, device=a.device).index_copy(0, idx, vals)
        return out.reshape(gap.shape[:-1])
    if mode == "small-radius":
        return log_noncollision_small_radius(gap, var, radius).sum(-1)
    raise ValueError("mode '" + mode + "' needs full covariances")


def cholesky_jitter_export(matrix: torch.Tensor) -> torch.Tensor:
    """``numerics.cholesky_jitter`` without control flow: all four attempts of
    its jitter schedule (base, then x10 up to three times, one jitter for the
    whole batch) are factorised and the first that succeeds for every matrix
    is taken, i.e. the same result; when none does the result is NaN (caught
    by the module's final finiteness assert) instead of an exception."""
    c = matrix.shape[-1]
    scale = torch.diagonal(matrix, dim1=-2, dim2=-1).mean(-1).clamp_min(1.0)  # shape: (...)
    eye = torch.eye(c, dtype=matrix.dtype, device=matrix.device)
    base = jitter(matrix.dtype)
    chols: List[torch.Tensor] = []
    oks: List[torch.Tensor] = []
    first_attempt = 0 if matrix.dtype == torch.float64 else 1  # as numerics.cholesky_jitter
    for attempt in range(first_attempt, 5):
        j = base * (10.0 ** (attempt - 1)) if attempt > 0 else 0.0
        chol, info = torch.linalg.cholesky_ex(matrix + (j * scale)[..., None, None] * eye)
        chols.append(chol)
        oks.append((info == 0).all())
    ok = torch.stack(oks)  # shape: (attempts,)
    first = torch.argmax(ok.to(torch.int32)).unsqueeze(0)  # first success (argmax: first maximum)
    chol = torch.stack(chols).index_select(0, first).squeeze(0)
    return torch.where(ok.any(), chol, torch.full_like(chol, float("nan")))


@contextlib.contextmanager
def _export_friendly_cholesky() -> Iterator[None]:
    """While tracing for ``torch.export``, route ``posterior.gp_condition_hyper``
    through ``cholesky_jitter_export`` (its own retry loop reads tensor values
    in Python, which ``torch.export`` cannot trace)."""
    original = _posterior.cholesky_jitter
    _posterior.cholesky_jitter = cholesky_jitter_export
    try:
        yield
    finally:
        _posterior.cholesky_jitter = original


# ------------------------------------------------------------------ modules
class _PlannerCore(nn.Module):
    """Trained parameters (buffers), configuration (attributes) and the
    inference path of ``SIGPPlanner._plan_checked``, for scripting/export."""

    def __init__(self, planner, fmt: str) -> None:
        super().__init__()
        cfg: SIGPConfig = planner.config
        if cfg.selection not in SUPPORTED_SELECTION[fmt]:
            raise ExportError(f"selection '{cfg.selection}' cannot be exported with --format {fmt} "
                              f"(supported: {', '.join(SUPPORTED_SELECTION[fmt])}); "
                              f"re-export with --selection star")
        dt = cfg.torch_dtype
        with torch.no_grad():
            def buf(name: str, t: torch.Tensor) -> None:
                self.register_buffer(name, t.detach().to(dt).clone().contiguous())

            buf("robot_hyper", planner.robot_kernel.hyper())
            buf("ped_hyper", planner.ped_kernel.hyper())
            buf("robot_flex", planner.robot_flex())
            buf("ped_flex", planner.ped_flex())
            buf("robot_log_flex_prior", torch.log_softmax(planner.robot_flex_logits, -1))
            buf("ped_log_flex_prior", torch.log_softmax(planner.ped_flex_logits, -1))
            buf("robot_speeds", planner.robot_speeds)
            buf("robot_laterals", planner.robot_laterals)
            buf("noncollision_table", noncollision_table(dt, torch.device("cpu")))
        proposer = copy.deepcopy(planner.proposer).eval()
        for p in proposer.parameters():
            p.requires_grad_(False)
        self.proposer = proposer
        # configuration, as plain attributes (readable after loading, from C++ too);
        # tuples become lists (of lists) of floats; robot_speeds/robot_laterals are the buffers
        for f in dataclasses.fields(cfg):
            if f.name in self._buffers:
                continue
            setattr(self, f.name, _plain(getattr(cfg, f.name)))
        self.contact_distance = float(cfg.contact_distance)
        self.num_robot_bases = int(cfg.num_robot_bases)
        self.num_ped_bases = int(cfg.num_ped_bases)
        self.config_json = json.dumps(cfg.to_dict(), sort_keys=True)
        self.format = fmt

    def _log_lambda(self, robot: Bases, peds: Bases) -> torch.Tensor:
        """``SIGPPlanner.log_lambda``: ``(B, L, n, K)``."""
        rm = robot.mean.unsqueeze(-3).unsqueeze(-3)  # shape: (B, L, 1, 1, T, 2)
        pm = peds.mean.unsqueeze(-5)  # shape: (B, 1, n, K, T, 2)
        if self.overlap == "paper-joint":
            return log_overlap_paper_joint(rm, robot.cov.unsqueeze(-3).unsqueeze(-3), pm, peds.cov.unsqueeze(-5))
        table: Optional[torch.Tensor] = None
        if self.pointwise_method == "table":
            table = self.noncollision_table
        r_mean, r_var = refine_steps(robot.mean, robot.var, self.overlap_substeps)
        p_mean, p_var = refine_steps(peds.mean, peds.var, self.overlap_substeps)
        rm = r_mean.unsqueeze(-3).unsqueeze(-3)  # shape: (B, L, 1, 1, T', 2)
        pm = p_mean.unsqueeze(-5)  # shape: (B, 1, n, K, T', 2)
        rv = r_var.unsqueeze(-2).unsqueeze(-2)  # shape: (B, L, 1, 1, T')
        pv = p_var.unsqueeze(-4)  # shape: (B, 1, n, K, T')
        return self._marginals(rm, rv, pm, pv, table)

    def _marginals(self, rm: torch.Tensor, rv: torch.Tensor, pm: torch.Tensor, pv: torch.Tensor,
                   table: Optional[torch.Tensor]) -> torch.Tensor:
        return log_overlap_marginals(rm, rv, pm, pv, self.contact_distance, self.overlap, self.pointwise_method,
                                     table)

    def _select(self, robot: Bases, peds: Bases, log_lam: torch.Tensor, valid: torch.Tensor
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self.selection == "star":
            return argmax_star(robot.log_w, peds.log_w, log_lam, valid)
        if self.selection == "sampled":
            # stateless: a generator seeded with ``seed`` on every call (the
            # eager planner's generator instead carries over between calls)
            gen = torch.Generator()
            gen.manual_seed(self.seed)
            return select_sampled(robot.log_w, peds.log_w, log_lam, self.num_samples, gen, valid)
        raise ValueError("selection '" + self.selection + "' is not supported by the exported module "
                         "(supported: 'star', 'sampled')")

    def _plan(self, rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: torch.Tensor) -> Out:
        """``SIGPPlanner._plan_checked`` on checked ``(B, ...)`` inputs."""
        m = min(self.history, ph.shape[-2])
        pm = pm[..., -m:]
        ph = ph[..., -m:, :]
        valid = pm.any(-1)  # shape: (B, n)
        m_r = min(self.robot_history, rh.shape[-2])
        robot = robot_bases_hyper(self.robot_hyper, rh[..., -m_r:, :], rg, self.dt, self.horizon, self.max_speed,
                                  self.robot_speeds, self.robot_laterals, self.robot_goal_noise,
                                  self.robot_via_noise, self.robot_flex, self.robot_log_flex_prior,
                                  self.robot_progress_weight)
        current, endpoint = constant_velocity_estimate_hyper(self.ped_hyper, ph, pm, self.dt, self.horizon)
        goals, log_prior = self.proposer(ph, pm, current, endpoint)
        peds = pedestrian_bases_hyper(self.ped_hyper, ph, pm, self.dt, self.horizon, goals, self.ped_goal_noise,
                                      self.ped_flex, self.ped_log_flex_prior, log_prior)
        log_lam = self.interaction_weight * self._log_lambda(robot, peds)  # shape: (B, L, n, K)
        l_idx, k_idx, score = self._select(robot, peds, log_lam, valid)
        ar = torch.arange(rh.shape[0], device=rh.device)
        mean = robot.mean[ar, l_idx]  # shape: (B, T, 2)
        vel = (mean[:, 0] - rh[:, -1]) / self.dt
        speed = torch.sqrt((vel * vel).sum(-1, keepdim=True))
        vel = vel * (self.max_speed / speed.clamp_min(self.max_speed))
        return vel, mean, l_idx, k_idx, score


class ScriptedPlanner(_PlannerCore):
    """The planner as a TorchScript-able module (see the module docstring for
    the calling convention). Build with ``export_torchscript``."""

    def __init__(self, planner) -> None:
        super().__init__(planner, "torchscript")

    def _checked_out(self, out: Out, rh: torch.Tensor, rg: torch.Tensor) -> Out:
        vel, mean, l_idx, k_idx, score = out
        names = ["velocity", "robot_mean", "score"]
        tensors = [vel, mean, score]
        for i in range(3):
            if not bool(torch.isfinite(tensors[i]).all()):
                raise ValueError("plan produced a non-finite " + names[i] + "; inputs: robot at "
                                 + _vals_str(rh[:, -1]) + ", goal " + _vals_str(rg) + " (please report this scene)")
        return out

    def forward(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                peds_mask: Optional[torch.Tensor] = None) -> Out:
        """Plan one step in one scene: ``(m_r, 2), (2,), (n, m, 2), (n, m) bool`` ->
        velocity ``(2,)``, robot_mean ``(T, 2)``, robot_basis ``()``, ped_bases ``(n,)``, score ``()``."""
        rh, rg, ph, pm = _check_scene(robot_history, robot_goal, peds_history, peds_mask, None,
                                      self.robot_hyper.dtype, False)
        vel, mean, l_idx, k_idx, score = self._checked_out(self._plan(rh, rg, ph, pm), rh, rg)
        return vel[0], mean[0], l_idx[0], k_idx[0], score[0]

    @torch.jit.export
    def plan_batch(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                   peds_mask: Optional[torch.Tensor] = None, agent_mask: Optional[torch.Tensor] = None) -> Out:
        """``B`` scenes padded to ``n`` pedestrians: ``(B, m_r, 2), (B, 2), (B, n, m, 2),
        (B, n, m) bool, (B, n) bool`` -> the outputs of ``forward`` with a leading ``B``."""
        rh, rg, ph, pm = _check_scene(robot_history, robot_goal, peds_history, peds_mask, agent_mask,
                                      self.robot_hyper.dtype, True)
        return self._checked_out(self._plan(rh, rg, ph, pm), rh, rg)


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
    program's input checks (torch.export's own messages). ``peds_mask`` is
    required; there is no ``plan_batch``. The three data-dependent branches of
    the eager path are rewritten without Python control flow (same values):
    ``log_overlap_marginals_export``, ``_per_step_export``,
    ``cholesky_jitter_export``.
    """

    def __init__(self, planner, sparse_overlap: bool = True) -> None:
        super().__init__(planner, "export")
        self.sparse_overlap = bool(sparse_overlap)

    def _marginals(self, rm: torch.Tensor, rv: torch.Tensor, pm: torch.Tensor, pv: torch.Tensor,
                   table: Optional[torch.Tensor]) -> torch.Tensor:
        return log_overlap_marginals_export(rm, rv, pm, pv, self.contact_distance, self.overlap,
                                            self.pointwise_method, table, self.sparse_overlap)

    def forward(self, robot_history: torch.Tensor, robot_goal: torch.Tensor, peds_history: torch.Tensor,
                peds_mask: torch.Tensor) -> Out:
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
        rh = robot_history.index_select(0, keep_r).to(dtype).unsqueeze(0)
        rg = robot_goal.to(dtype).unsqueeze(0)
        ph = peds_history.index_select(1, keep).to(dtype).unsqueeze(0)
        pm = peds_mask.index_select(1, keep).unsqueeze(0)
        ph = torch.where(pm.unsqueeze(-1), ph, torch.zeros_like(ph))
        vel, mean, l_idx, k_idx, score = self._plan(rh, rg, ph, pm)
        torch._assert_async(torch.isfinite(vel).all() & torch.isfinite(mean).all() & torch.isfinite(score).all(),
                            "plan produced a non-finite velocity, robot_mean or score (please report this scene)")
        return vel[0], mean[0], l_idx[0], k_idx[0], score[0]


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


def _export_example(planner, n: int = 3) -> Tuple[torch.Tensor, ...]:
    cfg = planner.config
    from .scenes import random_scene

    rh, rg, ph, pm = random_scene(n, cfg.history, cfg.dt, seed=0, dtype=cfg.torch_dtype)
    return rh[-cfg.history:], rg, ph, pm


def export_program(planner, max_peds: int = 4096):
    """``torch.export.export`` of the planner (``torch.export.ExportedProgram``),
    ``n`` in ``[0, max_peds]`` dynamic."""
    _check_planner(planner)
    cfg = planner.config
    module = ExportPlanner(planner).eval()
    ex = _export_example(planner)
    n = torch.export.Dim("n", min=0, max=max_peds)
    m = torch.export.Dim("m", min=cfg.history, max=4096)
    m_r = torch.export.Dim("m_r", min=cfg.robot_history, max=4096)
    dyn = {"robot_history": {0: m_r}, "robot_goal": None, "peds_history": {0: n, 1: m}, "peds_mask": {0: n, 1: m}}
    with torch.no_grad(), _export_friendly_cholesky():
        try:
            return torch.export.export(module, ex, dynamic_shapes=dyn, strict=False)
        except Exception as err:  # noqa: BLE001 - re-raised with context
            raise ExportError(f"torch.export failed for this planner ({type(err).__name__}): {err}") from err


def save(planner, path: str, fmt: str = "torchscript") -> None:
    """Export ``planner`` to ``path`` in format ``fmt``."""
    if fmt == "torchscript":
        torch.jit.save(export_torchscript(planner), path)
    elif fmt == "export":
        torch.export.save(export_program(planner), path)
    else:
        raise ExportError(f"unknown format {fmt!r} (valid: {', '.join(FORMATS)})")


def load(path: str):
    """Load an exported planner as a callable (either format)."""
    try:
        return torch.jit.load(path)
    except Exception:  # noqa: BLE001 - not TorchScript: try torch.export
        return torch.export.load(path).module()


# ------------------------------------------------------------------ parity
def parity_scene(gen: torch.Generator, n: int, dtype: torch.dtype = torch.float32, history: int = 8,
                 m: Optional[int] = None, m_r: Optional[int] = None, dt: float = 0.4):
    """A random scene: robot pose, goal and speed random; ``n`` pedestrians on
    noisy straight or curving lines within ~6 m; masks random (all observed,
    seen late, holes, lost, never seen); masked entries hold NaN or junk.
    ``m``/``m_r`` default to random history lengths around ``history``."""
    def u(*shape):
        return torch.rand(shape, generator=gen, dtype=torch.float64)

    def ri(lo: int, hi: int) -> int:
        return int(torch.randint(lo, hi + 1, (1,), generator=gen))

    m = ri(1, history + 2) if m is None else m
    m_r = ri(1, history + 2) if m_r is None else m_r
    t_r = torch.arange(m_r, dtype=torch.float64) * dt - (m_r - 1) * dt
    head = u(1) * 2 * math.pi
    sp = u(1) * 1.2
    pos = (u(2) * 2 - 1) * 3
    d = torch.cat((torch.cos(head), torch.sin(head)))
    robot = pos + d * sp * t_r.unsqueeze(-1) + 0.01 * torch.randn((m_r, 2), generator=gen, dtype=torch.float64)
    goal = pos + (u(2) * 2 - 1) * 10.0
    if ri(0, 9) == 0:
        goal = robot[-1].clone()  # already there
    t = torch.arange(m, dtype=torch.float64) * dt - (m - 1) * dt
    p0 = pos + (u(n, 2) * 2 - 1) * 6.0
    hd = u(n) * 2 * math.pi
    turn = (u(n) - 0.5) * 0.6
    spd = u(n) * 1.8
    ang = hd.unsqueeze(-1) + turn.unsqueeze(-1) * t.view(1, -1)
    vel = torch.stack((torch.cos(ang), torch.sin(ang)), -1) * spd.view(-1, 1, 1)
    peds = p0.view(n, 1, 2) + vel * t.view(1, -1, 1) + 0.03 * torch.randn((n, m, 2), generator=gen, dtype=torch.float64)
    mask = torch.ones(n, m, dtype=torch.bool)
    for i in range(n):
        kind = ri(0, 9)
        if kind == 1:
            mask[i, : ri(1, m)] = False  # seen late
        elif kind == 2:
            mask[i] = u(m) > 0.4  # holes
        elif kind == 3:
            mask[i, m - ri(1, m):] = False  # lost
        elif kind == 4:
            mask[i] = False  # never seen
    junk = torch.where(u(n, m, 1) < 0.5, torch.full((n, m, 2), float("nan"), dtype=torch.float64),
                       (u(n, m, 2) - 0.5) * 1e3)
    peds = torch.where(mask.unsqueeze(-1), peds, junk)
    return robot.to(dtype), goal.to(dtype), peds.to(dtype), mask


def _close(a: torch.Tensor, b: torch.Tensor, rtol: float) -> Tuple[bool, float]:
    """``|a - b| <= rtol * max(|b|, 1)`` elementwise; returns (ok, max relative error)."""
    a = a.double()
    b = b.double()
    err = ((a - b).abs() / b.abs().clamp_min(1.0))
    worst = float(err.max()) if err.numel() else 0.0
    return bool(worst <= rtol), worst


def parity(planner, module, scenes: int = 1000, seed: int = 0, max_n: int = 40, rtol: float = 1e-5,
           fixed_history: bool = False, progress=None, min_n: int = 0) -> Dict:
    """Compare ``module`` (exported) with ``planner.plan`` on random scenes.

    Returns a dict: scenes, mismatches (list of descriptions, first 10),
    max relative errors of velocity / robot_mean / score, ok. With
    ``fixed_history`` the histories have at least ``history`` /
    ``robot_history`` steps (what ``torch.export`` programs accept).
    """
    cfg = planner.config
    gen = torch.Generator().manual_seed(seed)
    worst = {"velocity": 0.0, "robot_mean": 0.0, "score": 0.0}
    bad: List[str] = []
    n_bad = 0
    eager_s = 0.0
    mod_s = 0.0
    for s in range(scenes):
        n = int(torch.randint(min_n, max_n + 1, (1,), generator=gen))
        kw = {}
        if fixed_history:
            kw = {"m": cfg.history + int(torch.randint(0, 3, (1,), generator=gen)),
                  "m_r": cfg.robot_history + int(torch.randint(0, 3, (1,), generator=gen))}
        rh, rg, ph, pm = parity_scene(gen, n, cfg.torch_dtype, cfg.history, dt=cfg.dt, **kw)
        if cfg.selection == "sampled":
            planner._generator.manual_seed(cfg.seed)  # the exported module is stateless
        t0 = time.perf_counter()
        ref = planner.plan(rh, rg, ph, pm)
        t1 = time.perf_counter()
        vel, mean, l_idx, k_idx, score = module(rh, rg, ph, pm)
        t2 = time.perf_counter()
        eager_s += t1 - t0
        mod_s += t2 - t1
        why = []
        if int(l_idx) != int(ref.robot_basis):
            why.append(f"robot basis {int(l_idx)} != {int(ref.robot_basis)}")
        if k_idx.shape != ref.ped_bases.shape or not torch.equal(k_idx, ref.ped_bases):
            why.append("pedestrian bases differ")
        for name, got, want in (("velocity", vel, ref.velocity), ("robot_mean", mean, ref.robot_mean),
                                ("score", score, ref.score)):
            if got.shape != want.shape:
                why.append(f"{name} shape {tuple(got.shape)} != {tuple(want.shape)}")
                continue
            ok, err = _close(got, want, rtol)
            worst[name] = max(worst[name], err)
            if not ok:
                why.append(f"{name} rel. error {err:.3g}")
        if why:
            n_bad += 1
            if len(bad) < 10:
                bad.append(f"scene {s} (n={n}): " + "; ".join(why))
        if progress is not None and (s + 1) % 100 == 0:
            progress(f"parity: {s + 1}/{scenes} scenes, {n_bad} mismatching")
    return {"scenes": scenes, "mismatching": n_bad, "mismatches": bad, "max_rel_err": worst, "rtol": rtol,
            "ok": n_bad == 0, "eager_ms_per_plan": 1e3 * eager_s / max(1, scenes),
            "module_ms_per_plan": 1e3 * mod_s / max(1, scenes)}


# --------------------------------------------------------------------- CLI
def load_planner_for_export(checkpoint: Optional[str]):
    """The planner to export: ``checkpoint.load_planner(checkpoint)``
    (``None``: the shipped default). Until checkpoints exist in this build
    (no ``sigp_torch.checkpoint``, or no shipped default file), no path gives
    the untrained default planner ``SIGPPlanner(SIGPConfig())`` and a path is
    an error."""
    from .planner import SIGPPlanner

    try:
        from .checkpoint import load_planner
    except ModuleNotFoundError as err:
        if err.name != __package__ + ".checkpoint":
            raise
        if checkpoint:
            raise ValueError(f"--checkpoint {checkpoint}: checkpoints are not available in this build "
                             f"(sigp_torch.checkpoint is missing)") from None
        return SIGPPlanner(SIGPConfig())
    if checkpoint:
        return load_planner(checkpoint)
    try:
        return load_planner(None)
    except FileNotFoundError as err:
        print(f"sigp export: {err}; exporting the untrained default planner", file=sys.stderr)
        return SIGPPlanner(SIGPConfig())


def _configure(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--checkpoint", help="planner checkpoint (default: the shipped default planner)")
    parser.add_argument("--out", help="output file (.pt for torchscript, .pt2 for export)")
    parser.add_argument("--format", choices=FORMATS, default="torchscript")
    parser.add_argument("--overlap", choices=OVERLAP_MODES, help="override the checkpoint's overlap mode")
    parser.add_argument("--pointwise-method", dest="pointwise_method", choices=POINTWISE_METHODS)
    parser.add_argument("--selection", choices=SELECTION_MODES, help="override the checkpoint's selection mode")
    parser.add_argument("--parity", type=int, metavar="N", default=0,
                        help="check the exported module against SIGPPlanner.plan on N random scenes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the parity scenes")
    parser.add_argument("--max-peds", dest="max_peds", type=int, default=40, help="parity scenes: n in [0, max]")
    parser.add_argument("--json", action="store_true", help="print the parity result as JSON")
    parser.set_defaults(func=cmd_export)
    return parser


def add_subcommands(subparsers) -> None:
    """Add ``sigp export`` to the ``sigp`` command line."""
    p = subparsers.add_parser("export", help="export the planner as TorchScript (or torch.export) for deployment",
                              description=__doc__.split("\n\n")[0])
    _configure(p)


def cmd_export(args) -> int:
    if not args.out and not args.parity:
        raise ValueError("give --out FILE (and/or --parity N)")
    try:
        planner = load_planner_for_export(args.checkpoint)
    except OSError as err:
        raise ValueError(f"--checkpoint {args.checkpoint}: {err}") from None
    changes = {k: getattr(args, k) for k in ("overlap", "selection", "pointwise_method") if getattr(args, k, None)}
    if changes:
        planner = planner.replace(**changes)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = args.out or os.path.join(tmp, "planner." + ("pt" if args.format == "torchscript" else "pt2"))
            t0 = time.perf_counter()
            save(planner, path, args.format)
            cfg = planner.config
            print(f"exported ({args.format}) to {path} in {time.perf_counter() - t0:.1f} s "
                  f"[overlap {cfg.overlap}/{cfg.pointwise_method}, selection {cfg.selection}]", file=sys.stderr)
            if not args.parity:
                return 0
            module = load(path)
            log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
            res = parity(planner, module, args.parity, seed=args.seed, max_n=args.max_peds,
                         fixed_history=args.format == "export", progress=log)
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
              f"(tolerance {res['rtol']:g}); eager {res['eager_ms_per_plan']:.2f} ms/plan, "
              f"exported {res['module_ms_per_plan']:.2f} ms/plan")
        for line in res["mismatches"]:
            print("  " + line)
    return 0 if res["ok"] else 1


def main(argv: Optional[List[str]] = None) -> int:
    parser = _configure(argparse.ArgumentParser(prog="python -m sigp_torch.export",
                                                description=__doc__.split("\n\n")[0]))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"sigp export: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
