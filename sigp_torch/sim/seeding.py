"""Episode seeds: episode ``i`` of a run seeded with ``s`` is seeded with
:func:`episode_seed(s, i) <episode_seed>` (the harness, the gym environment and
the unwinnable-layout census draw the same layouts from it)."""

from __future__ import annotations

import numpy as np

__all__ = ["episode_seed"]


def episode_seed(run_seed: int, index: int) -> int:
    """A 63-bit seed for episode ``index`` of a run seeded with ``run_seed``."""
    state = np.random.SeedSequence([int(run_seed) & 0xFFFFFFFF, int(index)]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))
