"""Unwinnable episodes: the reachability check, the harness flag, the summary
split, and the safe-start spawning of ``corridor`` and ``replay``."""

import math
from pathlib import Path

import numpy as np
import pytest

from sigp_torch.sim.harness import episode_seed, run_benchmark, summarise
from sigp_torch.sim.scenarios import EpisodeLayout, load_scenario
from sigp_torch.sim.unwinnable import check_layout, episode_layout, trapped_state, unwinnable_share

R = 0.6  # robot 0.3 + person 0.3
STEP = 0.25  # 1 m/s at dt = 0.25 s


def _ring(n, radii, skip=()):
    """(K + 1, m, 2): people on a circle about the origin, radius radii[k] at state k."""
    ang = [2 * math.pi * j / n for j in range(n) if j not in skip]
    return np.array([[(r * math.cos(a), r * math.sin(a)) for a in ang] for r in radii])


def test_person_on_top_or_far_away():
    start = np.zeros(2)
    on_top = np.array([[[0.1, 0.0]], [[0.1, 0.0]]])
    assert trapped_state(start, on_top, None, R, STEP) == (0, (0,))
    far = np.array([[[5.0, 0.0]], [[4.0, 0.0]]])
    assert trapped_state(start, far, None, R, STEP) is None
    absent = np.array([[[0.1, 0.0]], [[5.0, 0.0]]])  # not there at t = 0
    assert trapped_state(start, absent, np.array([[False], [True]]), R, STEP) is None


def test_one_person_reachable_disc_rule():
    # One person, one step: unavoidable iff every point within 0.25 m of the start
    # is within 0.6 m of them, i.e. iff their distance to the start + 0.25 < 0.6.
    # A winnable layout is never flagged (0.36: 0.61 m); the flag may miss cases
    # within about 1.4 cm of the boundary (grid relaxation), so none is tested.
    start = np.zeros(2)
    for d, expected in [(0.0, 1), (0.3, 1), (0.32, 1), (0.36, None), (0.40, None), (0.5, None)]:
        hp = np.array([[[2.0, 0.0]], [[d, 0.0]]])
        hit = trapped_state(start, hp, None, R, STEP)
        assert (hit[0] if hit else None) == expected, d


def test_closing_ring_traps_but_a_gap_lets_out():
    # Eight people close in from 0.9 m by 0.2 m per step. No single person can
    # cover the robot's reachable disc (d_k + 0.25 k >= 0.9 > 0.6), but together
    # they cover it at state 2: check that on a fine polar sample of the disc.
    radii = [0.9, 0.7, 0.5, 0.3, 0.1]
    full = _ring(8, radii)
    rr, aa = np.meshgrid(np.linspace(0, 0.5, 101), np.linspace(0, 2 * math.pi, 721))
    pts = np.stack([rr * np.cos(aa), rr * np.sin(aa)], -1).reshape(-1, 2)
    nearest = np.linalg.norm(pts[:, None] - full[2][None], axis=-1).min(axis=1)
    assert nearest.max() < R  # every reachable point collides at state 2
    assert all(np.linalg.norm(full[k], axis=1).min() + STEP * k >= R for k in range(3))
    hit = trapped_state(np.zeros(2), full, None, R, STEP)
    assert hit is not None and hit[0] == 2 and len(hit[1]) == 8
    # Three neighbours missing: walking at 45 degrees at full speed stays >= 0.6 m away.
    gap = _ring(8, radii, skip=(0, 1, 2))
    walk = np.array([[0.25 * k * math.cos(math.pi / 4), 0.25 * k * math.sin(math.pi / 4)] for k in range(5)])
    assert np.linalg.norm(gap - walk[:, None], axis=-1).min() >= R
    assert trapped_state(np.zeros(2), gap, None, R, STEP) is None


def test_bad_arguments_name_themselves():
    hp = np.zeros((2, 1, 2))
    for kwargs, name in [({"max_step": -1.0}, "max_step"), ({"resolution": 0.0}, "resolution"),
                         ({"radius_sum": 0.0}, "radius_sum")]:
        args = {"robot_start": np.ones(2) * 5, "humans_pos": hp, "present": None, "radius_sum": R,
                "max_step": STEP, **kwargs}
        with pytest.raises(ValueError, match=name):
            trapped_state(**args)
    with pytest.raises(ValueError, match="humans_pos"):
        trapped_state(np.zeros(2), np.zeros((2, 2)), None, R, STEP)
    with pytest.raises(ValueError, match="horizon"):
        check_layout(load_scenario("corridor"), _orca_layout([[5.0, 5.0]]), horizon=-1)


