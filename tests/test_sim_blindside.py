"""Blindsided replay collisions: a person whose recorded track begins within
reach of the robot (``unwinnable.check_blindside``), the harness flag, the
summary's ``blindsided_count`` / ``collision_foreseeable`` and the table."""

import math
from pathlib import Path

import numpy as np
import pytest

from sigp_torch.sim.harness import run_benchmark, summarise
from sigp_torch.sim.metrics import EpisodeMetrics, aggregate
from sigp_torch.sim.report import format_table
from sigp_torch.sim.scenarios import EpisodeLayout, load_scenario
from sigp_torch.sim.unwinnable import check_blindside

DT = 0.25  # the replay scenario's step; robot radius 0.3, 1 m/s


def _straight(k_end: int) -> np.ndarray:
    """Robot states 0 .. k_end along +x at 1 m/s."""
    return np.stack([np.arange(k_end + 1) * DT, np.zeros(k_end + 1)], axis=1)


def _layout(tracks) -> EpisodeLayout:
    n = len(tracks)
    lay = EpisodeLayout(np.zeros(2), np.array([8.0, 0.0]), np.zeros((n, 2)), np.zeros((n, 2)),
                        np.full(n, 0.3), np.full(n, 1.0), 30.0)
    lay.tracks = [(np.asarray(t, float), np.asarray(xy, float)) for t, xy in tracks]
    lay.info = {"ped_ids": [10 + i for i in range(n)]}
    return lay


def _standing(t0: float, x: float, y: float = 0.0):
    return ([t0, 20.0], [[x, y], [x, y]])


def test_appearing_on_the_robot_is_blindsided():
    rep = load_scenario("replay")
    # The robot is at (2, 0) at state 8 (t = 2 s), where someone's track begins.
    lay = _layout([_standing(2.0, 2.0)])
    chk = check_blindside(rep, lay, _straight(8), 8, True)
    assert chk.unwinnable and chk.people == (0,) and chk.time == pytest.approx(2.0)
    assert "ped 10 appeared at t=2.00 s" in chk.reason
    # Not a collision, or not a replay (no tracks): never flagged.
    assert not check_blindside(rep, lay, _straight(8), 8, False).unwinnable
    orca = _layout([_standing(2.0, 2.0)])
    orca.tracks = None
    assert not check_blindside(rep, orca, _straight(8), 8, True).unwinnable


def test_avoidable_or_seen_collisions_are_not_blindsided():
    rep = load_scenario("replay")
    # Appears 0.7 m ahead (0.1 m gap) and stands: stopping keeps the gap, so a
    # robot that drove on into them (contact at state 9) was not blindsided.
    lay = _layout([_standing(2.0, 2.7)])
    assert not check_blindside(rep, lay, _straight(9), 9, True).unwinnable
    # Appears on the robot's future path at t = 0.5 s (not within reach then)
    # and stands: the contact at state 8 comes 1.5 s after it appeared.
    lay = _layout([_standing(0.5, 2.0)])
    assert not check_blindside(rep, lay, _straight(8), 8, True).unwinnable
    # Someone present from the start stands where the newcomer appears: without
    # the newcomer the robot is trapped anyway, so the collision is not excused.
    lay = _layout([_standing(2.0, 2.0), _standing(0.0, 2.05)])
    assert not check_blindside(rep, lay, _straight(8), 8, True).unwinnable


def test_appearing_close_and_walking_at_the_robot_is_blindsided():
    # Appears 0.65 m ahead (0.05 m gap) at t = 2 s walking at the robot at
    # 1.5 m/s: 0.25 s later it is 0.275 m from the robot's position, and no
    # point within the robot's 0.25 m step is farther than 0.275 + 0.25 =
    # 0.525 < 0.6 m from it (the best is straight back).
    rep = load_scenario("replay")
    fast = _layout([([2.0, 6.0], [[2.65, 0.0], [2.65 - 6.0, 0.0]])])
    chk = check_blindside(rep, fast, _straight(9), 9, True)
    assert chk.unwinnable and chk.time == pytest.approx(2.25)
    # At 0.5 m/s: 0.525 m away after one state, backing off gets out (0.775 m
    # at the best point, and the robot outruns it), so not flagged.
    slow = _layout([([2.0, 6.0], [[2.65, 0.0], [2.65 - 2.0, 0.0]])])
    assert not check_blindside(rep, slow, _straight(9), 9, True).unwinnable


def test_bad_robot_positions_name_the_argument():
    rep = load_scenario("replay")
    with pytest.raises(ValueError, match="robot_pos"):
        check_blindside(rep, _layout([_standing(2.0, 2.0)]), _straight(5), 8, True)


def _metrics(collision: bool, unwinnable: bool = False, blindsided: bool = False) -> EpisodeMetrics:
    nan = math.nan
    return EpisodeMetrics(success=not collision, collision=collision, timeout=False, error=False,
                          nav_time=10.0 if not collision else nan, discomfort=0.0, min_gap=0.1,
                          path_length=9.0, freezing=0.0, mean_speed=0.9, plan_time_median=nan,
                          plan_time_p95=nan, steps=40, end_step=40, unwinnable=unwinnable,
                          blindsided=blindsided)


def test_summary_counts_foreseeable_collisions():
    eps = [_metrics(False)] * 5 + [_metrics(True)] * 2 + [_metrics(True, blindsided=True)] * 2 + [
        _metrics(True, unwinnable=True)]
    s = aggregate(eps)
    assert s["blindsided_count"] == 2 and s["unwinnable_count"] == 1
    assert s["collision_count"] == 5 and s["collision"].value == pytest.approx(0.5)
    assert s["collision_foreseeable"].value == pytest.approx(0.2) and s["collision_foreseeable"].n == 10


def _appear_scene(d: Path) -> None:
    # ped 1 (the one the robot replaces) walks +x at 0.75 m/s for 8 s; ped 2's
    # track begins at frame 50 (t = 2 s) at (2, 0), where a robot driving
    # straight at 1 m/s is then, and it stands there.
    rows = [f"{10 * k} 1 {0.75 * k:.2f} 0.00" for k in range(21)]
    rows += [f"{10 * k} 2 2.00 0.00" for k in range(5, 21)]
    (d / "appear.txt").write_text("\n".join(rows) + "\n")


def test_harness_flags_and_table(tmp_path):
    _appear_scene(tmp_path)
    s = load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 6.0})
    res = run_benchmark(s, ["straight"], 1, seed=0)
    r = res["straight"][0]
    assert r.status == "collision" and not r.unwinnable
    assert r.metrics.blindsided and "ped 2 appeared at t=2.00 s" in r.blindsided_reason
    assert r.summary()["blindsided"] is True and r.summary()["blindsided_reason"] == r.blindsided_reason
    summ = summarise(res)
    assert summ["straight"]["blindsided_count"] == 1
    assert summ["straight"]["collision"].value == 1.0 and summ["straight"]["collision_foreseeable"].value == 0.0
    head, _, row = format_table({"straight": summ["straight"]}).splitlines()[:3]
    cols = [c.strip() for c in head.strip("|").split("|")]
    vals = [c.strip() for c in row.strip("|").split("|")]
    assert vals[cols.index("blindsided")] == "1"
    assert vals[cols.index("collision (foreseeable)")].startswith("0.00")
