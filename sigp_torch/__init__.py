"""sigp_torch: Sparse Interacting Gaussian Processes for crowd navigation.

Data flow (one module each): observations (``validate``) -> ``posterior`` (GP
conditioning, ``kernels``) -> ``bases`` (intentions x flexibility, log-weights)
-> ``overlap`` (log non-collision coefficients) -> ``select`` (argmax over joint
bases) -> ``planner`` (the robot's next velocity). ``core`` is the one planning
core every path runs (eager, TorchScript, ``torch.export``, training). Shapes
follow ``axes``.
"""
from .bases import Bases, HeuristicProposer, constant_velocity_estimate, pedestrian_bases, robot_bases
from .config import SIGPConfig
from .core import PlannerParams, PlanSettings
from .kernels import TimeKernel
from .overlap import log_overlap, noncollision_table
from .planner import PlanOutput, SIGPPlanner
from .posterior import gp_condition
from .select import argmax_star, joint_score, logsumexp_star, select_sampled

__all__ = [
    "Bases", "HeuristicProposer", "constant_velocity_estimate", "PlanOutput", "PlannerParams", "PlanSettings",
    "SIGPConfig", "SIGPPlanner", "TimeKernel", "argmax_star", "gp_condition",
    "joint_score", "log_overlap", "logsumexp_star", "noncollision_table", "pedestrian_bases",
    "robot_bases", "select_sampled",
]
__version__ = "0.1.0"
