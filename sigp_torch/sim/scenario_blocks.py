"""Nested configuration blocks of a scenario (``robot``, ``orca``,
``observation``); :mod:`.scenarios` re-exports them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = ["RobotConfig", "OrcaConfig", "ObservationConfig"]



@dataclass(frozen=True)
class RobotConfig:
    """The robot's body and limits. ``start``/``goal`` of ``None`` mean the
    scenario's own default (e.g. the circle's south and north points)."""

    radius: float = 0.3
    max_speed: float = 1.0
    pref_speed: Optional[float] = None  # None: equal to max_speed
    start: Optional[tuple[float, float]] = None
    goal: Optional[tuple[float, float]] = None
    # dynamics (a robot profile, configs/robots): None = an ideal holonomic robot (CrowdNav's)
    max_acceleration: Optional[float] = None  # m/s^2: |change of velocity| <= this * dt per step
    kinematics: str = "holonomic"  # "holonomic" | "unicycle" (tracks the commanded velocity with (v, omega))
    max_angular_speed: Optional[float] = None  # rad/s, unicycle only
    heading: Optional[float] = None  # rad, initial heading of a unicycle (None: towards the goal)

    @property
    def preferred_speed(self) -> float:
        return self.max_speed if self.pref_speed is None else self.pref_speed


@dataclass(frozen=True)
class OrcaConfig:
    """ORCA parameters of the simulated humans (CrowdNav's values)."""

    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0
    radius_padding: float = 0.01  # CrowdNav pads the ORCA radius by 0.01 m


@dataclass(frozen=True)
class ObservationConfig:
    """What the controller's sensor does to the humans' positions.

    ``noise_std``: standard deviation (m) of independent Gaussian noise per
    coordinate and measurement. ``drop_prob``: probability that one measurement
    of one person is missing (reported through the mask, never as NaN).
    ``sensor_range`` (m): measurements of people whose centre is farther than
    this from the robot's centre are masked (``None``: unlimited); someone
    with no measurement in the controller's history window is left out.
    """

    noise_std: float = 0.0
    drop_prob: float = 0.0
    sensor_range: Optional[float] = None
