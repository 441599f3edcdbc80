"""Replay: the replaced person's own walk (``human`` row), DistNav-style
metrics (path length ratio, contact rates) and ``sigp simulate --data``.

Reference values are worked out by hand in the comments (no simulator code).
"""

import json
import math

import numpy as np
import pytest

from sigp_torch.sim import cli
from sigp_torch.sim.harness import HUMAN_ROW, run_benchmark, summarise
from sigp_torch.sim.metrics import (
    CONTACT_DISTS,
    aggregate,
    contact_key,
    episode_metrics,
    path_ratio,
)
from sigp_torch.sim.scenarios import load_scenario

# Scene (frames 10 ids = 0.4 s apart; the tests run the simulation at dt = 0.4
# so that states fall on frames):
#   ped 1 (replaced by the robot): x = 0.5 k, y = 0 at frame 10 k, k = 0..10
#   ped 2: stands at (2.0, 0.75) during frames 0..100
#   ped 3: stands at (3.0, 0.65) during frames 50..70 only
SCENE = {
    1: [(10 * k, 0.5 * k, 0.0) for k in range(11)],
    2: [(10 * k, 2.0, 0.75) for k in range(11)],
    3: [(10 * k, 3.0, 0.65) for k in range(5, 8)],
}
OVERRIDES = {"dt": 0.4, "min_duration": 4.0, "min_path_length": 4.0}


def _write(d, scene=SCENE, name="tiny.txt"):
    rows = sorted((f, p, x, y) for p, pts in scene.items() for f, x, y in pts)
    (d / name).write_text("".join(f"{f}.0 {p}.0 {x:.3f} {y:.3f}\n" for f, p, x, y in rows))


def test_human_row_matches_hand_computed_values(tmp_path):
    _write(tmp_path)
    s = load_scenario("replay", {**OVERRIDES, "data_dir": str(tmp_path)})
    res = run_benchmark(s, ["straight"], 1, seed=0)
    r = res["straight"][0]
    h = r.human
    assert r.info["ego_ped_id"] == 1 and h is not None
    # States k = 0..10 at 0.4 s (recorded duration 4 s); the goal (5, 0) is
    # within 0.3 m first at k = 10, so the walk takes 4.0 s over 5.0 m.
    assert h.success and not h.collision and h.end_step == 10
    assert h.nav_time == pytest.approx(4.0) and h.path_length == pytest.approx(5.0)
    # Gaps (centre distance - 0.6): ped 2 at k = 4 is 0.75 away -> 0.15; ped 3 at
    # k = 6 is 0.65 away -> 0.05 (k = 5, 7: sqrt(0.5^2 + 0.65^2) - 0.6 = 0.220).
    assert h.min_gap == pytest.approx(0.05) and h.min_centre_dist == pytest.approx(0.65)
    # Gap < 0.2 m at k = 4 and k = 6 only, out of states 1..10.
    assert h.discomfort == pytest.approx(0.2)
    assert h.path_ratio == pytest.approx(1.0)
    # The straight robot: 0.4 m per step, within 0.3 m of (5, 0) first at x = 4.8
    # (k = 12), no collision (closest: ped 3 from (2.8, 0) = 0.680 m).
    m = r.metrics
    assert m.success and m.nav_time == pytest.approx(4.8) and m.path_length == pytest.approx(4.8)
    assert m.path_ratio == pytest.approx(4.8 / 5.0)
    summ = summarise(res)
    assert list(summ) == ["straight", HUMAN_ROW]
    hs = summ[HUMAN_ROW]
    assert hs["episodes"] == 1 and hs["success"].value == 1.0
    assert hs["nav_time"].value == pytest.approx(4.0) and hs["min_gap"].value == pytest.approx(0.05)
    assert hs["discomfort"].value == pytest.approx(0.2) and hs["path_length"].value == pytest.approx(5.0)
    assert math.isnan(hs["plan_time_median"])
    assert summ["straight"]["path_ratio"].value == pytest.approx(0.96)


def test_human_walk_continues_past_a_collision(tmp_path):
    # ped 3 closer: (3.0, 0.5) is 0.5 m from the walk at k = 6 (< 0.6: a
    # collision), but the recorded person walked on: evaluated to the goal.
    scene = dict(SCENE)
    scene[3] = [(10 * k, 3.0, 0.5) for k in range(5, 8)]
    _write(tmp_path, scene)
    s = load_scenario("replay", {**OVERRIDES, "data_dir": str(tmp_path)})
    h = run_benchmark(s, ["straight"], 1, seed=0)["straight"][0].human
    assert h.collision and not h.success and h.end_step == 10
    assert h.path_length == pytest.approx(5.0) and h.min_centre_dist == pytest.approx(0.5)
    assert math.isnan(h.nav_time) and math.isnan(h.path_ratio)  # ratios are for successes only


def _two_track(robot_xy, person_xy, goal=(3.0, 0.0)):
    robot = np.asarray(robot_xy, float)
    people = np.repeat(np.asarray(person_xy, float).reshape(1, 1, 2), len(robot), axis=0)
    return episode_metrics(robot, people, 1.0, np.asarray(goal), robot_radius=0.1, human_radii=0.1,
                           pref_speed=1.0, goal_tolerance=0.05, time_limit=100.0)


