"""Focal windows as batches: the constant-velocity reference, the ego of each
window, its dummy slot, and collation (``sigp evaluate`` and its pictures)."""
from typing import Any, Dict, Sequence, Tuple

import torch


def constant_velocity(obs: torch.Tensor, pred_len: int) -> torch.Tensor:
    """Constant velocity from the last observed displacement: ``(..., m, 2) -> (..., T, 2)``."""
    last = obs[..., -1, :]
    vel = last - obs[..., -2, :]
    k = torch.arange(1, pred_len + 1, dtype=obs.dtype, device=obs.device).view(-1, 1)
    return last.unsqueeze(-2) + k * vel.unsqueeze(-2)


def choose_ego(complete: torch.Tensor, agent_mask: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """Ego of each focal window: the first complete neighbour (neighbours are
    ordered nearest first). Returns ``ego_index (B,)`` and ``has_ego (B,)``;
    windows without one get index ``A`` (a dummy slot, see ``with_dummy_slot``)."""
    cand = complete & agent_mask
    cand[:, 0] = False
    has = cand.any(-1)
    a = complete.shape[-1]
    first = torch.where(cand, torch.arange(a, device=complete.device), torch.full_like(cand, a, dtype=torch.long))
    return first.min(-1).values, has


def with_dummy_slot(positions: torch.Tensor, mask: torch.Tensor, agent_mask: torch.Tensor
                    ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Append an agent slot (a copy of the focal agent, marked as padding) to
    serve as the neutral ego of windows without one."""
    pos = torch.cat((positions, positions[:, :1]), 1)
    msk = torch.cat((mask, mask[:, :1]), 1)
    am = torch.cat((agent_mask, torch.zeros_like(agent_mask[:, :1])), 1)
    return pos, msk, am


def collate_focal(windows: Sequence[Any]) -> Dict[str, Any]:
    """Collate focal windows into the dict ``evaluate_batch`` reads (plus ``scenes``)."""
    from .data import collate_windows

    wb = collate_windows(list(windows))
    return {"positions": wb.positions, "mask": wb.mask, "agent_mask": wb.agent_mask, "complete": wb.complete,
            "scenes": list(wb.scenes)}
