"""Closed-loop navigation benchmarks for sIGP (issue 3).

* :mod:`.scenarios`: typed scenario dataclasses, YAML loading, episode sampling (the public
  face of the layers ``scenario_base`` <- the kinds <- ``scenario_registry`` <- ``scenario_loading``);
* :mod:`.harness`: episodes on an ORCA (``pyrvo``) or replayed crowd;
* :mod:`.controllers`: ``sigp``, ``sigp-paper``, ``predict-then-act``, ``orca``, ``straight``;
* :mod:`.metrics`: per-episode metrics and aggregates with 95 % intervals;
* :mod:`.replay`: the ``replay`` kind, ETH/UCY ``frame ped x y`` files;
* :mod:`.plots`: trajectory and metric pictures;
* :mod:`.cli`: ``sigp simulate`` / ``sigp demo`` (re-exported from :mod:`sigp_torch.cli.simulate`).

Importing this package does not import the planner (``sigp_torch.SIGPPlanner``)
or ``pyrvo``; they are loaded when a controller or an ORCA crowd is built.
"""

from .controllers import EpisodeInfo, Observation, Plan, make_controller, planner_names
from .harness import EpisodeResult, episode_seed, resample_history, run_benchmark, run_episode, summarise
from .metrics import EpisodeMetrics, aggregate, episode_metrics
from .scenarios import Scenario, load_scenario, scenario_names

__all__ = [
    "EpisodeInfo",
    "EpisodeMetrics",
    "EpisodeResult",
    "Observation",
    "Plan",
    "Scenario",
    "aggregate",
    "episode_metrics",
    "episode_seed",
    "load_scenario",
    "make_controller",
    "planner_names",
    "resample_history",
    "run_benchmark",
    "run_episode",
    "scenario_names",
    "summarise",
]
