"""``sigp simulate --tracks DIR``: the simulated people's true tracks as ``frame
ped x y`` files, resampled at 0.4 s (linear between states, no extrapolation,
a new id after every absence), readable by the data loader and ``sigp evaluate``."""
import numpy as np
import pytest

from sigp_torch.cli import main
from sigp_torch.data import load_recording
from sigp_torch.sim.episode_tracks import episode_tracks, write_episode_tracks
from sigp_torch.sim.harness import run_benchmark
from sigp_torch.sim.scenarios import load_scenario


def _linear(t, x0, vx, y0, vy):
    return np.stack((x0 + vx * t, y0 + vy * t), -1)


def test_resampling_is_exact_on_straight_walks_and_a_return_gets_a_new_id():
    dt = 0.25
    t = np.arange(17) * dt  # 4 s
    pos = np.zeros((17, 2, 2))
    pos[:, 0] = _linear(t, 1.0, 0.5, -2.0, 0.3)
    pos[:, 1] = _linear(t, 0.0, -1.0, 4.0, 0.2)
    pos[9:, 1] = _linear(t[9:], 7.0, 0.1, 1.0, -0.4)  # comes back elsewhere, walking another way
    present = np.ones((17, 2), dtype=bool)
    present[5:9, 1] = False  # away from 1.25 s to 2.0 s
    rows = episode_tracks(pos, present, dt)
    assert np.all(np.diff(rows[:, 0]) >= 0) and np.all(rows[:, 0] % 10 == 0)
    by_id = {int(p): rows[rows[:, 1] == p] for p in np.unique(rows[:, 1])}
    assert sorted(by_id) == [1, 2, 3]
    k1 = np.arange(11)  # person 0: 0 .. 4.0 s
    np.testing.assert_array_equal(by_id[1][:, 0], 10 * k1)
    np.testing.assert_allclose(by_id[1][:, 2:], _linear(0.4 * k1, 1.0, 0.5, -2.0, 0.3), atol=1e-12)
    k2 = np.arange(3)  # person 1, first presence 0 .. 1.0 s: 0, 0.4, 0.8 s
    np.testing.assert_allclose(by_id[2][:, 2:], _linear(0.4 * k2, 0.0, -1.0, 4.0, 0.2), atol=1e-12)
    k3 = np.arange(6, 11)  # second presence 2.25 .. 4.0 s: 2.4 .. 4.0 s (nothing extrapolated)
    np.testing.assert_array_equal(by_id[3][:, 0], 10 * k3)
    np.testing.assert_allclose(by_id[3][:, 2:], _linear(0.4 * k3, 7.0, 0.1, 1.0, -0.4), atol=1e-12)


def test_a_presence_shorter_than_the_period_between_grid_times_is_dropped():
    pos = np.zeros((5, 1, 2))
    present = np.array([[False], [True], [False], [False], [False]])  # only at 0.25 s
    assert episode_tracks(pos, present, 0.25).shape == (0, 4)
    with pytest.raises(ValueError, match="dt and period"):
        episode_tracks(pos, present, 0.0)


@pytest.fixture(scope="module")
def episodes():
    scn = load_scenario("circle_crossing", {"num_humans": 3})
    return run_benchmark(scn, ["sigp"], 2, seed=7)


def test_written_files_load_and_match_the_simulated_states(episodes, tmp_path):
    paths = write_episode_tracks(episodes, tmp_path)
    assert [p.name for p in paths] == ["sigp_0.txt", "sigp_1.txt"]
    for r, path in zip(episodes["sigp"], paths):
        rec = load_recording(path)
        first = rec.frames == 0  # frame 0 is the first state exactly
        np.testing.assert_allclose(rec.positions[first], r.humans_pos[0][r.humans_present[0]], atol=5e-4)
        assert rec.frames.max() * 0.04 <= r.steps * r.dt + 1e-9


def test_cli_tracks_feed_sigp_evaluate(tmp_path, capsys):
    out = tmp_path / "tracks"
    assert main(["simulate", "--scenario", "circle_crossing", "--planner", "sigp", "--episodes", "2",
                 "--seed", "3", "--tracks", str(out), "--no-progress"]) == 0
    assert "people's tracks: 2 'frame ped x y' file(s)" in capsys.readouterr().out
    assert main(["evaluate", "--checkpoint", "none", "--data", str(out), "--no-progress", "--no-baselines",
                 "--by-step"]) == 0
    text = capsys.readouterr().out
    assert "sIGP heuristic (navigation defaults)" in text and "By horizon" in text


def test_cli_tracks_into_a_file_is_a_one_line_error(tmp_path, capsys):
    f = tmp_path / "f.txt"
    f.write_text("x")
    assert main(["simulate", "--scenario", "circle_crossing", "--planner", "sigp", "--episodes", "1",
                 "--tracks", str(f), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--tracks" in err[0]
