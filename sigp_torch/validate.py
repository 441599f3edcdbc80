"""Input checks for the planner: a clear ``ValueError`` naming the argument,
the agent and the step, instead of a silent NaN downstream."""
from typing import Optional, Tuple

import torch


def _as_tensor(x, name: str, dtype: torch.dtype) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(x)
        except Exception as err:  # noqa: BLE001 - re-raised with the argument's name
            raise ValueError(f"{name}: cannot be converted to a tensor ({err})") from None
    if t.dtype == torch.bool or t.is_complex():
        raise ValueError(f"{name}: expected real numbers, got dtype {t.dtype}")
    return t.to(dtype)


def _first_bad(bad: torch.Tensor) -> Tuple[int, ...]:
    return tuple(int(v) for v in torch.nonzero(bad)[0])


def check_scene(robot_history, robot_goal, peds_history, peds_mask, dtype: torch.dtype,
                batched: bool = False, agent_mask=None
                ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Validate and convert one scene (or a batch of scenes when ``batched``).

    Shapes (``B`` only when batched): robot_history ``(B, m_r, 2)``,
    robot_goal ``(B, 2)``, peds_history ``(B, n, m, 2)``, peds_mask
    ``(B, n, m)`` bool or None (all observed), agent_mask ``(B, n)`` bool or None.

    Masked entries of ``peds_history`` may hold anything (even NaN); they are
    zeroed. Returns the tensors with a leading batch dim and the agent mask.
    """
    pre = "scene " if batched else ""
    rh = _as_tensor(robot_history, "robot_history", dtype)
    rg = _as_tensor(robot_goal, "robot_goal", dtype)
    ph = _as_tensor(peds_history, "peds_history", dtype)
    lead = 1 if batched else 0
    if not batched:
        rh, rg, ph = rh.unsqueeze(0), rg.unsqueeze(0), ph.unsqueeze(0)
    if rh.dim() != 3 or rh.shape[-1] != 2 or rh.shape[-2] < 1:
        raise ValueError(f"robot_history: expected shape {'(B, m, 2)' if batched else '(m, 2)'} with m >= 1, "
                         f"got {tuple(rh.shape[1 - lead:])}")
    bsz = rh.shape[0]
    if rg.shape != (bsz, 2):
        raise ValueError(f"robot_goal: expected shape {'(B, 2)' if batched else '(2,)'}, got {tuple(rg.shape[1 - lead:])}")
    if ph.numel() == 0 and ph.dim() < 4:
        ph = ph.reshape(bsz, 0, rh.shape[1], 2)
    if ph.dim() != 4 or ph.shape[-1] != 2 or ph.shape[0] != bsz or ph.shape[-2] < 1:
        raise ValueError(f"peds_history: expected shape {'(B, n, m, 2)' if batched else '(n, m, 2)'}, "
                         f"got {tuple(ph.shape[1 - lead:])}")
    n, m = ph.shape[1], ph.shape[2]
    bad = ~torch.isfinite(rh).all(-1)
    if bool(bad.any()):
        b, step = _first_bad(bad)
        raise ValueError(f"robot_history: {pre + str(b) + ', ' if batched else ''}step {step} is not finite: "
                         f"{rh[b, step].tolist()}")
    bad = ~torch.isfinite(rg).all(-1)
    if bool(bad.any()):
        b = _first_bad(bad)[0]
        raise ValueError(f"robot_goal: {pre + str(b) + ' ' if batched else ''}is not finite: {rg[b].tolist()}")
    if peds_mask is None:
        pm = torch.ones(bsz, n, m, dtype=torch.bool)
    else:
        pm = torch.as_tensor(peds_mask)
        if not batched:
            pm = pm.unsqueeze(0)
        if pm.dtype != torch.bool:
            raise ValueError(f"peds_mask: expected a bool tensor (True = observed), got dtype {pm.dtype}")
        if pm.numel() == 0 and n == 0:
            pm = pm.reshape(bsz, 0, m)
        if tuple(pm.shape) != (bsz, n, m):
            raise ValueError(f"peds_mask: expected shape {(bsz, n, m)[1 - lead:]} matching peds_history, "
                             f"got {tuple(pm.shape[1 - lead:])}")
    if agent_mask is None:
        am = torch.ones(bsz, n, dtype=torch.bool)
    else:
        am = torch.as_tensor(agent_mask)
        if am.dtype != torch.bool or tuple(am.shape) != (bsz, n):
            raise ValueError(f"agent_mask: expected a bool tensor of shape {(bsz, n)}, got {am.dtype} {tuple(am.shape)}")
    pm = pm & am.unsqueeze(-1)
    bad = pm & ~torch.isfinite(ph).all(-1)
    if bool(bad.any()):
        b, ped, step = _first_bad(bad)
        where = (pre + str(b) + ", " if batched else "") + f"pedestrian {ped}, step {step}"
        raise ValueError(f"peds_history: {where} is not finite ({ph[b, ped, step].tolist()}); "
                         f"mark missing observations False in peds_mask instead")
    ph = torch.where(pm.unsqueeze(-1), ph, torch.zeros_like(ph))
    return rh, rg, ph, pm, am
