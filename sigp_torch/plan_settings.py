"""The planner's tensors and scalars as the core reads them: ``PlannerParams``
(learned or tabulated tensors) and ``PlanSettings`` (the scalars of a
``SIGPConfig``, ``settings_from_config``); ``core`` re-exports all three."""
from typing import NamedTuple

import torch


class PlannerParams(NamedTuple):
    """The tensors of a planner.

    robot_hyper, ped_hyper ``(4,)`` (``TimeKernel.hyper()``); robot_flex
    ``(S_r,)``, ped_flex ``(S,)`` flexibility scales and their log-priors
    ``robot_log_flex_prior (S_r,)``, ``ped_log_flex_prior (S,)``;
    robot_speeds ``(P,)``, robot_laterals ``(Q,)``; evasive ``(E, 3)`` rows
    ``(forward m, left m, time s)`` of the fallback moves; table: the
    non-collision table (``overlap.noncollision_table``; any tensor when the
    method is ``"exact"``); ped_speed_offset ``(1,)``: the offset ``c`` (m/s) of the
    speed-dependent flexibility (``SIGPConfig.ped_speed_flex``), ``(0,)`` when it is off.

    Fixed-time factors (``core.fixed_factors``: what the GP conditionings whose
    times and noises do not depend on the scene compute before they read its
    positions, kept per parameter state; empty tensors: computed per call, as
    under autograd): evasive_chol ``(E + D, C, C)``, evasive_v ``(E + D, C, T)``,
    evasive_cov ``(E + D, T, T)`` of the evasive moves and escape lines
    (``posterior.gp_factor``); ped_k_cv ``(m + 2, m + 2)`` and ped_k_bases
    ``(m + 1 + T, m + 1 + T)``: the pedestrian kernel matrices of the
    constant-velocity estimate and of the bases (``posterior.gp_kernel_all``).
    Used only where their shapes match the call's (else computed), and valid
    for the settings they were built with (``settings_from_config`` of the
    planner's config). robot_frame_mean ``(L + E, T, 2)``, robot_frame_cov
    ``(L + E, T, T)``, robot_frame_var ``(L + E, T)``, robot_frame_log_w ``(L + E,)``,
    robot_frame_loglik ``(I,)``, robot_frame_reach ``(1,)``: every robot basis in
    the goal frame for a history of one position and a goal out of reach, and
    the distance from which a goal is out of reach (``core.robot_frame_bases``; empty: computed
    per call).
    """

    robot_hyper: torch.Tensor
    ped_hyper: torch.Tensor
    robot_flex: torch.Tensor
    ped_flex: torch.Tensor
    robot_log_flex_prior: torch.Tensor
    ped_log_flex_prior: torch.Tensor
    robot_speeds: torch.Tensor
    robot_laterals: torch.Tensor
    evasive: torch.Tensor
    table: torch.Tensor
    ped_speed_offset: torch.Tensor
    evasive_chol: torch.Tensor
    evasive_v: torch.Tensor
    evasive_cov: torch.Tensor
    ped_k_cv: torch.Tensor
    ped_k_bases: torch.Tensor
    robot_frame_mean: torch.Tensor
    robot_frame_cov: torch.Tensor
    robot_frame_var: torch.Tensor
    robot_frame_log_w: torch.Tensor
    robot_frame_loglik: torch.Tensor
    robot_frame_reach: torch.Tensor


class PlanSettings(NamedTuple):
    """The scalars of ``SIGPConfig`` the core reads (``settings_from_config``).

    ``safety_steps``: planner steps covered by the chance constraint (0: off);
    ``traceable``: no Python branch on tensor values (for ``torch.export``);
    ``risk_contact_distance``, ``risk_velocity_std``: the chance constraint's
    contact distance and velocity error (``SIGPConfig``; when they equal
    ``contact_distance`` and 0 its window comes with the overlap);
    ``escape_headings``, ``escape_velocity`` (m/s): the straight-line fallbacks;
    ``robot_retime_min``, ``ped_track_noise``, ``ped_speed_ref``, ``horizon_risk_weight``,
    ``ped_radius``: those ``SIGPConfig`` fields (``ped_radius``: the radius of a person whose
    own is not given, ``core.radius_extra``).
    """

    dt: float
    horizon: int
    history: int
    robot_history: int
    max_speed: float
    ped_goal_noise: float
    robot_goal_noise: float
    robot_via_noise: float
    robot_progress_weight: float
    robot_retime: int
    contact_distance: float
    ped_contact_distance: float
    overlap: str
    pointwise_method: str
    overlap_substeps: int
    interaction_weight: float
    selection: str
    num_samples: int
    seed: int
    safety_steps: int
    max_collision_prob: float
    risk_weights: str
    traceable: bool
    risk_contact_distance: float
    risk_velocity_std: float
    escape_headings: int
    escape_velocity: float
    robot_retime_min: float
    ped_track_noise: float
    ped_speed_ref: float
    horizon_risk_weight: float
    ped_radius: float


def settings_from_config(cfg, traceable: bool = False) -> PlanSettings:
    """``PlanSettings`` of a ``SIGPConfig`` (plain Python, not scripted)."""
    steps = int(round(float(cfg.safety_horizon) / float(cfg.dt) + 1e-9))
    return PlanSettings(float(cfg.dt), int(cfg.horizon), int(cfg.history), int(cfg.robot_history),
                        float(cfg.max_speed), float(cfg.ped_goal_noise), float(cfg.robot_goal_noise),
                        float(cfg.robot_via_noise), float(cfg.robot_progress_weight), int(cfg.robot_retime),
                        float(cfg.contact_distance),
                        float(2.0 * cfg.ped_radius), str(cfg.overlap), str(cfg.pointwise_method),
                        int(cfg.overlap_substeps), float(cfg.interaction_weight), str(cfg.selection),
                        int(cfg.num_samples), int(cfg.seed), min(steps, int(cfg.horizon)),
                        float(cfg.max_collision_prob), str(cfg.risk_weights), bool(traceable),
                        float(cfg.risk_contact_distance), float(cfg.risk_velocity_std), int(cfg.escape_headings),
                        float(cfg.escape_speed) * float(cfg.max_speed), float(cfg.robot_retime_min),
                        float(cfg.ped_track_noise), float(cfg.ped_speed_ref), float(cfg.horizon_risk_weight),
                        float(cfg.ped_radius))
