"""Robot profiles: the robot side of the planner (size, speed, acceleration, kinematics).

A profile is a small YAML file (``configs/robots/*.yaml``; the shipped ones
are found by name, any other by path)::

    name: differential_drive
    kinematics: unicycle        # holonomic | unicycle
    radius: 0.25                # m
    max_speed: 0.8              # m/s
    max_acceleration: 1.0       # m/s^2 (null: not limited)
    max_angular_speed: 1.5      # rad/s (unicycle only)
    safety_margin: 0.25         # m

``config_for_robot(profile, base)`` puts it on a ``SIGPConfig``
(``robot_radius``, ``max_speed``, ``safety_margin``); the crowd side is not
touched. ``SIGPPlanner.for_robot`` and ``sigp export --robot`` use it.

Commands: the planner's output is the first-step velocity of the chosen
basis. ``limit_acceleration`` bounds its change from the current velocity
over one control period; ``unicycle_command`` tracks it with ``(v, omega)``
(turn towards it, drive at its speed times the cosine of the heading error,
never backwards). Both are scriptable and shared by the eager planner, the
exported modules and the simulator.
"""
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import torch

from .config import SIGPConfig
from .numerics import safe_norm

__all__ = ["RobotProfile", "KINEMATICS", "load_robot_profile", "robot_profile_names", "config_for_robot",
           "limit_acceleration", "unicycle_command", "heading_of", "robot_command", "profile_command",
           "simulator_overrides"]

KINEMATICS = ("holonomic", "unicycle")


@dataclass(frozen=True)
class RobotProfile:
    """One robot's physical limits (see the module docstring for units)."""

    name: str = "default"
    kinematics: str = "holonomic"
    radius: float = 0.3
    max_speed: float = 1.0
    max_acceleration: Optional[float] = None
    max_angular_speed: Optional[float] = None
    safety_margin: float = 0.2

    def __post_init__(self) -> None:
        def bad(field: str, why: str) -> None:
            raise ValueError(f"robot profile {self.name!r}: {field} {why}, got {getattr(self, field)!r}")

        if self.kinematics not in KINEMATICS:
            bad("kinematics", f"must be one of {KINEMATICS}")
        for f in ("radius", "max_speed", "safety_margin"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(f, "must be a finite number")
        if not self.radius > 0:
            bad("radius", "must be > 0 (m)")
        if not self.max_speed > 0:
            bad("max_speed", "must be > 0 (m/s)")
        if not self.safety_margin >= 0:
            bad("safety_margin", "must be >= 0 (m)")
        for f in ("max_acceleration", "max_angular_speed"):
            v = getattr(self, f)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v) or not v > 0):
                bad(f, "must be a finite number > 0 or null")
        if self.kinematics == "unicycle" and self.max_angular_speed is None:
            bad("max_angular_speed", "is required for a unicycle robot (rad/s)")

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Dict[str, Any], source: str = "robot profile") -> "RobotProfile":
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a mapping of profile fields, got {type(d).__name__}")
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {unknown}; valid: {known}")
        return cls(**d)


def _profiles_dir() -> Optional[Path]:
    from .resources import bundled

    try:
        return bundled("configs", "robots")
    except FileNotFoundError:
        return None


def robot_profile_names() -> List[str]:
    """Names of the shipped profiles (``configs/robots/*.yaml``)."""
    from .resources import bundled_names

    return bundled_names("configs", "robots", ".yaml")


def load_robot_profile(spec: Union[None, str, Path, RobotProfile, Dict[str, Any]] = None) -> RobotProfile:
    """A profile from a shipped name (``"default"``, ``"differential_drive"``, ...),
    a YAML path, a dict of fields or a ``RobotProfile``; ``None``: ``"default"``."""
    if isinstance(spec, RobotProfile):
        return spec
    if isinstance(spec, dict):
        return RobotProfile.from_dict(spec)
    name = "default" if spec is None else str(spec)
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") or path.is_file()):
        d = _profiles_dir()
        cand = d / f"{name}.yaml" if d is not None else None
        if cand is None or not cand.is_file():
            raise ValueError(f"robot profile {name!r}: no such shipped profile (shipped: "
                             f"{', '.join(robot_profile_names()) or 'none'}) and no such file")
        path = cand
    if not path.is_file():
        raise ValueError(f"robot profile {name!r}: no such file")
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"robot profile {path}: not valid YAML ({str(err).splitlines()[0]})") from None
    data = dict(data or {})
    data.setdefault("name", path.stem)
    return RobotProfile.from_dict(data, source=f"robot profile {path}")


def config_for_robot(profile: Union[None, str, Path, RobotProfile, Dict[str, Any]] = None,
                     base: Optional[SIGPConfig] = None) -> SIGPConfig:
    """``base`` (default ``SIGPConfig()``) with the profile's robot side."""
    p = load_robot_profile(profile)
    cfg = base if base is not None else SIGPConfig()
    return dataclasses.replace(cfg, robot_radius=float(p.radius), max_speed=float(p.max_speed),
                               safety_margin=float(p.safety_margin))


