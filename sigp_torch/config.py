"""Typed configuration of the planner."""
import math
import numbers
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Dict, Tuple

import torch
from numpy import bool_ as np_bool

OVERLAP_MODES = ("pointwise", "paper-joint", "small-radius")
POINTWISE_METHODS = ("table", "exact")
SELECTION_MODES = ("star", "full", "sampled")
RISK_WEIGHTS = ("prior", "conditional")
DTYPES = {"float32": torch.float32, "float64": torch.float64}


@dataclass(frozen=True)
class CrowdModelConfig:
    """The crowd model's part of ``SIGPConfig``: what a checkpoint's learned
    pedestrian model (``SIGPPlanner.crowd``, a ``CrowdModel``) was fitted
    with and is loaded with (``load_crowd_model`` takes exactly these
    fields from the checkpoint). Fields: see ``SIGPConfig``."""

    dt: float = 0.4
    horizon: int = 12
    history: int = 8
    ped_intents: Tuple[Tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0), (1.0, 0.3, -3.0), (1.0, -0.3, -3.0), (1.0, 0.6, -5.0), (1.0, -0.6, -5.0),
        (0.5, 0.0, -3.0), (0.75, 0.0, -1.5), (1.3, 0.0, -3.0))
    ped_flex_scales: Tuple[float, ...] = (0.1, 0.3)
    ped_goal_noise: float = 0.5
    ped_noise_scale: float = 0.02
    ped_acceleration: float = 0.1
    ped_track_noise: float = 0.0
    ped_speed_flex: bool = False
    ped_speed_ref: float = 1.3
    ped_speed_offset: float = 1.0

    def __post_init__(self) -> None:
        _check_types(self)

    @property
    def ped_intent_table(self) -> Tuple[Tuple[float, float, float], ...]:
        """``ped_intents`` as ``(speed_factor, turn_angle, log_prior)`` triples."""
        return tuple((float(p[0]), float(p[1]), float(p[2]) if len(p) == 3 else 0.0) for p in self.ped_intents)

    @property
    def num_ped_bases(self) -> int:
        """``K``."""
        return len(self.ped_intents) * len(self.ped_flex_scales)


@dataclass(frozen=True)
class RobotSideConfig:
    """The robot's part of ``SIGPConfig``: its body, limits, bases and the
    contact geometry. Fields: see ``SIGPConfig``."""

    robot_history: int = 1
    robot_radius: float = 0.3
    ped_radius: float = 0.3
    safety_margin: float = 0.2
    max_speed: float = 1.0
    robot_speeds: Tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    robot_laterals: Tuple[float, ...] = (-3.0, -2.5, -2.0, -1.6, -1.2, -0.8, -0.5, -0.2,
                                         0.2, 0.5, 0.8, 1.2, 1.6, 2.0, 2.5, 3.0)
    robot_flex_scales: Tuple[float, ...] = (0.1,)
    robot_goal_noise: float = 0.1
    robot_via_noise: float = 0.3
    robot_progress_weight: float = 6.0
    robot_retime: int = 2
    robot_retime_min: float = 0.5
    evasive_moves: Tuple[Tuple[float, float, float], ...] = (
        (0.0, 0.0, 0.8), (-0.6, 0.0, 1.2), (0.0, 0.5, 0.8), (0.0, -0.5, 0.8), (0.0, 1.0, 1.2), (0.0, -1.0, 1.2),
        (-0.5, 0.8, 1.2), (-0.5, -0.8, 1.2))
    escape_headings: int = 16
    escape_speed: float = 1.0

    def __post_init__(self) -> None:
        _check_types(self)


@dataclass(frozen=True)
class InferenceConfig:
    """The inference part of ``SIGPConfig``: overlap, interaction, chance
    constraint, selection and precision. Fields: see ``SIGPConfig``."""

    overlap: str = "pointwise"
    pointwise_method: str = "table"
    overlap_substeps: int = 1
    interaction_weight: float = 2.0
    safety_horizon: float = 1.6
    max_collision_prob: float = 0.1
    risk_margin: float = -1.0
    risk_velocity_std: float = 0.0
    risk_weights: str = "prior"
    horizon_risk_weight: float = 0.0
    selection: str = "star"
    num_samples: int = 500
    max_enumeration: int = 200_000
    seed: int = 0
    dtype: str = "float32"

    def __post_init__(self) -> None:
        _check_types(self)


