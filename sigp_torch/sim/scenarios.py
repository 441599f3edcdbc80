"""Navigation scenarios: typed dataclasses, YAML loading and episode sampling.

A scenario is a frozen dataclass. Its :meth:`Scenario.sample` turns a seeded
``numpy.random.Generator`` into an :class:`EpisodeLayout` (robot start and goal,
humans' starts and goals for ORCA crowds, or recorded tracks for replay).

Scenarios are stored as YAML files in ``configs/scenarios/`` (one file per
scenario, ``kind`` selects the dataclass). :func:`load_scenario` accepts a name
(a file stem there, or a built-in) or a path; unknown keys are errors that name
the key. The built-in defaults in :data:`BUILTIN_SCENARIOS` are the same values
as the shipped YAML files (a test checks this), so an installed package without
the ``configs`` folder still works.

This module is the public face of the scenario layers and defines nothing of
its own; each layer imports only the ones below it:

- :mod:`.scenario_blocks`: the nested blocks (``robot``, ``orca``, ``observation``);
- :mod:`.scenario_base`: :class:`Scenario`, :class:`EpisodeLayout`, ``track_positions``;
- the kinds: :mod:`.scenarios_crowdnav` (circle/square crossing, corridor),
  :mod:`.replay` (recorded crowds), :mod:`.scenarios_reactive` (social force,
  CrowdNav++);
- :mod:`.scenario_registry`: :data:`SCENARIO_KINDS` and :data:`BUILTIN_SCENARIOS`;
- :mod:`.scenario_loading`: YAML files, coercion, dotted-key overrides.
"""

from __future__ import annotations

from .replay import Replay
from .scenario_base import EpisodeLayout, Scenario
from .scenario_blocks import ObservationConfig, OrcaConfig, RobotConfig
from .scenario_loading import apply_overrides, load_scenario, scenario_dir, scenario_from_dict, scenario_names
from .scenario_registry import BUILTIN_SCENARIOS, SCENARIO_KINDS
from .scenarios_crowdnav import CircleCrossing, Corridor, SquareCrossing

__all__ = [
    "RobotConfig",
    "OrcaConfig",
    "ObservationConfig",
    "Scenario",
    "CircleCrossing",
    "SquareCrossing",
    "Corridor",
    "Replay",
    "EpisodeLayout",
    "SCENARIO_KINDS",
    "BUILTIN_SCENARIOS",
    "scenario_dir",
    "scenario_names",
    "load_scenario",
    "scenario_from_dict",
    "apply_overrides",
]