def limit_acceleration(velocity: torch.Tensor, current: torch.Tensor, max_acceleration: float,
                       period: float) -> torch.Tensor:
    """``velocity`` ``(..., 2)`` moved from ``current`` ``(..., 2)`` by at most
    ``max_acceleration * period`` (m/s); ``max_acceleration <= 0``: unchanged."""
    if max_acceleration <= 0.0:
        return velocity
    step = velocity - current  # shape: (..., 2)
    size = safe_norm(step, -1).unsqueeze(-1)  # shape: (..., 1)
    cap = max_acceleration * period
    scale = torch.clamp(cap / size, max=1.0)
    return current + step * scale


def unicycle_command(velocity: torch.Tensor, heading: torch.Tensor, max_speed: float,
                     max_angular_speed: float, period: float) -> Tuple[torch.Tensor, torch.Tensor]:
    """``(v, omega)`` that track the planar ``velocity`` ``(..., 2)`` from ``heading`` ``(...)`` (rad).

    ``omega`` turns towards the velocity's direction within one ``period``,
    at most ``max_angular_speed``; ``v = |velocity| * max(cos(error), 0)``,
    at most ``max_speed``. A (near-)zero velocity gives ``(0, 0)``.
    """
    speed = safe_norm(velocity, -1)  # shape: (...)
    moving = speed > 1e-6
    direction = torch.atan2(torch.where(moving, velocity[..., 1], torch.zeros_like(speed)),
                            torch.where(moving, velocity[..., 0], torch.ones_like(speed)))
    err = torch.remainder(direction - heading + math.pi, 2.0 * math.pi) - math.pi
    omega = torch.clamp(err / period, min=-max_angular_speed, max=max_angular_speed)
    v = torch.clamp(speed * torch.clamp(torch.cos(err), min=0.0), max=max_speed)
    zero = torch.zeros_like(speed)
    return torch.where(moving, v, zero), torch.where(moving, omega, zero)


def heading_of(robot_history: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """The direction (rad) of the last move in ``robot_history`` ``(..., m, 2)``;
    ``fallback`` ``(...)`` where the robot did not move (or ``m == 1``)."""
    if robot_history.shape[-2] < 2:
        return fallback
    step = robot_history[..., -1, :] - robot_history[..., -2, :]
    moved = safe_norm(step, -1) > 1e-6
    ang = torch.atan2(torch.where(moved, step[..., 1], torch.zeros_like(fallback)),
                      torch.where(moved, step[..., 0], torch.ones_like(fallback)))
    return torch.where(moved, ang, fallback)


def robot_command(velocity: torch.Tensor, robot_history: torch.Tensor, heading: Optional[torch.Tensor],
                  kinematics: str, max_speed: float, max_acceleration: float, max_angular_speed: float,
                  period: float) -> torch.Tensor:
    """The command for a planned first-step ``velocity`` ``(..., 2)`` (scriptable; the
    eager planner and the exported modules call it): limited by ``max_acceleration``
    (``<= 0``: none) from the last velocity of ``robot_history`` ``(..., m, 2)``
    (``period`` s apart), then ``(vx, vy)`` (``"holonomic"``) or ``(v, omega)``
    (``"unicycle"``, from ``heading`` ``(...)``, default the direction of the last
    move, else of ``velocity``)."""
    v = velocity
    if max_acceleration > 0.0 and robot_history.shape[-2] >= 2:
        current = (robot_history[..., -1, :] - robot_history[..., -2, :]) / period
        v = limit_acceleration(v, current, max_acceleration, period)
    if kinematics == "holonomic":
        return v
    if heading is None:
        own = torch.atan2(velocity[..., 1], velocity[..., 0])
        head = heading_of(robot_history, own)
    else:
        head = heading
    lin, ang = unicycle_command(v, head, max_speed, max_angular_speed, period)
    return torch.stack([lin, ang], -1)


def profile_command(velocity: torch.Tensor, robot_history: torch.Tensor, heading: Optional[torch.Tensor],
                    profile: RobotProfile, period: float) -> torch.Tensor:
    """``robot_command`` with ``profile``'s limits."""
    return robot_command(velocity, robot_history, heading, profile.kinematics, float(profile.max_speed),
                         float(profile.max_acceleration or 0.0), float(profile.max_angular_speed or 0.0), period)


def simulator_overrides(profile: Union[None, str, Path, RobotProfile, Dict[str, Any]]
                        ) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    """What a profile sets in the simulator: scenario overrides (dotted ``robot.*`` keys: radius,
    speed, kinematics, acceleration, angular speed) and ``SIGPConfig`` overrides (the safety
    margin); ``sigp simulate --robot`` and the gymnasium environments' ``robot=`` use them."""
    p = load_robot_profile(profile)
    scenario: Dict[str, Any] = {"robot.radius": float(p.radius), "robot.max_speed": float(p.max_speed),
                                "robot.kinematics": p.kinematics}
    if p.max_acceleration is not None:
        scenario["robot.max_acceleration"] = float(p.max_acceleration)
    if p.max_angular_speed is not None:
        scenario["robot.max_angular_speed"] = float(p.max_angular_speed)
    return scenario, {"safety_margin": float(p.safety_margin)}