#: The parts of ``SIGPConfig``, by name (``SIGPConfig.part(name)``).
CONFIG_PARTS = {"crowd": CrowdModelConfig, "robot": RobotSideConfig, "inference": InferenceConfig}


def _check_types(cfg: Any) -> None:
    """Every field of a config dataclass with the type of its default (lists -> tuples)."""
    for f in fields(cfg):
        object.__setattr__(cfg, f.name, _typed(f.name, getattr(cfg, f.name), f.default, type(cfg).__name__))


@dataclass(frozen=True)
class SIGPConfig(InferenceConfig, RobotSideConfig, CrowdModelConfig):
    """Everything the planner needs besides learned parameters, in three parts
    (``part(name)``, ``with_part(part)``): the crowd model's
    (``CrowdModelConfig``: ``dt``, ``horizon``, ``history``, ``ped_*`` of the
    bases), the robot's (``RobotSideConfig``: radii, margin, speed, robot
    bases) and inference (``InferenceConfig``). The fields stay flat:
    ``SIGPConfig(max_speed=0.8)``, ``cfg.max_speed``, ``dataclasses.replace``.

    Time and geometry:
        dt: planner step (s); history and horizon are sampled at this step.
        horizon: ``T``, number of future steps.
        history: ``m``, number of past steps the planner reads (pedestrians).
        robot_history: past steps of its own the robot's prior is conditioned
            on (1 = position only, the default: the velocity is the holonomic
            robot's command, so a basis starts at its own speed; 2 carries the
            current velocity, and a basis from rest starts at about half its
            speed). Acceleration limits are the robot profile's (``for_robot``).
        robot_radius, ped_radius: body radii (m).
        safety_margin: added to the robot-pedestrian contact distance (m).
            Default 0.2, chosen at the tuning seeds (0.25 before: 0.2 kept
            success and cut nav time 0.1-0.5 s in every scenario there).
        max_speed: robot speed limit (m/s).

    Bases:
        ped_intents: heuristic pedestrian intentions, ``(speed_factor,
            turn_angle_rad)`` or ``(speed_factor, turn_angle_rad, log_prior)``
            around the constant-velocity endpoint. The log-prior (default 0)
            is how much less likely than walking on the intention is a priori:
            it sets how much the planner expects people to make way.
        ped_flex_scales, robot_flex_scales: flexibility scales ``alpha``
            (the robot's 0.1, chosen at the tuning seed with ``robot_history``
            1: a 1-sigma tube of 0.08 m at 1.6 s where 0.25 with the velocity
            gave 0.11 m; 0.16, the same width, was no better).
        ped_goal_noise: std (m) of a pedestrian's goal pseudo-observation.
        ped_noise_scale: std (m) of the tracking noise on a pedestrian's observed
            positions, the initial ``noise_scale`` of the crowd model's kernel
            (``TimeKernel``; a saved checkpoint's config holds the learned one).
            0.02 (before: 0.05), chosen for navigation at the tuning seeds: the
            constant-velocity estimate then follows a turn within about 0.5 s
            instead of 0.75 s. The likelihood fitted on recorded crowds takes it
            to about 0.01 m; the training recipe starts from 0.05
            (``configs/train/base.yaml``), and ``sigp evaluate``'s untrained fan
            keeps the 0.05 its tables were measured with.
        ped_acceleration: spectral density (m^2/s^3) of a pedestrian's white
            random acceleration, the initial ``acceleration`` of the crowd
            model's kernel (a saved checkpoint's config holds the learned one):
            how fast a walker's predicted position spreads beyond constant
            velocity (variance ``q t^3 / 3`` at ``t`` s ahead). Default 0.1; 0.15, 0.2 and
            0.3, measured at the tuning seeds, made the robot slower in every
            scenario and safer only among crowdnav_pp's goal-changing people
            (README); the likelihood fitted on recorded crowds gives 0.03-0.05.
        ped_track_noise: weight ``w >= 0`` of a pedestrian's own noise estimate:
            its observations' noise variance is the kernel's plus ``w`` times the
            residual variance of a quadratic fit to its observed history
            (``track_noise.track_noise_var``); 0 (the default): the kernel's alone.
        ped_speed_flex: speed-dependent flexibility (off by default): each
            pedestrian's basis covariances are multiplied by
            ``g(s) = ((c + s) / (c + ped_speed_ref))^2`` of its observed speed
            ``s`` (m/s, the constant-velocity estimate's displacement over the
            horizon), ``c > 0`` a learned offset (m/s; ``CrowdModel.speed_offset``,
            stored raw behind a softplus): a standing person's position spreads
            less than a walker's. ``ped_speed_ref``: the speed (m/s) at which
            ``g = 1``; ``ped_speed_offset``: the initial ``c`` (a saved
            checkpoint's config holds the learned one).
        robot_speeds: fractions of ``max_speed`` (> 0: no standing-still basis,
            which brings back the freezing robot, SIGP.md section 9).
        robot_laterals: lateral via-point offsets (m).
        robot_goal_noise, robot_via_noise: std (m) of the robot's target and
            via-point pseudo-observations.
        robot_progress_weight: log-prior ``w * speed_fraction`` of each robot
            intention: how much the robot values progress (nats at full speed).
        robot_retime: re-timing passes of the robot's bases (0: off, the
            target reached at ``reach / speed`` whatever the detour): each
            intention is timed for its route through its via-point, then
            stretched so that its mean's step speeds, from the robot's
            current velocity, stay within ``max_speed``
            (``bases.retimed_robot_bases``).
        robot_retime_min: the smallest factor a re-timing pass may multiply
            a basis's time by, in ``(0, 1]`` (1: times are only stretched;
            ``< 1``: a basis whose mean peaks below its own speed, as one
            slowing down into a target a few steps ahead does, is also
            shortened by ``peak / speed``, down to this factor, so that the
            robot keeps its speed up to the goal). Needs ``robot_retime``.
            Default 0.5 (chosen at the tuning seeds); checkpoints written
            before the field load with 1 (``LEGACY_CONFIG_VALUES``). The
            re-timed bases are conditioned in float64 so that the passes'
            feedback (each pass's times from the mean of the pass before)
            does not amplify float32 rounding.

    Inference:
        overlap: ``"pointwise"`` | ``"paper-joint"`` | ``"small-radius"``.
        pointwise_method: ``"table"`` (fast interpolation) | ``"exact"`` (quadrature).
        overlap_substeps: pointwise collision checks per step (``1``: at the
            steps only; ``s > 1``: ``s - 1`` interpolated times in between).
        interaction_weight: ``beta`` in ``log alpha = log w + beta sum log Lambda``
            (1: the paper's joint mixture). Larger values make a likely
            collision cost more than the robot's detour and progress terms;
            2 is this project's measured default (README, navigation results).
        safety_horizon: seconds ahead (a multiple of ``dt``; 0: off) over
            which the chance constraint holds: a regular robot basis is
            feasible only if at every step of it the probability of contact
            (within ``contact_distance``) with anybody is at most
            ``max_collision_prob``; the argmax runs over the feasible bases.
        max_collision_prob: the constraint's bound, in ``(0, 1]``. Default
            0.1, chosen at the tuning seeds (0.05 before: as safe there and
            0.2-0.6 s slower in every scenario).
        risk_margin: the margin (m) added to the two radii in the chance
            constraint's contact distance (``< 0``: ``safety_margin``, the
            soft terms' margin).
        risk_velocity_std: std (m/s, per coordinate) of a person's velocity
            error assumed by the chance constraint: ``(risk_velocity_std t)^2``
            is added to every pedestrian basis's variance ``t`` s ahead (0: the
            bases' own variance), so that the constraint's probabilities can
            grow with time like prediction errors do.
        risk_weights: ``"prior"`` (each person's basis weights as observed:
            people cannot react within the window) | ``"conditional"`` (the
            weights conditioned on the robot basis, ``w Lambda^beta``).
        horizon_risk_weight: ``gamma >= 0`` (opt-in; 0: off): every robot
            basis's log-weight gains ``gamma sum_i log sum_k w_ik Lambda_lik``,
            the log-probability, under each person's *prior* basis weights, of
            no contact over the whole horizon (``select.marginal_per_robot``). The
            star argmax lets each person take the basis that suits the robot's
            best, which is optimistic where people do not react to the robot;
            this term charges a basis for the contact its prior predictions
            still expect. Star factorisation unchanged (the term depends on the
            robot basis only). Measured in the README (navigation results).
        evasive_moves: fallback robot bases ``(forward m, left m, time s)``
            in the goal frame (brake, back off, sidestep); taken only when no
            regular basis is feasible, then the least risky basis of all.
        escape_headings: number of straight-line escape bases added to the
            fallbacks (0: none): the robot leaving its position now at
            ``escape_speed * max_speed`` along ``escape_headings`` evenly
            spaced headings (the first towards the goal), a velocity a
            holonomic robot takes within one step; unlike the evasive moves
            (GP means that carry its current velocity) they include running
            away at full speed in any direction, which is what is left when
            someone faster than the robot closes in from behind or the side.
            Fallbacks like the evasive moves: taken only when no regular basis
            is feasible. 16 is this project's measured default (README,
            ``crowdnav_pp``).
        escape_speed: their speed, a fraction of ``max_speed`` in ``(0, 1]``.
        selection: ``"star"`` | ``"full"`` | ``"sampled"``.
        num_samples: joint bases drawn by ``"sampled"``.
        max_enumeration: ``"full"`` enumerates exactly up to this many joint
            bases, coordinate ascent from the star solution above.
        seed: seed of the ``"sampled"`` selection's generator.
        dtype: ``"float32"`` | ``"float64"``.
    """

    def __post_init__(self) -> None:
        _check_types(self)  # every field's type, named (``dt="0.4"``, ``horizon=12.5``); lists -> tuples

        def bad(name: str, why: str) -> None:
            raise ValueError(f"SIGPConfig.{name}: {why}, got {getattr(self, name)!r}")

        for name in ("dt", "max_speed", "ped_goal_noise", "robot_goal_noise", "robot_via_noise", "interaction_weight"):
            if not getattr(self, name) > 0:
                bad(name, "must be > 0")
        if not (self.ped_noise_scale > 0 and math.isfinite(self.ped_noise_scale)):
            bad("ped_noise_scale", "must be finite and > 0 (m)")
        if not (self.ped_acceleration > 0 and math.isfinite(self.ped_acceleration)):
            bad("ped_acceleration", "must be finite and > 0 (m^2/s^3)")
        for name in ("ped_speed_ref", "ped_speed_offset"):
            if not getattr(self, name) > 0:
                bad(name, "must be > 0 (m/s)")
        for name in ("robot_radius", "ped_radius", "safety_margin", "ped_track_noise"):
            if not getattr(self, name) >= 0:
                bad(name, "must be >= 0")
        for name in ("horizon", "history", "robot_history", "num_samples", "max_enumeration", "overlap_substeps"):
            if int(getattr(self, name)) < 1:
                bad(name, "must be >= 1")
        if self.robot_history > self.history:
            bad("robot_history", f"must be <= history ({self.history})")
        for name in ("ped_flex_scales", "robot_flex_scales", "robot_speeds"):
            vals = getattr(self, name)
            if len(vals) == 0 or not all(v > 0 for v in vals):
                bad(name, "must be a non-empty tuple of values > 0")
        if len(self.robot_laterals) == 0:
            bad("robot_laterals", "must not be empty")
        if len(self.ped_intents) == 0 or not all(len(p) in (2, 3) and p[0] > 0 for p in self.ped_intents):
            bad("ped_intents", "must be non-empty (speed_factor > 0, turn_angle[, log_prior]) tuples")
        if not self.safety_horizon >= 0:
            bad("safety_horizon", "must be >= 0 (seconds; 0 turns the chance constraint off)")
        if not 0.0 < self.max_collision_prob <= 1.0:
            bad("max_collision_prob", "must be in (0, 1]")
        if not 0.0 <= self.horizon_risk_weight < float("inf"):
            bad("horizon_risk_weight", "must be finite and >= 0 (0 turns it off)")
        if self.risk_weights not in RISK_WEIGHTS:
            bad("risk_weights", f"must be one of {RISK_WEIGHTS}")
        if not all(len(e) == 3 and e[2] > 0 for e in self.evasive_moves):
            bad("evasive_moves", "must be (forward, left, time > 0) triples")
        if self.escape_headings < 0:
            bad("escape_headings", "must be >= 0")
        if not 0.0 < self.escape_speed <= 1.0:
            bad("escape_speed", "must be in (0, 1] (a fraction of max_speed)")
        if self.robot_retime < 0:
            bad("robot_retime", "must be >= 0 (passes; 0 turns re-timing off)")
        if not 0.0 < self.robot_retime_min <= 1.0:
            bad("robot_retime_min", "must be in (0, 1] (1: re-timing never shortens a basis)")
        if not self.risk_velocity_std >= 0:
            bad("risk_velocity_std", "must be >= 0 (m/s)")
        if self.overlap not in OVERLAP_MODES:
            bad("overlap", f"must be one of {OVERLAP_MODES}")
        if self.pointwise_method not in POINTWISE_METHODS:
            bad("pointwise_method", f"must be one of {POINTWISE_METHODS}")
        if self.selection not in SELECTION_MODES:
            bad("selection", f"must be one of {SELECTION_MODES}")
        if self.dtype not in DTYPES:
            bad("dtype", f"must be one of {tuple(DTYPES)}")

    @property
    def torch_dtype(self) -> torch.dtype:
        return DTYPES[self.dtype]

    @property
    def num_robot_bases(self) -> int:
        """``L``."""
        return len(self.robot_speeds) * len(self.robot_laterals) * len(self.robot_flex_scales)

    @property
    def num_fallback_bases(self) -> int:
        """``E``: fallback robot bases (``evasive_moves`` then ``escape_headings``, x robot
        flexibility scales); ``robot_basis`` indices ``L .. L + E - 1`` are these."""
        return (len(self.evasive_moves) + self.escape_headings) * len(self.robot_flex_scales)

    @property
    def contact_distance(self) -> float:
        """Robot-pedestrian contact distance used by the overlap (m)."""
        return self.robot_radius + self.ped_radius + self.safety_margin

    @property
    def risk_contact_distance(self) -> float:
        """Robot-pedestrian contact distance of the chance constraint (m)."""
        margin = self.safety_margin if self.risk_margin < 0 else self.risk_margin
        return self.robot_radius + self.ped_radius + margin

    def part(self, name: str) -> Any:
        """One part of this config: ``"crowd"`` (``CrowdModelConfig``), ``"robot"``
        (``RobotSideConfig``) or ``"inference"`` (``InferenceConfig``)."""
        if name not in CONFIG_PARTS:
            raise ValueError(f"SIGPConfig.part: name must be one of {tuple(CONFIG_PARTS)}, got {name!r}")
        cls = CONFIG_PARTS[name]
        return cls(**{f.name: getattr(self, f.name) for f in fields(cls)})

    @property
    def crowd(self) -> CrowdModelConfig:
        """The crowd model's part (``part("crowd")``)."""
        return self.part("crowd")

    def with_part(self, part: Any) -> "SIGPConfig":
        """This config with every field of ``part`` (a ``CONFIG_PARTS`` instance) taken from it."""
        if type(part) not in CONFIG_PARTS.values():
            raise ValueError(f"SIGPConfig.with_part: expected one of {[c.__name__ for c in CONFIG_PARTS.values()]}, "
                             f"got {type(part).__name__}")
        return replace(self, **{f.name: getattr(part, f.name) for f in fields(part)})

    def to_dict(self) -> Dict[str, Any]:
        """Plain dict (lists for tuples), safe for ``torch.save(..., weights_only)`` and JSON."""
        def plain(v: Any) -> Any:
            if isinstance(v, tuple):
                return [plain(x) for x in v]
            return v
        return {k: plain(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "SIGPConfig":
        """Inverse of ``to_dict``; unknown keys are an error naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"SIGPConfig: unknown keys {unknown}; valid keys: {sorted(known)}")
        return cls(**d)


def _typed(name: str, value: Any, default: Any, owner: str = "SIGPConfig") -> Any:
    """``value`` for field ``name`` with the type of its ``default`` (lists become tuples);
    a ``ValueError`` naming the field when the type is wrong."""
    def bad(what: str) -> ValueError:
        return ValueError(f"{owner}.{name}: expected {what}, got {value!r} ({type(value).__name__})")

    def number(v: Any) -> bool:  # numpy scalars included (numbers.Real)
        return isinstance(v, numbers.Real) and not isinstance(v, (bool, np_bool))

    if isinstance(default, bool):
        if not isinstance(value, (bool, np_bool)):
            raise bad("true or false")
        return bool(value)
    if isinstance(default, int):
        if isinstance(value, (bool, np_bool)) or not isinstance(value, numbers.Integral):
            raise bad("an integer")
        return int(value)
    if isinstance(default, float):
        if not number(value):
            raise bad("a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise bad("a list")
        nested = bool(default) and isinstance(default[0], tuple)
        out = []
        for item in value:
            if nested:
                if not isinstance(item, (list, tuple)) or not all(number(x) for x in item):
                    raise bad("a list of lists of numbers")
                out.append(tuple(float(x) for x in item))
            else:
                if not number(item):
                    raise bad("a list of numbers")
                out.append(float(item))
        return tuple(out)
    return value
