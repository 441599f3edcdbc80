"""The registry of scenario kinds and built-in scenarios.

:data:`SCENARIO_KINDS` maps a YAML ``kind`` to its dataclass, for every kind:
the CrowdNav kinds (:mod:`.scenarios_crowdnav`), recorded replay
(:mod:`.replay`) and the reactive-crowd kinds (:mod:`.scenarios_reactive`).
:data:`BUILTIN_SCENARIOS` holds the built-in defaults, the same values as the
shipped ``configs/scenarios/*.yaml`` (a test checks this), so an installed
package without the ``configs`` folder still works.

The layers: :mod:`.scenario_base` (``Scenario``, ``EpisodeLayout``) <- the kind
modules <- this registry <- :mod:`.scenario_loading` (YAML) <- :mod:`.scenarios`
(the public names, re-exported).
"""

from __future__ import annotations

from typing import Any

from . import scenarios_reactive
from .replay import Replay
from .scenario_base import Scenario
from .scenario_builtins import BUILTINS as _BUILTINS
from .scenarios_crowdnav import CircleCrossing, Corridor, SquareCrossing

__all__ = ["SCENARIO_KINDS", "BUILTIN_SCENARIOS"]

SCENARIO_KINDS: dict[str, type[Scenario]] = {
    **{cls.kind: cls for cls in (CircleCrossing, SquareCrossing, Corridor, Replay)},
    **scenarios_reactive.KINDS,
}

BUILTIN_SCENARIOS: dict[str, dict[str, Any]] = {
    **{k: dict(v) for k, v in _BUILTINS.items()},
    **scenarios_reactive.BUILTINS,
}
