"""Input checks for the planner: a clear ``ValueError`` naming the argument,
the agent and the step, instead of a silent NaN downstream.

Two steps, shared by every path: ``check_scene`` converts Python input
(lists, numpy, other dtypes) to tensors, naming the argument when it cannot,
then calls ``check_tensors``, the scriptable check that the TorchScript
module runs too.
"""
from typing import List, Optional, Tuple

import torch


def _as_tensor(x, name: str) -> torch.Tensor:
    """A tensor of ``x``; Python lists and numpy arrays of floats are read in
    float64 (never rounded to float32 before the local frame is taken)."""
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(x)
        except Exception as err:  # noqa: BLE001 - re-raised with the argument's name
            raise ValueError(f"{name}: cannot be converted to a tensor ({err})") from None
        if t.dtype == torch.float32 and not hasattr(x, "dtype"):
            t = torch.as_tensor(x, dtype=torch.float64)
        elif not t.is_floating_point() and t.dtype != torch.bool and not t.is_complex():
            t = t.to(torch.float64)
    if t.dtype == torch.bool or t.is_complex():
        raise ValueError(f"{name}: expected real numbers, got dtype {t.dtype}")
    return t


def _as_mask(x, name: str) -> Optional[torch.Tensor]:
    if x is None or isinstance(x, torch.Tensor):
        return x
    try:
        return torch.as_tensor(x)
    except Exception as err:  # noqa: BLE001 - re-raised with the argument's name
        raise ValueError(f"{name}: cannot be converted to a tensor ({err})") from None


