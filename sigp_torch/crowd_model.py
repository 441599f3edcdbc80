"""The crowd model: what a checkpoint teaches the planner about people.

One sub-module of ``SIGPPlanner`` (``planner.crowd``) with one sub-config
(``SIGPConfig.part("crowd")``, a ``CrowdModelConfig``): the pedestrian time
kernel, the pedestrian flexibility scales ``alpha (S,)`` and their log-prior,
and the intention proposer (heuristic fan or learned); with
``ped_speed_flex``, the offset ``c`` of the speed-dependent flexibility
(``raw_speed_offset``, a parameter only then: other checkpoints' state dicts
are unchanged). Loading a checkpoint's
crowd model onto a robot of one's own is ``planner.crowd.load_state_dict(...,
strict=True)`` plus that sub-config; nothing else of the planner is touched.
"""

from typing import Optional

import torch
from torch import nn

from .bases import HeuristicProposer
from .config import CrowdModelConfig
from .kernels import TimeKernel
from .numerics import inv_softplus

__all__ = ["CrowdModel", "CROWD_MODULE", "LEGACY_CROWD_KEYS", "upgrade_state_keys"]

#: The planner attribute (and state-dict prefix) of its crowd model.
CROWD_MODULE = "crowd"

#: State-dict key prefixes of checkpoints written before the crowd model was a
#: sub-module (format version 1), and their current names.
LEGACY_CROWD_KEYS = (("ped_kernel.", "crowd.kernel."), ("raw_ped_flex", "crowd.raw_flex"),
                     ("ped_flex_logits", "crowd.flex_logits"), ("proposer.", "crowd.proposer."))


class CrowdModel(nn.Module):
    """Pedestrian kernel, flexibility scales (stored raw, softplus) with their
    log-prior, intention proposer and (``config.ped_speed_flex``) the offset of
    the speed-dependent flexibility (stored raw, softplus).

    Args:
        config: the crowd part of the planner's config (flexibility scales
            and heuristic intents are read from it).
        dtype: the parameters' dtype.
        kernel: a ``TimeKernel`` (default: a fresh one, noise ``config.ped_noise_scale``,
            acceleration ``config.ped_acceleration``).
        proposer: an intention proposer (default: ``HeuristicProposer`` of
            ``config.ped_intent_table``).
    """

    def __init__(self, config: CrowdModelConfig, dtype: torch.dtype = torch.float32,
                 kernel: Optional[TimeKernel] = None, proposer: Optional[nn.Module] = None) -> None:
        super().__init__()
        self.kernel = kernel if kernel is not None else TimeKernel(acceleration=config.ped_acceleration,
                                                                    noise_scale=config.ped_noise_scale)
        self.kernel.to(dtype)
        self.raw_flex = nn.Parameter(inv_softplus(torch.tensor(config.ped_flex_scales, dtype=dtype)))  # shape: (S,)
        self.flex_logits = nn.Parameter(torch.zeros(len(config.ped_flex_scales), dtype=dtype))  # shape: (S,)
        self.proposer = proposer if proposer is not None else HeuristicProposer(
            torch.tensor(config.ped_intent_table, dtype=dtype))
        if config.ped_speed_flex:  # registered only when on: state dicts without it load as before
            self.raw_speed_offset = nn.Parameter(inv_softplus(torch.tensor([config.ped_speed_offset], dtype=dtype)))

    def flex(self) -> torch.Tensor:
        """Flexibility scales ``(S,)``."""
        return nn.functional.softplus(self.raw_flex)

    def speed_offset(self) -> torch.Tensor:
        """The speed-dependent flexibility's offset ``c`` (m/s) ``(1,)``; ``(0,)`` when it is off."""
        raw = self._parameters.get("raw_speed_offset")
        if raw is None:
            return self.raw_flex.new_zeros(0)
        return nn.functional.softplus(raw)

    def log_flex_prior(self) -> torch.Tensor:
        """Log-prior over the flexibility scales ``(S,)``."""
        return torch.log_softmax(self.flex_logits, -1)


def upgrade_state_keys(state: dict) -> dict:
    """A planner state dict with the crowd model's keys of format version 1
    (``ped_kernel.*``, ``raw_ped_flex``, ``ped_flex_logits``, ``proposer.*``)
    renamed to the ``crowd.*`` sub-module; other keys unchanged."""
    out = {}
    for k, v in state.items():
        for old, new in LEGACY_CROWD_KEYS:
            if k == old or k.startswith(old) and old.endswith("."):
                k = new + k[len(old):]
                break
        out[k] = v
    return out
