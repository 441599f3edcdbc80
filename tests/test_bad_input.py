"""Bad and degenerate input to SIGPPlanner.plan: clear errors naming the
argument (and the pedestrian and step), finite plans on degenerate scenes,
and a hypothesis fuzz asserting no NaN ever leaves ``plan``."""
import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sigp_torch import SIGPConfig, SIGPPlanner

F64 = torch.float64
_PLANNERS = {}


def planner(**changes):
    key = tuple(sorted(changes.items()))
    if key not in _PLANNERS:
        _PLANNERS[key] = SIGPPlanner(SIGPConfig(**changes))
    return _PLANNERS[key]


def scene(rng, n=3, m=8):
    rh = np.array([[0.0, 0.0], [0.4, 0.0]])
    rg = np.array([5.0, 0.0])
    ph = rng.normal(0, 3, (n, 1, 2)) + rng.normal(0, 0.4, (n, 1, 2)) * np.arange(m)[None, :, None]
    return rh, rg, ph


def assert_finite_plan(out, cfg, n):
    for name in ("velocity", "robot_mean", "robot_var", "score", "log_normaliser"):
        t = getattr(out, name)
        assert torch.isfinite(t).all(), (name, t)
    assert out.velocity.shape == (2,)
    assert float(out.velocity.norm()) <= cfg.max_speed * (1 + 1e-5)
    assert 0 <= int(out.robot_basis) < cfg.num_robot_bases + cfg.num_fallback_bases
    assert out.ped_bases.shape == (n,)
    assert ((out.ped_bases >= -1) & (out.ped_bases < cfg.num_ped_bases)).all()


# ------------------------------------------------------- non-finite values
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nonfinite_robot_history_is_named(rng, bad):
    rh, rg, ph = scene(rng)
    rh[1, 0] = bad
    with pytest.raises(ValueError, match=r"robot_history.*step 1"):
        planner().plan(rh, rg, ph)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nonfinite_goal_is_named(rng, bad):
    rh, rg, ph = scene(rng)
    rg[1] = bad
    with pytest.raises(ValueError, match="robot_goal"):
        planner().plan(rh, rg, ph)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nonfinite_pedestrian_history_names_pedestrian_and_step(rng, bad):
    rh, rg, ph = scene(rng, n=4)
    ped, step = int(rng.integers(0, 4)), int(rng.integers(0, 8))
    ph[ped, step, int(rng.integers(0, 2))] = bad
    with pytest.raises(ValueError, match=rf"peds_history.*pedestrian {ped}, step {step}\b"):
        planner().plan(rh, rg, ph)


def test_nan_inside_masked_entry_is_ignored(rng):
    rh, rg, ph = scene(rng)
    mask = np.ones((3, 8), bool)
    mask[1, 2] = mask[2, 0] = False
    clean = planner(dtype="float64").plan(rh, rg, ph, torch.tensor(mask))
    ph2 = ph.copy()
    ph2[1, 2] = np.nan
    ph2[2, 0] = [np.inf, -np.inf]
    out = planner(dtype="float64").plan(rh, rg, ph2, torch.tensor(mask))
    assert torch.equal(out.velocity, clean.velocity) and torch.equal(out.score, clean.score)
    assert torch.equal(out.ped_bases, clean.ped_bases)


# --------------------------------------------------------------- shapes
@pytest.mark.parametrize("which, arg", [
    ("robot_history", lambda rh, rg, ph: (rh[:, :1], rg, ph)),
    ("robot_history", lambda rh, rg, ph: (rh[0], rg, ph)),
    ("robot_history", lambda rh, rg, ph: (np.zeros((0, 2)), rg, ph)),
    ("robot_goal", lambda rh, rg, ph: (rh, rg[:1], ph)),
    ("robot_goal", lambda rh, rg, ph: (rh, np.zeros((1, 2)), ph)),
    ("peds_history", lambda rh, rg, ph: (rh, rg, ph[..., :1])),
    ("peds_history", lambda rh, rg, ph: (rh, rg, ph[0])),
    ("peds_history", lambda rh, rg, ph: (rh, rg, ph[:, :0])),
])
def test_mismatched_shapes_name_the_argument(rng, which, arg):
    with pytest.raises(ValueError, match=which):
        planner().plan(*arg(*scene(rng)))


def test_bad_mask_is_named(rng):
    rh, rg, ph = scene(rng)
    with pytest.raises(ValueError, match="peds_mask"):
        planner().plan(rh, rg, ph, torch.ones(3, 7, dtype=torch.bool))
    with pytest.raises(ValueError, match="peds_mask"):
        planner().plan(rh, rg, ph, torch.ones(2, 8, dtype=torch.bool))
    with pytest.raises(ValueError, match="peds_mask"):
        planner().plan(rh, rg, ph, torch.ones(3, 8))  # not bool


