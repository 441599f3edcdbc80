"""Scenario dataclasses, YAML loading, episode sampling and replay files."""

import math
from pathlib import Path

import numpy as np
import pytest

from sigp_torch.sim import replay
from sigp_torch.sim.scenarios import (
    BUILTIN_SCENARIOS,
    CircleCrossing,
    Corridor,
    Replay,
    SquareCrossing,
    load_scenario,
    scenario_dir,
    scenario_from_dict,
    scenario_names,
)

REPO = Path(__file__).resolve().parents[1]


def test_every_yaml_file_loads_and_matches_the_builtin():
    d = scenario_dir()
    assert d is not None and d == REPO / "configs" / "scenarios"
    files = sorted(p.stem for p in d.glob("*.yaml"))
    assert {"circle_crossing", "circle_crossing_dense", "square_crossing", "corridor", "replay"} <= set(files)
    for name in files:
        s = load_scenario(name)
        assert s.name == name
        if name in BUILTIN_SCENARIOS:
            assert s == scenario_from_dict(BUILTIN_SCENARIOS[name], name=name), name


def test_documented_values():
    cc = load_scenario("circle_crossing")
    assert isinstance(cc, CircleCrossing)
    assert (cc.num_humans, cc.circle_radius, cc.dt, cc.time_limit) == (5, 4.0, 0.25, 25.0)
    assert (cc.robot.radius, cc.robot.max_speed, cc.human_radius, cc.human_pref_speed) == (0.3, 1.0, 0.3, 1.0)
    dense = load_scenario("circle_crossing_dense")
    assert dense.num_humans == 20 and dense.time_limit == 50.0
    assert dense.circle_radius == pytest.approx(6 * math.sqrt(2))
    cor = load_scenario("corridor")
    assert isinstance(cor, Corridor) and cor.human_pref_speed == 1.5
    assert isinstance(load_scenario("square_crossing"), SquareCrossing)
    assert isinstance(load_scenario("replay"), Replay)


