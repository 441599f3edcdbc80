"""Navigation metrics on hand-made trajectories (expected values worked out by hand)."""

import math

import numpy as np
import pytest

from sigp_torch.sim.metrics import (
    aggregate,
    bootstrap_interval,
    episode_metrics,
    gaps,
    t_interval,
    wilson_interval,
)


def _line(xs, y=0.0):
    return np.array([[x, y] for x in xs], float)


COMMON = dict(robot_radius=0.3, human_radii=0.3, pref_speed=1.0, goal_tolerance=0.3)


def test_success_with_one_close_pass():
    # Robot along x at 1 m/s (dt 0.5): x = 0, 0.5, ..., 3.0 (states 0..6); goal (3, 0).
    robot = _line([0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    # A person standing at (1.5, 0.75): gap at x=1.5 is 0.75 - 0.6 = 0.15 (< 0.2);
    # at x=1.0 / 2.0 it is sqrt(0.25 + 0.5625) - 0.6 = 0.3014 (>= 0.2).
    humans = np.tile([[1.5, 0.75]], (7, 1, 1))
    m = episode_metrics(robot, humans, 0.5, np.array([3.0, 0.0]), time_limit=10.0,
                        plan_times=np.array([0.1, 0.2, 0.3, 0.4]), **COMMON)
    assert m.success and not m.collision and not m.timeout and not m.error
    assert m.nav_time == pytest.approx(3.0)  # first state within 0.3 m of the goal: k = 6
    assert m.discomfort == pytest.approx(1 / 6)  # 1 of states 1..6
    assert m.min_gap == pytest.approx(0.15)
    assert m.path_length == pytest.approx(3.0)
    assert m.freezing == pytest.approx(0.0)
    assert m.mean_speed == pytest.approx(1.0)
    assert m.plan_time_median == pytest.approx(0.25)
    # p95 of 4 values, linear: index 0.95 * 3 = 2.85 -> 0.3 + 0.85 * 0.1
    assert m.plan_time_p95 == pytest.approx(0.385)
    assert m.end_step == 6


def test_collision_truncates_the_episode():
    robot = _line([0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    # Person at (1.5, 0.5): gaps 0.518 (x=.5), 0.1071 (x=1), -0.1 (x=1.5): collision at k=3.
    humans = np.tile([[1.5, 0.5]], (7, 1, 1))
    m = episode_metrics(robot, humans, 0.5, np.array([3.0, 0.0]), time_limit=10.0, **COMMON)
    assert m.collision and not m.success and not m.timeout
    assert math.isnan(m.nav_time)
    assert m.end_step == 3
    assert m.discomfort == pytest.approx(2 / 3)  # states 1..3: 0.518, 0.107, -0.1
    assert m.min_gap == pytest.approx(-0.1)
    assert m.path_length == pytest.approx(1.5)


def test_collision_at_the_goal_state_counts_as_collision():
    robot = _line([0.0, 1.0])
    humans = np.array([[[5.0, 5.0]], [[1.0, 0.5]]])  # 0.5 - 0.6 < 0 at the goal state
    m = episode_metrics(robot, humans, 1.0, np.array([1.0, 0.0]), time_limit=10.0, **COMMON)
    assert m.collision and not m.success


def test_freezing_and_timeout_without_people():
    # dt 0.5, threshold 0.1 m/s = 0.05 m per step. Segments: 0.5, 0, 0, 0.02, 0.48
    robot = _line([0.0, 0.5, 0.5, 0.5, 0.52, 1.0])
    humans = np.zeros((6, 0, 2))
    m = episode_metrics(robot, humans, 0.5, np.array([10.0, 0.0]), time_limit=2.5, **COMMON)
    assert m.timeout and not m.success and not m.collision
    assert m.freezing == pytest.approx(3 / 5)
    assert math.isnan(m.min_gap)
    assert m.discomfort == 0.0
    assert m.path_length == pytest.approx(1.0)
    assert math.isnan(m.plan_time_median)


def test_goal_after_time_limit_is_not_success():
    robot = _line([0.0, 1.0, 2.0])
    m = episode_metrics(robot, np.zeros((3, 0, 2)), 1.0, np.array([2.0, 0.0]), time_limit=1.5, **COMMON)
    assert not m.success and m.timeout


def test_absent_people_are_ignored():
    robot = _line([0.0, 0.5, 1.0])
    humans = np.array([[[0.0, 0.0]], [[0.5, 0.0]], [[5.0, 0.0]]])  # on top of the robot...
    present = np.array([[False], [False], [True]])  # ...but not there yet
    m = episode_metrics(robot, humans, 0.5, np.array([9.0, 0.0]), time_limit=10.0, present=present, **COMMON)
    assert not m.collision
    assert m.min_gap == pytest.approx(4.0 - 0.6)
    g = gaps(robot, humans, 0.3, 0.3, present)
    assert np.isinf(g[0, 0]) and g[2, 0] == pytest.approx(3.4)


def test_error_is_neither_success_nor_timeout():
    robot = _line([0.0, 0.5])
    m = episode_metrics(robot, np.zeros((2, 0, 2)), 0.5, np.array([9.0, 0.0]), time_limit=10.0,
                        error=True, **COMMON)
    assert m.error and not (m.success or m.collision or m.timeout)


def test_wilson_interval_known_values():
    iv = wilson_interval(8, 10)
    # p = 0.8, z = 1.96: centre (0.8 + 0.19207) / 1.38415, half 1.96 * 0.16001 / 1.38415
    assert iv.value == pytest.approx(0.8)
    assert iv.low == pytest.approx(0.4902, abs=1e-3)
    assert iv.high == pytest.approx(0.9433, abs=1e-3)
    iv0 = wilson_interval(0, 10)
    assert iv0.low == 0.0 and iv0.high == pytest.approx(0.2775, abs=1e-3)
    assert math.isnan(wilson_interval(0, 0).value)


def test_t_and_bootstrap_intervals():
    iv = t_interval([1, 2, 3, 4, 5])
    # mean 3, s = 1.5811, se = 0.7071, t(0.975, 4) = 2.7764 -> half 1.9632
    assert iv.value == pytest.approx(3.0)
    assert iv.low == pytest.approx(1.0368, abs=1e-3)
    assert iv.high == pytest.approx(4.9632, abs=1e-3)
    assert t_interval([2.0, float("nan")]).n == 1
    b = bootstrap_interval([2.0, 2.0, 2.0])
    assert (b.value, b.low, b.high) == (2.0, 2.0, 2.0)
    b = bootstrap_interval([1, 2, 3, 4, 5], rng=np.random.default_rng(1))
    assert 1.0 <= b.low < 3.0 < b.high <= 5.0


def test_aggregate_counts_and_nav_time_over_successes():
    robot_ok = _line([0.0, 0.5, 1.0])  # reaches goal (1, 0) at k=2 -> 1.0 s
    robot_slow = _line([0.0, 0.5, 1.0, 1.5, 2.0])  # goal (2, 0) at k=4 -> 2.0 s
    none = np.zeros((3, 0, 2))
    eps = [
        episode_metrics(robot_ok, none, 0.5, np.array([1.0, 0.0]), time_limit=9, **COMMON),
        episode_metrics(robot_slow, np.zeros((5, 0, 2)), 0.5, np.array([2.0, 0.0]), time_limit=9, **COMMON),
        episode_metrics(robot_ok, none, 0.5, np.array([9.0, 0.0]), time_limit=1.0, **COMMON),  # timeout
    ]
    agg = aggregate(eps, plan_times=[np.array([0.1]), np.array([0.3, 0.5]), np.array([])])
    assert agg["episodes"] == 3
    assert agg["success_count"] == 2 and agg["timeout_count"] == 1 and agg["collision_count"] == 0
    assert agg["success"].value == pytest.approx(2 / 3)
    assert agg["nav_time"].value == pytest.approx(1.5) and agg["nav_time"].n == 2
    assert agg["plan_time_median"] == pytest.approx(0.3)
    with pytest.raises(ValueError):
        aggregate(eps, method="magic")


def test_aggregate_clips_intervals_to_natural_ranges():
    # discomfort 0, 0, 1/2: a t-interval reaches below 0; it is clipped to [0, 1]
    robot = _line([0.0, 0.5, 1.0])
    far = np.tile([[9.0, 9.0]], (3, 1, 1))
    near = np.array([[[9.0, 9.0]], [[0.5, 0.7]], [[9.0, 9.0]]])  # gap 0.1 at state 1
    kw = dict(time_limit=9, **COMMON)
    eps = [episode_metrics(robot, far, 0.5, np.array([1.0, 0.0]), **kw),
           episode_metrics(robot, far, 0.5, np.array([1.0, 0.0]), **kw),
           episode_metrics(robot, near, 0.5, np.array([1.0, 0.0]), **kw)]
    assert eps[2].discomfort == pytest.approx(0.5)
    agg = aggregate(eps)
    assert agg["discomfort"].value == pytest.approx(1 / 6)
    assert agg["discomfort"].low == 0.0 and agg["discomfort"].high <= 1.0