def test_path_ratio_and_contact_rates_on_two_tracks():
    # The person's own path: (0,0) -> (3,0), 3 m. Episode A: a detour up and over,
    # 1 + 3 + 1 = 5 m, passing a person at (2, 1.25) at 0.25 m (radius sum 0.2:
    # no collision; contact below 0.3 m, not below 0.21 m). Episode B: the
    # straight line, passing a person at (2, 0.205) at 0.205 m (both contacts).
    reference = 3.0
    a = _two_track([(0, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 0)], (2.0, 1.25))
    b = _two_track([(0, 0), (1, 0), (2, 0), (3, 0)], (2.0, 0.205))
    assert a.success and b.success and not a.collision and not b.collision
    assert a.path_length == pytest.approx(5.0) and a.min_centre_dist == pytest.approx(0.25)
    assert b.min_centre_dist == pytest.approx(0.205)
    a.path_ratio, b.path_ratio = path_ratio(a, reference), path_ratio(b, reference)
    assert a.path_ratio == pytest.approx(5.0 / 3.0) and b.path_ratio == pytest.approx(1.0)
    agg = aggregate([a, b])
    assert agg["path_ratio"].value == pytest.approx((5.0 / 3.0 + 1.0) / 2)
    assert agg["path_ratio_over_1.25"].value == pytest.approx(0.5) and agg["path_ratio_over_1.25"].n == 2
    assert CONTACT_DISTS == (0.21, 0.3)
    assert agg[contact_key(0.21)].value == pytest.approx(0.5)
    assert agg[contact_key(0.3)].value == pytest.approx(1.0)
    # exactly 1.25 is not a detour; a failed episode has no ratio
    c = _two_track([(0, 0), (1, 0), (2, 0), (3, 0)], (9.0, 9.0))
    assert path_ratio(c, 3.0 / 1.25) == pytest.approx(1.25)
    c.path_ratio = path_ratio(c, 3.0 / 1.25)
    assert aggregate([c])["path_ratio_over_1.25"].value == 0.0
    c.success = False
    assert math.isnan(path_ratio(c, 3.0))
    assert math.isnan(path_ratio(a, 0.0)) and math.isnan(path_ratio(a, math.nan))


def test_missing_metrics_are_dashes_not_nan():
    m = _two_track([(0, 0), (1, 0), (2, 0), (3, 0)], (9.0, 9.0))
    summ = {"straight": aggregate([m])}
    assert summ["straight"]["path_ratio"].n == 0 and math.isnan(summ["straight"]["path_ratio"].value)
    table = cli.format_table(summ)
    assert "nan" not in table.lower()
    head, _, row = table.splitlines()
    cols = [c.strip() for c in head.strip("|").split("|")]
    vals = [c.strip() for c in row.strip("|").split("|")]
    cell = dict(zip(cols, vals))
    assert cell["path ratio"] == "-" and cell["ratio > 1.25"] == "-"
    assert cell["contact < 0.21 m"].startswith("0.00") and cell["unwinnable"] == "0"
    with pytest.raises(ValueError, match="contact_dists"):
        aggregate([m], contact_dists=(0.0,))


def test_simulate_with_data_dir(tmp_path, capsys):
    d = tmp_path / "recordings"
    d.mkdir()
    _write(d)
    args = ["simulate", "--scenario", "replay", "--data", str(d), "--planner", "straight", "--episodes", "2",
            "--no-progress", "--set", "dt=0.4", "--set", "min_duration=4.0"]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith("|")]
    assert rows[2].startswith("| straight |") and rows[3].startswith("| human |") and len(rows) == 4
    assert cli.main(args + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scenario"]["data_dir"] == str(d)
    assert data["human"]["summary"]["path_length"]["value"] == pytest.approx(5.0)
    assert [e["index"] for e in data["human"]["episodes"]] == [0, 1]
    ep = data["planners"]["straight"]["episodes"][0]
    assert ep["path_ratio"] == pytest.approx(0.96) and ep["unwinnable"] is False
    # the old spelling still works; bad directories are one-line errors naming --data
    assert cli.main([a if a != "--data" else "--data-dir" for a in args]) == 0
    capsys.readouterr()
    assert cli.main(["simulate", "--scenario", "replay", "--data", str(tmp_path / "nope"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--data" in err and "nope" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["simulate", "--scenario", "corridor", "--data", str(d), "--no-progress"]) == 2
    assert "--data" in capsys.readouterr().err


def test_empty_file_has_no_tracks_and_bad_rows_name_the_line(tmp_path):
    from sigp_torch.sim import replay

    (tmp_path / "empty.txt").write_text("\n  \n")
    assert replay.parse_recording(tmp_path / "empty.txt").tracks == ()
    (tmp_path / "dup.txt").write_text("0 1 0.0 0.0\n0 1 1.0 0.0\n")
    with pytest.raises(ValueError, match=r"dup\.txt, line 2"):
        replay.parse_recording(tmp_path / "dup.txt")
