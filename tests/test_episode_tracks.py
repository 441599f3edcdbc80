"""``sigp simulate --tracks DIR``: the simulated people's true tracks as ``frame
ped x y`` files, resampled at 0.4 s (linear between states, no extrapolation,
a new id after every absence), readable by the data loader and ``sigp evaluate``."""
import numpy as np
import pytest

from sigp_torch.cli import main
from sigp_torch.data import load_recording
from sigp_torch.sim.episode_tracks import episode_tracks, tracks_file_name, write_episode_tracks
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


def test_file_names_carry_the_run_as_a_safe_name():
    assert tracks_file_name("sigp", 3) == "sigp_3.txt"
    assert tracks_file_name("sigp", 3, "crowdnav_pp_seed7") == "crowdnav_pp_seed7_sigp_3.txt"
    assert tracks_file_name("orca", 0, "my scene/v2_seed1") == "my_scene_v2_seed1_orca_0.txt"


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


def test_a_second_run_into_the_same_folder_is_told_of_the_other_files(tmp_path, capsys):
    args = ["simulate", "--scenario", "circle_crossing", "--planner", "sigp", "--episodes", "1", "--max-steps", "20",
            "--tracks", str(tmp_path), "--no-progress"]
    assert main(args + ["--seed", "1"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(args + ["--seed", "2"]) == 0
    err = capsys.readouterr().err
    assert "also holds 1 other .txt file(s) (circle_crossing_seed1_sigp_0.txt)" in err
    assert sorted(p.name for p in tmp_path.glob("*.txt")) == ["circle_crossing_seed1_sigp_0.txt",
                                                              "circle_crossing_seed2_sigp_0.txt"]


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")
def test_a_crowd_model_trained_on_simulated_tracks_navigates(tmp_path, capsys):
    """configs/train/sim_crowdnav_pp.yaml's workflow in miniature: tracks from the
    simulator, a tiny fit on them alone (every 5th episode held out for
    validation), the checkpoint listing those files and driving ``sigp simulate``."""
    import torch

    pytest.importorskip("lightning")
    pytest.importorskip("jsonargparse")
    from training.cli import main as train_main

    from sigp_torch.resources import bundled

    tracks = tmp_path / "tracks"
    assert main(["simulate", "--scenario", "crowdnav_pp", "--planner", "sigp", "--episodes", "5", "--seed", "3",
                 "--max-steps", "60", "--set", "num_humans=6", "--tracks", str(tracks / "cnpp3000"),
                 "--no-progress"]) == 0
    capsys.readouterr()
    export = tmp_path / "sim.pt"
    cfg = bundled("configs", "train")
    train_main(args=["fit", "--config", str(cfg / "tiny.yaml"), "--config", str(cfg / "sim_crowdnav_pp.yaml"),
                     f"--data.data_dirs_root={tracks}", "--data.max_train_windows=24", "--data.max_val_windows=8",
                     f"--trainer.default_root_dir={tmp_path}", f"--trainer.logger.init_args.save_dir={tmp_path}",
                     f"--model.export_path={export}", "--trainer.enable_progress_bar=false"])
    meta = torch.load(export, map_location="cpu", weights_only=True)["meta"]
    names = [f.rsplit("/", 1)[-1] for f in meta["train_files"]], [f.rsplit("/", 1)[-1] for f in meta["val_files"]]
    assert names == ([f"crowdnav_pp_seed3_sigp_{i}.txt" for i in range(4)], ["crowdnav_pp_seed3_sigp_4.txt"])
    assert meta["split"] in (None, "None") and meta["data_dirs"] == ["cnpp3000"]
    # tracks of another run are held out (no warning), the training run's are not
    other = tmp_path / "other"
    assert main(["simulate", "--scenario", "crowdnav_pp", "--planner", "sigp", "--episodes", "1", "--seed", "9",
                 "--max-steps", "40", "--set", "num_humans=6", "--checkpoint", str(export), "--tracks", str(other),
                 "--no-progress"]) == 0
    capsys.readouterr()
    for data, warned in ((other, False), (tracks / "cnpp3000", True)):
        assert main(["evaluate", "--checkpoint", str(export), "--data", str(data), "--no-progress",
                     "--no-baselines"]) == 0
        assert ("not held out" in capsys.readouterr().err) == warned