def check_scene(robot_history, robot_goal, peds_history, peds_mask, dtype: torch.dtype,
                batched: bool = False, agent_mask=None, local: bool = False, history: int = 0
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Convert and validate one scene (or a batch of scenes when ``batched``);
    see ``check_tensors`` for the shapes, ``local``, ``history`` and the result."""
    rh = _as_tensor(robot_history, "robot_history")
    rg = _as_tensor(robot_goal, "robot_goal")
    ph = _as_tensor(peds_history, "peds_history")
    return check_tensors(rh, rg, ph, _as_mask(peds_mask, "peds_mask"), _as_mask(agent_mask, "agent_mask"),
                         dtype, batched, local, history)


def check_peds_radius(peds_radius, agents: torch.Tensor, dtype: torch.dtype, batched: bool = False
                      ) -> Optional[torch.Tensor]:
    """Convert and validate each person's body radius (``check_radius``); a Python
    number or a 0-dim tensor is everybody's."""
    if peds_radius is None:
        return None
    return check_radius(_as_tensor(peds_radius, "peds_radius"), agents, dtype, batched)


def _radius_ok(r: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Where the float64 radii ``r`` are >= 0 and finite in ``dtype`` (so in float64 too)."""
    return torch.isfinite(r.to(dtype)) & (r >= 0.0)


def check_radius(radius: Optional[torch.Tensor], agents: torch.Tensor, dtype: torch.dtype, batched: bool
                 ) -> Optional[torch.Tensor]:
    """The scriptable check of each person's body radius (metres): ``radius``
    ``(B, n)`` (``(n,)`` unbatched; a 0-dim tensor: everybody's) against the
    pedestrians ``agents (B, n)`` of ``check_tensors``. Returns ``(B, n)`` in
    ``dtype`` (0 for padding), or None for None; a ``ValueError`` names the
    scene and pedestrian of a radius that is not finite or negative."""
    if radius is None:
        return None
    if radius.dtype == torch.bool or radius.is_complex():
        raise ValueError("peds_radius: expected real numbers, got dtype " + _dtype_str(radius.dtype))
    r = radius.to(torch.float64)
    bsz = agents.shape[0]
    n = agents.shape[1]
    if r.dim() == 0:
        if not bool(_radius_ok(r, dtype)):
            raise ValueError("peds_radius: " + str(float(r)) + " is not a finite radius >= 0 (m) in "
                             + _dtype_str(dtype))
        r = r.expand(bsz, n)
    elif not batched:
        r = r.unsqueeze(0)
    if r.dim() != 2 or r.shape[0] != bsz or r.shape[1] != n:
        raise ValueError("peds_radius: expected shape " + _shape_str([bsz, n] if batched else [n])
                         + " (one radius per pedestrian), got " + _shape_str(radius.shape))
    bad = agents & ~_radius_ok(r, dtype)
    if bool(bad.any()):
        ix = _first_bad(bad)
        val = r[ix[0], ix[1]]
        # a radius fine in float64 is bad only in the planner's dtype: say which
        raise ValueError("peds_radius: " + ("scene " + str(ix[0]) + ", " if batched else "") + "pedestrian "
                         + str(ix[1]) + " is " + str(float(val)) + "; expected a finite radius >= 0 (m)"
                         + (" in " + _dtype_str(dtype) if bool(_radius_ok(val, torch.float64)) else ""))
    return torch.where(agents, r, torch.zeros_like(r)).to(dtype)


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


def check_tensors(rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, pm: Optional[torch.Tensor],
                  am: Optional[torch.Tensor], dtype: torch.dtype, batched: bool, local: bool = False,
                  history: int = 0
                  ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The scriptable check of every path (eager ``check_scene``, TorchScript).

    Shapes (``B`` only when batched): robot_history ``(B, m_r, 2)``,
    robot_goal ``(B, 2)``, peds_history ``(B, n, m, 2)``, peds_mask
    ``(B, n, m)`` bool or None (all observed), agent_mask ``(B, n)`` bool or
    None. Returns robot history, goal, pedestrian history (masked entries
    zeroed, so they may hold anything, even NaN), mask, agent mask and the
    origin ``(B, 2)`` float64, each with a leading batch dim; a ``ValueError``
    names the argument, scene, pedestrian and step of the first problem.

    ``local=True``: positions are returned relative to the robot's current
    position (the origin, the last row of its history), subtracted in float64
    before the cast to ``dtype``, so that map-scale coordinates (UTM, 1e7 m)
    plan exactly like the same scene at the origin; else the origin is zero.

    ``history > 0`` (the planner's ``SIGPConfig.history``) refuses layouts
    that may be time-major: ``(m, n, 2)`` with a ``(n, m)`` mask, and, without
    a mask, ``(history, n', 2)`` with ``n' != history`` (8 people of 5 steps
    or 8 steps of 5 people?); the message says how to fix it.
    """
    lead = 1 if batched else 0
    work = torch.float64 if local else dtype
    rh = _real(rh, "robot_history", work)
    rg = _real(rg, "robot_goal", work)
    ph = _real(ph, "peds_history", work)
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
    rh_in = rh
    rg_in = rg
    layout = ("peds_history: shape " + _shape_str(ph.shape[1 - lead:]))
    fix = ("; the planner takes (n, m, 2) (pedestrian, step, xy): pass peds_history.transpose("
           + ("1, 2" if batched else "0, 1") + ") if it is time-major")
    if pm is not None and n != m:
        sh = pm.shape
        if pm.dim() == 2 + lead and sh[lead] == m and sh[lead + 1] == n:
            raise ValueError(layout + " looks time-major (m, n, 2) next to peds_mask of shape "
                             + _shape_str(sh[1 - lead:] if batched else sh) + fix)
    if pm is None and history > 0 and n == history and m != history:
        raise ValueError(layout + " is ambiguous: " + str(n) + " pedestrians of " + str(m) + " steps, or "
                         + str(n) + " steps of " + str(m) + " pedestrians (time-major)?" + fix
                         + ", or give peds_mask (shape (n, m)) to confirm the layout")
    want = [bsz, n, m] if batched else [n, m]
    if pm is None:
        mask = torch.ones([bsz, n, m], dtype=torch.bool, device=ph.device)
    else:
        mask = pm
        if not batched:
            mask = mask.unsqueeze(0)
        if mask.dtype != torch.bool:
            _check_robot_finite(rh, rg, batched)
            raise ValueError("peds_mask: expected a bool tensor (True = observed), got dtype "
                             + _dtype_str(mask.dtype))
        if mask.numel() == 0 and n == 0:
            mask = mask.reshape(bsz, 0, m)
        if mask.dim() != 3 or mask.shape[0] != bsz or mask.shape[1] != n or mask.shape[2] != m:
            _check_robot_finite(rh, rg, batched)
            raise ValueError("peds_mask: expected shape " + _shape_str(want) + " matching peds_history, got "
                             + _shape_str(mask.shape[1 - lead:]))
    agents = torch.ones([bsz, n], dtype=torch.bool, device=ph.device)
    if am is not None:
        if am.dtype != torch.bool or am.dim() != 2 or am.shape[0] != bsz or am.shape[1] != n:
            _check_robot_finite(rh, rg, batched)
            raise ValueError("agent_mask: expected a bool tensor of shape " + _shape_str([bsz, n]) + ", got "
                             + _dtype_str(am.dtype) + " " + _shape_str(am.shape))
        agents = am
        mask = mask & am.unsqueeze(-1)
    ph_in = ph
    ph = torch.where(mask.unsqueeze(-1), ph, torch.zeros_like(ph))
    if local:
        origin = rh[:, -1, :].to(torch.float64)
        rh = (rh - origin.unsqueeze(1)).to(dtype)
        rg = (rg - origin).to(dtype)
        ph = torch.where(mask.unsqueeze(-1), ph - origin.unsqueeze(1).unsqueeze(1), torch.zeros_like(ph)).to(dtype)
    else:
        origin = torch.zeros([bsz, 2], dtype=torch.float64, device=rh.device)
    # one screen of the results (a non-finite input or a too-far point leaves a non-finite entry in
    # them; masked entries are zeros): only when it fails, the checks that name the first problem
    if not bool(torch.isfinite(rh.sum() + rg.sum() + ph.sum())):
        _check_finite(rh_in, rg_in, ph_in, mask, rh, rg, ph, dtype, batched, local)
    return rh, rg, ph, mask, agents, origin


def _check_robot_finite(rh: torch.Tensor, rg: torch.Tensor, batched: bool) -> None:
    """The robot's history and goal (``check_tensors``' work dtype) are finite, else a ``ValueError``."""
    pre = "scene " if batched else ""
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


def _check_finite(rh_in: torch.Tensor, rg_in: torch.Tensor, ph_in: torch.Tensor, mask: torch.Tensor,
                  rh: torch.Tensor, rg: torch.Tensor, ph: torch.Tensor, dtype: torch.dtype, batched: bool,
                  local: bool) -> None:
    """The finiteness checks of ``check_tensors`` in their order: the inputs (in the
    work dtype), then (``local``) the results in ``dtype``; the first problem raises."""
    pre = "scene " if batched else ""
    _check_robot_finite(rh_in, rg_in, batched)
    bad = mask & ~torch.isfinite(ph_in).all(-1)
    if bool(bad.any()):
        ix = _first_bad(bad)
        where = (pre + str(ix[0]) + ", " if batched else "") + "pedestrian " + str(ix[1]) + ", step " + str(ix[2])
        raise ValueError("peds_history: " + where + " is not finite (" + _vals_str(ph_in[ix[0], ix[1], ix[2]])
                         + "); mark missing observations False in peds_mask instead")
    if local:
        far = ~torch.isfinite(rg).all(-1)
        if bool(far.any()):
            ix = _first_bad(far)
            raise ValueError("robot_goal: " + (pre + str(ix[0]) + " " if batched else "")
                             + "is too far from the robot for " + _dtype_str(dtype))
        far = mask & ~torch.isfinite(ph).all(-1)
        if bool(far.any()):
            ix = _first_bad(far)
            raise ValueError("peds_history: " + (pre + str(ix[0]) + ", " if batched else "") + "pedestrian "
                             + str(ix[1]) + ", step " + str(ix[2]) + " is too far from the robot for "
                             + _dtype_str(dtype))
        far = ~torch.isfinite(rh).all(-1)
        if bool(far.any()):
            ix = _first_bad(far)
            raise ValueError("robot_history: " + (pre + str(ix[0]) + ", " if batched else "") + "step "
                             + str(ix[1]) + " is too far from the robot's position for " + _dtype_str(dtype))