def test_unknown_keys_and_bad_values_name_the_key(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("kind: circle_crossing\nnum_humans: 3\nbogus_key: 1\n")
    with pytest.raises(ValueError, match="bogus_key"):
        load_scenario(p)
    p.write_text("kind: circle_crossing\nrobot:\n  radius: 0.3\n  wheels: 4\n")
    with pytest.raises(ValueError, match="robot.wheels"):
        load_scenario(p)
    p.write_text("kind: circle_crossing\nnum_humans: many\n")
    with pytest.raises(ValueError, match="num_humans"):
        load_scenario(p)
    p.write_text("kind: hexagon\n")
    with pytest.raises(ValueError, match="hexagon"):
        load_scenario(p)
    with pytest.raises(ValueError, match="circle_crossing_dense"):  # lists the valid names
        load_scenario("no_such_scenario")
    with pytest.raises(ValueError, match="nope"):
        load_scenario("circle_crossing", {"robot.nope": 1})


def test_overrides_apply():
    s = load_scenario("circle_crossing", {"num_humans": 2, "robot.max_speed": 1.5, "observation.noise_std": 0.1})
    assert s.num_humans == 2 and s.robot.max_speed == 1.5 and s.observation.noise_std == 0.1
    assert "circle_crossing" in scenario_names()


@pytest.mark.parametrize("name", ["circle_crossing", "circle_crossing_dense"])
def test_circle_crossing_sampling_respects_clearances(name):
    s = load_scenario(name)
    R = s.circle_radius
    for seed in range(40):
        lay = s.sample(np.random.default_rng(seed))
        assert np.allclose(lay.robot_start, [0, -R]) and np.allclose(lay.robot_goal, [0, R])
        st, gl = lay.human_starts, lay.human_goals
        assert st.shape == (s.num_humans, 2)
        np.testing.assert_allclose(gl, -st)  # goal at the antipode
        # on the circle up to the jitter (|noise| <= 0.5 per coordinate)
        r = np.linalg.norm(st, axis=1)
        assert np.all(np.abs(r - R) <= math.sqrt(2) * 0.5 + 1e-9)
        for p in np.vstack([st, gl]):
            assert np.hypot(*(p - lay.robot_start)) >= 1.0
            assert np.hypot(*(p - lay.robot_goal)) >= 1.0
        d = np.linalg.norm(st[:, None] - st[None], axis=-1) + np.eye(len(st)) * 99
        assert d.min() >= 2 * 0.3 + 0.2


def test_square_and_corridor_sampling():
    sq = load_scenario("square_crossing")
    for seed in range(20):
        lay = sq.sample(np.random.default_rng(seed))
        assert np.all(np.sign(lay.human_starts[:, 0]) == -np.sign(lay.human_goals[:, 0]))
        assert np.all(np.abs(lay.human_starts) <= 5.0)
    cor = load_scenario("corridor")
    for seed in range(20):
        lay = cor.sample(np.random.default_rng(seed))
        st, gl = lay.human_starts, lay.human_goals
        east = gl[:, 0] > 0
        assert east.sum() == 7
        assert np.all(st[east, 1] <= 0) and np.all(st[~east, 1] >= 0)  # lanes
        np.testing.assert_allclose(st[:, 1], gl[:, 1])  # walk straight along x
        assert np.all(lay.human_pref_speeds == 1.5)
        d = np.linalg.norm(st[:, None] - st[None], axis=-1) + np.eye(len(st)) * 99
        assert d.min() >= 0.65 - 1e-9
        assert np.linalg.norm(st - lay.robot_start, axis=1).min() >= 1.0


def test_sampling_is_deterministic():
    s = load_scenario("circle_crossing")
    a = s.sample(np.random.default_rng(7))
    b = s.sample(np.random.default_rng(7))
    np.testing.assert_array_equal(a.human_starts, b.human_starts)


def test_impossible_placement_raises():
    s = load_scenario("circle_crossing", {"num_humans": 200, "max_attempts": 50})
    with pytest.raises(RuntimeError, match="could not place"):
        s.sample(np.random.default_rng(0))


# ----------------------------------------------------------------------------
# Replay files
# ----------------------------------------------------------------------------


def _write_scene(d: Path) -> None:
    # ped 1: walks +x at 1 m / 0.4 s frame from (0, 0) for 21 frames (8 s, 20 m).
    # ped 2: stands at (5, 3) during frames 0..100; ped 3: appears at frame 50.
    rows = []
    for k in range(21):
        f = 10 * k
        rows.append(f"{f:.1f}\t1.0\t{k * 1.0:.2f}\t0.00")
        if f <= 100:
            rows.append(f"{f:.1f}\t2.0\t5.00\t3.00")
        if f >= 50:
            rows.append(f"{f:.1f}\t3.0\t{30 - (k - 5) * 0.5:.2f}\t-2.00")
    (d / "scene_a.txt").write_text("\n".join(rows) + "\n")


def test_parse_recording(tmp_path):
    _write_scene(tmp_path)
    rec = replay.parse_recording(tmp_path / "scene_a.txt")
    ids = [t.ped_id for t in rec.tracks]
    assert ids == [1, 2, 3]
    t1 = rec.tracks[0]
    assert t1.frames[0] == 0 and t1.frames[-1] == 200 and t1.path_length() == pytest.approx(20.0)


# The sim reads files with the project's loader (sigp_torch.data.load_recording),
# so the messages are that loader's ("FILE, line N: ...").
@pytest.mark.parametrize(
    "bad, what",
    [("10\t1.0\t0.5", "expected 4 columns"), ("10\t1.0\tabc\t0.5", "not a number"),
     ("10\t1.0\tnan\t0.5", "not finite"), ("10.5\t1.0\t0.5\t0.5", "not an integer")],
)
def test_malformed_row_names_file_and_line(tmp_path, bad, what):
    p = tmp_path / "broken.txt"
    p.write_text("0\t1.0\t0.0\t0.0\n\n" + bad + "\n20\t1.0\t1.0\t0.0\n")
    with pytest.raises(ValueError, match=rf"broken\.txt, line 3: .*{what}"):
        replay.parse_recording(p)


def test_track_positions_interpolates_and_masks():
    tracks = [(np.array([0.0, 0.4, 0.8]), np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 2.0]])),
              (np.array([0.5, 0.9]), np.array([[5.0, 5.0], [6.0, 5.0]]))]
    pos, present = replay.track_positions(tracks, np.array([0.0, 0.25, 0.5, 0.75, 1.0]))
    # ped 0 at 0.25: 0.625 of the way from (0,0) to (1,0); at 0.5: 0.25 from (1,0) to (2,2)
    np.testing.assert_allclose(pos[1, 0], [0.625, 0.0])
    np.testing.assert_allclose(pos[2, 0], [1.25, 0.5])
    np.testing.assert_allclose(pos[3, 0], [1.875, 1.75])
    assert present[:, 0].tolist() == [True, True, True, True, False]
    assert present[:, 1].tolist() == [False, False, True, True, False]
    np.testing.assert_allclose(pos[3, 1], [5.625, 5.0])
    assert np.all(pos[~present] == 0.0)


def test_replay_episode_layout(tmp_path):
    _write_scene(tmp_path)
    s = load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 6.0, "min_path_length": 10.0})
    lay = s.sample(np.random.default_rng(0))
    assert lay.info["ego_ped_id"] == 1 and lay.info["file"] == "scene_a"
    np.testing.assert_allclose(lay.robot_start, [0.0, 0.0])
    np.testing.assert_allclose(lay.robot_goal, [20.0, 0.0])
    assert lay.time_limit == pytest.approx(16.0)  # 2 x 8 s
    assert lay.num_humans == 2 and lay.tracks is not None
    t2, xy2 = lay.tracks[1]
    assert t2[0] == pytest.approx(2.0)  # frame 50 = 5 steps of 0.4 s
    with pytest.raises(ValueError, match="no pedestrian"):
        load_scenario("replay", {"data_dir": str(tmp_path), "min_duration": 99.0}).sample(np.random.default_rng(0))
    with pytest.raises(FileNotFoundError):
        load_scenario("replay", {"data_dir": str(tmp_path / "missing")}).sample(np.random.default_rng(0))


def test_replay_default_data_loads():
    s = load_scenario("replay")
    if not Path(s.resolved_data_dir).is_dir():
        pytest.skip("ETH/UCY data not available")
    lay = s.sample(np.random.default_rng(3))
    assert lay.tracks and lay.time_limit >= s.min_time_limit
    assert lay.info["ego_duration"] >= s.min_duration
