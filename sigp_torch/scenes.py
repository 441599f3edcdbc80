"""Small built-in scenes: a fixed demo scene for ``sigp plan`` and a seeded
random crowd generator for benchmarks and tests."""
from typing import Tuple

import torch


def demo_scene(dtype: torch.dtype = torch.float32) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The robot walks north from ``(0, -4)`` towards ``(0, 4)`` at 1 m/s; three
    people cross its path (one head-on, one from each side), one of them seen
    only for the last 3 steps. Returns ``robot_history (8, 2)``,
    ``robot_goal (2,)``, ``peds_history (3, 8, 2)``, ``peds_mask (3, 8)``, 0.4 s steps."""
    dt = 0.4
    steps = torch.arange(8, dtype=dtype) * dt - 7 * dt  # shape: (m,), now = 0
    robot = torch.stack((torch.zeros_like(steps), -2.0 + 1.0 * steps), -1)
    starts = torch.tensor([[0.1, 2.5], [-3.0, 0.5], [3.0, 1.0]], dtype=dtype)
    vels = torch.tensor([[0.0, -1.0], [1.1, 0.0], [-0.9, -0.1]], dtype=dtype)
    peds = starts.unsqueeze(1) + vels.unsqueeze(1) * steps.view(1, -1, 1)  # shape: (n, m, 2)
    mask = torch.ones(3, 8, dtype=torch.bool)
    mask[2, :5] = False
    return robot, torch.tensor([0.0, 4.0], dtype=dtype), peds, mask


def random_scene(n: int, history: int = 8, dt: float = 0.4, seed: int = 0, radius: float = 5.0,
                 dtype: torch.dtype = torch.float32) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """A robot at the origin heading to ``(0, 8)`` and ``n`` people walking in
    straight lines at 0.5-1.5 m/s through a disc of ``radius`` metres around
    it. Returns the same four tensors as ``demo_scene`` (all observed)."""
    g = torch.Generator().manual_seed(seed)
    steps = torch.arange(history, dtype=torch.float64) * dt - (history - 1) * dt
    robot = torch.stack((torch.zeros_like(steps), 1.0 * steps), -1)
    pos = (torch.rand(n, 2, generator=g, dtype=torch.float64) * 2.0 - 1.0) * radius
    heading = torch.rand(n, generator=g, dtype=torch.float64) * 2.0 * torch.pi
    speed = 0.5 + torch.rand(n, generator=g, dtype=torch.float64)
    vel = torch.stack((torch.cos(heading), torch.sin(heading)), -1) * speed.unsqueeze(-1)
    peds = pos.unsqueeze(1) + vel.unsqueeze(1) * steps.view(1, -1, 1)
    peds = peds + 0.02 * torch.randn(peds.shape, generator=g, dtype=torch.float64)
    mask = torch.ones(n, history, dtype=torch.bool)
    return robot.to(dtype), torch.tensor([0.0, 8.0], dtype=dtype), peds.to(dtype), mask
