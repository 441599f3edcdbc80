"""Built-in defaults of the shipped scenarios: the same values as the YAML files in
``configs/scenarios/`` (a test checks this), so an installed package without the
``configs`` folder still works. Plain data; ``scenarios.BUILTIN_SCENARIOS`` holds them."""

from __future__ import annotations

import math
from typing import Any

BUILTINS: dict[str, dict[str, Any]] = {
    "circle_crossing": {
        "kind": "circle_crossing",
        "dt": 0.25,
        "time_limit": 25.0,
        "num_humans": 5,
        "human_radius": 0.3,
        "human_pref_speed": 1.0,
        "circle_radius": 4.0,
        "jitter": 0.5,
        "spawn_margin": 0.2,
        "start_clearance": 1.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
    },
    "circle_crossing_dense": {
        "kind": "circle_crossing",
        "dt": 0.25,
        "time_limit": 50.0,
        "num_humans": 20,
        "human_radius": 0.3,
        "human_pref_speed": 1.0,
        "circle_radius": 6.0 * math.sqrt(2.0),
        "jitter": 0.5,
        "spawn_margin": 0.2,
        "start_clearance": 1.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
    },
    "square_crossing": {
        "kind": "square_crossing",
        "dt": 0.25,
        "time_limit": 25.0,
        "num_humans": 5,
        "human_radius": 0.3,
        "human_pref_speed": 1.0,
        "square_width": 10.0,
        "spawn_margin": 0.2,
        "start_clearance": 1.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
    },
    "corridor": {
        "kind": "corridor",
        "dt": 0.25,
        "time_limit": 30.0,
        "num_humans": 14,
        "human_radius": 0.3,
        "human_pref_speed": 1.5,
        "length": 12.0,
        "width": 3.0,
        "with_flow_share": 0.5,
        "mixed_lanes": False,
        "goal_overshoot": 3.0,
        "spawn_margin": 0.05,
        "start_clearance": 1.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
    },
    "replay": {
        "kind": "replay",
        "dt": 0.25,
        "time_limit": 60.0,
        "human_radius": 0.3,
        "data_dir": None,
        "files": ["*.txt"],
        "frame_step": 10.0,
        "frame_dt": 0.4,
        "frame_dt_overrides": {"biwi_eth": 0.4 * 10.0 / 6.0},
        "min_duration": 8.0,
        "min_path_length": 4.0,
        "min_neighbors": 1,
        "start_clearance": 1.0,
        "time_limit_factor": 2.0,
        "min_time_limit": 10.0,
        "robot": {"radius": 0.3, "max_speed": 1.0},
    },
}