def test_bad_agent_mask_is_named(rng):
    rh, rg, ph = scene(rng)
    with pytest.raises(ValueError, match="agent_mask"):
        planner().plan_batch(rh[None], rg[None], ph[None], agent_mask=torch.ones(1, 2, dtype=torch.bool))


# -------------------------------------------------------------- config
@pytest.mark.parametrize("field, value", [
    ("robot_radius", -0.1), ("ped_radius", -0.3), ("safety_margin", -1e-3), ("robot_radius", float("nan")),
    ("dt", 0.0), ("dt", -0.4), ("max_speed", -1.0), ("ped_goal_noise", 0.0), ("robot_goal_noise", -0.1),
    ("robot_via_noise", 0.0),
    ("ped_flex_scales", (0.5, -1.0)), ("robot_flex_scales", (0.0,)), ("ped_flex_scales", ()),
    ("robot_speeds", (-0.5, 1.0)), ("horizon", 0), ("num_samples", 0),
    ("interaction_weight", 0.0), ("overlap_substeps", 0),
    ("overlap", "joint"), ("pointwise_method", "fast"), ("selection", "best"), ("dtype", "float16"),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"SIGPConfig\.{field}"):
        SIGPConfig(**{field: value})


# --------------------------------------------------------- degenerate scenes
def test_goal_on_top_of_stationary_robot_gives_zero_velocity(rng):
    for dtype in ("float32", "float64"):
        rh = np.array([[1.0, 2.0], [1.0, 2.0]])
        _, _, ph = scene(rng)
        out = planner(dtype=dtype).plan(rh, rh[-1], ph)
        assert_finite_plan(out, planner(dtype=dtype).config, 3)
        assert float(out.velocity.norm()) < 1e-5


def test_goal_on_top_of_moving_robot_brakes(rng):
    # arriving at 1 m/s: the plan is finite and brakes hard (the goal is a soft
    # pseudo-observation, so the first step may overshoot a little)
    rh = np.array([[0.6, 2.0], [1.0, 2.0]])
    _, _, ph = scene(rng)
    for dtype in ("float32", "float64"):
        out = planner(dtype=dtype).plan(rh, rh[-1], ph)
        assert_finite_plan(out, planner(dtype=dtype).config, 3)
        assert float(out.velocity.norm()) < 0.5


@pytest.mark.parametrize("empty", [np.zeros((0, 8, 2)), np.zeros((0,)), []])
def test_zero_pedestrians(rng, empty):
    rh, rg, _ = scene(rng)
    for dtype in ("float32", "float64"):
        out = planner(dtype=dtype).plan(rh, rg, empty)
        assert_finite_plan(out, planner(dtype=dtype).config, 0)
        # nobody around: full speed towards the goal (along +x)
        assert float(out.velocity[0]) > 0.9 * planner().config.max_speed


def test_pedestrian_with_one_observation(rng):
    rh, rg, ph = scene(rng)
    mask = np.ones((3, 8), bool)
    mask[0] = False
    mask[0, 5] = True  # one observation, not the last step
    out = planner().plan(rh, rg, ph, torch.tensor(mask))
    assert_finite_plan(out, planner().config, 3)
    assert out.ped_bases[0] >= 0
    out = planner().plan(rh, rg, ph[:, -1:])  # everybody seen once (m = 1)
    assert_finite_plan(out, planner().config, 3)


def test_pedestrian_with_no_observation(rng):
    rh, rg, ph = scene(rng)
    mask = np.ones((3, 8), bool)
    mask[1] = False
    for dtype in ("float32", "float64"):
        out = planner(dtype=dtype).plan(rh, rg, ph, torch.tensor(mask))
        assert_finite_plan(out, planner(dtype=dtype).config, 3)
        assert out.ped_bases[1] == -1 and (out.ped_bases[[0, 2]] >= 0).all()
    out = planner().plan(rh, rg, ph, torch.zeros(3, 8, dtype=torch.bool))
    assert_finite_plan(out, planner().config, 3)
    assert (out.ped_bases == -1).all()


@pytest.mark.parametrize("changes", [dict(), dict(dtype="float64", pointwise_method="exact"),
                                     dict(overlap="paper-joint"), dict(overlap="small-radius"),
                                     dict(selection="full"), dict(selection="sampled")])
def test_agents_at_the_same_point(rng, changes):
    rh, rg, ph = scene(rng)
    ph[0] = rh[-1]  # a pedestrian standing exactly on the robot
    ph[1] = ph[2]  # two pedestrians on top of each other
    out = planner(**changes).plan(rh, rg, ph)
    assert_finite_plan(out, planner(**changes).config, 3)


# ----------------------------------------------------------------- fuzz
coords = st.floats(-20.0, 20.0, allow_nan=False, width=32)
CONFIGS = [dict(), dict(dtype="float64"), dict(pointwise_method="exact"), dict(overlap="paper-joint"),
           dict(overlap="small-radius"), dict(selection="full"), dict(selection="sampled", num_samples=50)]


@st.composite
def scenes(draw):
    n = draw(st.integers(0, 3))
    m = draw(st.integers(1, 8))
    m_r = draw(st.integers(1, 3))
    rh = draw(hnp.arrays(np.float64, (m_r, 2), elements=coords))
    goal = draw(hnp.arrays(np.float64, (2,), elements=coords))
    ph = draw(hnp.arrays(np.float64, (n, m, 2), elements=coords))
    mask = draw(hnp.arrays(np.bool_, (n, m)))
    # a realistic walker too: smooth track near the robot, maybe touching it
    if n > 0 and draw(st.booleans()):
        v = draw(hnp.arrays(np.float64, (2,), elements=st.floats(-2, 2, width=32)))
        ph[0] = rh[-1] + v * (np.arange(m) - m + 1)[:, None] * 0.4
    cfg = draw(st.sampled_from(range(len(CONFIGS))))
    return rh, goal, ph, mask, cfg


@settings(max_examples=250, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_fuzz_plan_never_returns_nan(sc):
    rh, goal, ph, mask, cfg_i = sc
    p = planner(**CONFIGS[cfg_i])
    out = p.plan(rh, goal, ph, torch.tensor(mask))
    n = ph.shape[0]
    assert_finite_plan(out, p.config, n)
    # pedestrians with no observation are exactly the -1 entries
    assert (out.ped_bases == -1).tolist() == (~mask.any(-1)).tolist()
    assert not math.isnan(out.seconds)


# ---- layouts that may be time-major, and histories at another spacing (issue: robot-ready input)
def test_time_major_pedestrians_without_a_mask_are_refused_with_the_fix():
    planner = SIGPPlanner(SIGPConfig())
    rh, goal = torch.zeros(2, 2), torch.tensor([5.0, 0.0])
    time_major = torch.randn(8, 5, 2)  # (m=8 steps, n=5 people)
    with pytest.raises(ValueError, match=r"shape \(8, 5, 2\) is ambiguous.*transpose\(0, 1\).*peds_mask") as err:
        planner.plan(rh, goal, time_major)
    assert "\n" not in str(err.value)
    # the fix the message gives works, and so does confirming the layout with a mask
    planner.plan(rh, goal, time_major.transpose(0, 1))
    planner.plan(rh, goal, time_major, torch.ones(8, 5, dtype=torch.bool))


def test_time_major_pedestrians_with_a_pedestrian_major_mask_blame_the_history():
    planner = SIGPPlanner(SIGPConfig())
    rh, goal = torch.zeros(2, 2), torch.tensor([5.0, 0.0])
    with pytest.raises(ValueError, match=r"^peds_history: shape \(8, 5, 2\) looks time-major"):
        planner.plan(rh, goal, torch.randn(8, 5, 2), torch.ones(5, 8, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"^peds_history: shape \(2, 8, 5, 2\) looks time-major.*transpose\(1, 2\)"):
        planner.plan_batch(torch.zeros(2, 2, 2), torch.zeros(2, 2), torch.randn(2, 8, 5, 2),
                           torch.ones(2, 5, 8, dtype=torch.bool))


def test_history_spacing_other_than_dt_warns():
    planner = SIGPPlanner(SIGPConfig())
    rh, goal, peds = torch.zeros(2, 2), torch.tensor([5.0, 0.0]), torch.randn(3, 8, 2)
    with pytest.warns(UserWarning, match=r"history_dt=0.1 s differs from the planner's step config.dt=0.4 s"):
        planner.plan(rh, goal, peds, history_dt=0.1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        planner.plan(rh, goal, peds, history_dt=0.42)  # within 10%
    with pytest.raises(ValueError, match="history_dt"):
        planner.plan(rh, goal, peds, history_dt=-1.0)


@pytest.mark.parametrize("kw, needle", [({"dt": "0.4"}, "SIGPConfig.dt: expected a number"),
                                        ({"horizon": 12.5}, "SIGPConfig.horizon: expected an integer"),
                                        ({"overlap": 3}, "SIGPConfig.overlap: expected a string"),
                                        ({"robot_speeds": [0.5, "x"]}, "SIGPConfig.robot_speeds")])
def test_config_type_errors_name_the_field(kw, needle):
    with pytest.raises(ValueError, match=needle):
        SIGPConfig(**kw)
    assert SIGPConfig(max_speed=np.float32(1.5), horizon=np.int64(10)).horizon == 10  # numpy scalars are fine