def _orca_layout(starts, goals=None):
    starts = np.asarray(starts, float)
    goals = starts.copy() if goals is None else np.asarray(goals, float)
    n = len(starts)
    return EpisodeLayout(np.zeros(2), np.array([6.0, 0.0]), starts, goals, np.full(n, 0.3),
                         np.full(n, 1.5), 30.0)


def test_check_layout_orca_and_replay():
    cor = load_scenario("corridor")
    on_top = check_layout(cor, _orca_layout([[0.2, 0.0], [5.0, 1.0]]))
    assert on_top.unwinnable and on_top.time == 0.0 and on_top.people == (0,) and "t=0" in on_top.reason
    far = check_layout(cor, _orca_layout([[5.0, 1.0]]))
    assert not far.unwinnable and not far.threatened and far.reason is None
    # Walking at 1.5 m/s straight through the start from 1.2 m: a robot that stays
    # put is hit (threatened), but stepping aside works (not unwinnable).
    head_on = check_layout(cor, _orca_layout([[1.2, 0.0]], [[-9.0, 0.0]]))
    assert head_on.threatened and not head_on.unwinnable
    # In the visible setting the humans react to the robot: only t = 0 counts.
    assert not check_layout(cor, _orca_layout([[0.7, 0.0]], [[-9.0, 0.0]]), visible=True).threatened
    # Replay: someone appears on the start at t = 0.4 s (every state-2 position,
    # within 0.5 m of the start, is within 0.6 m of them).
    rep = load_scenario("replay")
    lay = _orca_layout([[0.0, 0.0]])
    lay.tracks = [(np.array([0.4, 2.0]), np.array([[0.0, 0.0], [0.0, 0.0]]))]
    chk = check_layout(rep, lay)
    assert chk.unwinnable and chk.time == pytest.approx(0.5)
    lay.tracks = [(np.array([0.4, 2.0]), np.array([[3.0, 0.0], [3.0, 0.0]]))]
    assert not check_layout(rep, lay).threatened


def _trap_scene(d: Path) -> None:
    # ped 1 walks +x for 8 s; ped 2 appears at frame 10 (0.4 s) on ped 1's start
    # and stays there: not caught by start_clearance (absent at frame 0).
    rows = [f"{10 * k} 1 {0.75 * k:.2f} 0.00" for k in range(21)]
    rows += [f"{10 * k} 2 0.00 0.00" for k in range(1, 21)]
    (d / "trap.txt").write_text("\n".join(rows) + "\n")


def test_harness_flags_and_summary_splits(tmp_path):
    _trap_scene(tmp_path)
    s = load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 6.0, "safe_start": False})
    res = run_benchmark(s, ["straight"], 2, seed=0)
    r = res["straight"][0]
    assert r.unwinnable and r.metrics.unwinnable and "t=0.50" in r.unwinnable_reason
    assert r.status == "collision" and r.summary()["unwinnable"] is True
    assert r.unwinnable == check_layout(s, episode_layout(s, episode_seed(0, 0))).unwinnable
    summ = summarise(res)["straight"]
    assert summ["unwinnable_count"] == 2 and summ["winnable_episodes"] == 0
    assert summ["collision"].value == 1.0 and summ["collision_winnable"].n == 0
    assert math.isnan(summ["success_winnable"].value)
    # With the safe start the only eligible person is refused: a clear error.
    with pytest.raises(ValueError, match="within the first second"):
        load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 6.0}).sample(np.random.default_rng(0))


def test_corridor_spawns_are_safe():
    s = load_scenario("corridor")
    old = load_scenario("corridor", {"safe_start": False})
    redrawn = 0
    for i in range(200):
        seed = episode_seed(0, i)
        lay = episode_layout(s, seed)
        chk = check_layout(s, lay)
        assert not chk.unwinnable and not chk.threatened, i
        redrawn += "spawn_redraws" in lay.info
        if i < 60 and "spawn_redraws" not in lay.info:  # untouched layouts are the old ones
            np.testing.assert_array_equal(lay.human_starts, episode_layout(old, seed).human_starts)
    assert redrawn > 0  # the old sampler does put people in the robot's way
    before = unwinnable_share(old, 40, 0)
    assert before["threatened"] > 0


def test_replay_spawns_are_safe():
    s = load_scenario("replay")
    if not Path(s.resolved_data_dir).is_dir():
        pytest.skip("ETH/UCY data not available")
    for i in range(100):
        lay = episode_layout(s, episode_seed(0, i))
        chk = check_layout(s, lay)
        assert not chk.unwinnable and not chk.threatened, (i, lay.info)
    # seed 0, episode 56 of the old sampler is unwinnable (someone walks onto the start)
    old = load_scenario("replay", {"safe_start": False})
    assert check_layout(old, episode_layout(old, episode_seed(0, 56))).unwinnable
