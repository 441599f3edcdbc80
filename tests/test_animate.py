"""``sigp simulate --animate`` and the trajectory picture's legend, units and time marks."""

import numpy as np
import pytest

from sigp_torch.sim import cli

iio = pytest.importorskip("imageio.v3")

STEPS, SEED = 10, 2


@pytest.fixture(scope="module")
def episode():
    from sigp_torch.sim.harness import run_benchmark
    from sigp_torch.sim.scenarios import load_scenario

    return run_benchmark(load_scenario("circle_crossing", {}), ["sigp"], 1, SEED, max_steps=STEPS)["sigp"][0]


def test_animate_writes_one_frame_per_state(tmp_path, capsys, episode):
    from sigp_torch.sim.animate import ffmpeg_available

    rc = cli.main(["simulate", "--planner", "sigp", "--episodes", "1", "--max-steps", str(STEPS),
                   "--seed", str(SEED), "--plot", str(tmp_path), "--animate", "--no-progress"])
    assert rc == 0
    assert "animations:" in capsys.readouterr().out
    assert episode.steps == STEPS
    frames = iio.imread(tmp_path / "sigp_0.gif", index=None)
    assert frames.shape[0] == episode.steps + 1  # states: t = 0, dt, ..., steps * dt
    assert frames.shape[1:3] == (512, 512)
    assert not np.array_equal(frames[0], frames[-1])
    if ffmpeg_available():
        import imageio.v2 as iio2

        with iio2.get_reader(tmp_path / "sigp_0.mp4") as reader:
            assert reader.count_frames() == episode.steps + 1
    else:
        assert not (tmp_path / "sigp_0.mp4").exists()


def test_animate_into_its_own_folder_only_for_the_plotted_episodes(tmp_path):
    rc = cli.main(["simulate", "--planner", "straight", "--episodes", "2", "--max-steps", "6",
                   "--animate", str(tmp_path / "anim"), "--plot-episodes", "1", "--no-progress"])
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "anim").glob("*.gif")) == ["straight_0.gif"]
    assert iio.imread(tmp_path / "anim" / "straight_0.gif", index=None).shape[0] == 7


def test_animate_without_a_folder_needs_plot(capsys):
    assert cli.main(["simulate", "--planner", "straight", "--episodes", "1", "--animate", "--no-progress"]) == 2
    assert "--animate" in capsys.readouterr().err


def test_frames_show_time_and_plan(episode):
    from sigp_torch.sim.animate import render_frames

    frames = render_frames(episode, size_px=256)
    assert frames.shape == (episode.steps + 1, 256, 256, 3) and frames.dtype == np.uint8
    # the plan (orange) is drawn on every frame but the last (no plan at the final state)
    orange = (frames[..., 0] > 200) & (frames[..., 1] > 90) & (frames[..., 1] < 170) & (frames[..., 2] < 80)
    counts = orange.reshape(len(frames), -1).sum(axis=1)
    legend_only = counts[-1]
    assert np.all(counts[:-1] > legend_only)


def test_trajectory_axes_have_units_time_marks_and_a_legend(episode):
    from sigp_torch.sim.plots import _draw_episode, _plt, legend_handles, time_marks

    plt = _plt()
    fig, ax = plt.subplots()
    try:
        _draw_episode(ax, episode)
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        labels = [t.get_text() for t in ax.texts]
        want = [f"{t:g} s" for t in np.arange(2.0, episode.steps * episode.dt + 1e-9, 2.0)]
        assert labels == want and len(want) == 1  # 10 steps of 0.25 s: one mark, at 2 s
        np.testing.assert_array_equal(time_marks(episode), [8])
        np.testing.assert_allclose(ax.texts[0].xy, episode.robot_pos[8])
    finally:
        plt.close(fig)
    names = [h.get_label() for h in legend_handles(collision=True)]
    for word in ("robot", "robot goal", "people", "chosen GP mean", "GP 1-sigma tube", "collision"):
        assert any(n.startswith(word) for n in names), word


def test_trajectory_png_is_written(tmp_path, episode):
    from sigp_torch.sim.plots import plot_trajectories

    path = plot_trajectories({"sigp": [episode]}, tmp_path / "t.png")
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300


def test_tube_path_fills_the_union_of_the_discs():
    from sigp_torch.sim.plots import tube_path

    mean = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.5]])
    sig = np.array([0.1, 0.3, 0.2])
    path = tube_path(mean, sig, start=[0.0, 0.0])
    assert path.contains_point((2.0, 0.25)) and path.contains_point((3.0, 0.65))  # inside discs
    assert path.contains_point((1.5, 0.15))  # between discs 1 and 2
    assert not path.contains_point((2.0, 0.35)) and not path.contains_point((0.0, 0.1))  # sigma 0 at start
    assert not path.contains_point((4.0, 0.0))
