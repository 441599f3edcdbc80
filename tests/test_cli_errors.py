"""One CLI style: a user's mistake is one line on stderr and exit code 2, never a traceback."""
import pytest
import torch

from sigp_torch.cli import main, resolve_config_args
from sigp_torch.resources import bundled


def _one_line_error(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert needle in err, err
    return err


def test_missing_checkpoint_is_one_line(capsys, tmp_path):
    _one_line_error(capsys, ["plan", "--checkpoint", str(tmp_path / "none.pt")], "no such file")
    _one_line_error(capsys, ["evaluate", "--split", "zara1", "--stride", "50", "--checkpoint",
                             str(tmp_path / "none.pt")], "no such file")


def test_unknown_split_prints_no_key_error_quotes(capsys):
    err = _one_line_error(capsys, ["evaluate", "--split", "zara"], "unknown scene 'zara'")
    assert '"unknown' not in err


def test_exported_module_given_as_checkpoint(capsys, tmp_path):
    from sigp_torch import SIGPPlanner
    from sigp_torch.export import export_torchscript

    p = tmp_path / "planner.pt"
    torch.jit.save(export_torchscript(SIGPPlanner()), str(p))
    err = _one_line_error(capsys, ["plan", "--checkpoint", str(p)], "exported TorchScript planner")
    assert "weights_only" not in err


def test_full_selection_labels_its_objective(capsys):
    assert main(["plan", "--selection", "full"]) == 0
    out = capsys.readouterr().out
    assert "FULL joint objective" in out and "pedestrian-pedestrian" in out


def test_train_config_names_resolve_to_the_shipped_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # another directory: configs/... is not a file here
    shipped = bundled("configs") / "train" / "tiny.yaml"
    assert resolve_config_args(["fit", "--config", "train/tiny.yaml"]) == ["fit", "--config", str(shipped)]
    assert resolve_config_args(["fit", "--config=configs/train/tiny.yaml"]) == ["fit", f"--config={shipped}"]
    own = tmp_path / "mine.yaml"
    own.write_text("trainer: {}\n")
    assert resolve_config_args(["fit", "--config", str(own)]) == ["fit", "--config", str(own)]
    assert resolve_config_args(["fit", "--config", "train/nosuch.yaml"])[-1] == "train/nosuch.yaml"


@pytest.mark.parametrize("argv", [["simulate", "--workers", "0"], ["simulate", "--workers", "-3"],
                                  ["simulate", "--episodes", "0"], ["benchmark", "--repeats", "0"],
                                  ["benchmark", "--threads", "0"], ["tune", "--scenario", "circle_crossing",
                                                                     "--grid", "max_speed=1", "--workers", "0"]])
def test_counts_below_one_are_refused(capsys, argv):
    with pytest.raises(SystemExit) as ex:
        main(argv)
    assert ex.value.code == 2
    assert "must be >= 1" in capsys.readouterr().err


def test_evaluate_prints_the_window_summary(capsys):
    from sigp_torch.data import load_split

    assert main(["evaluate", "--split", "zara1", "--stride", "50", "--no-progress", "--no-baselines"]) == 0
    err = capsys.readouterr().err
    s = load_split("zara1", "test", 8, 12, kind="focal", max_neighbours=8, stride=50).summary
    assert s.candidates == s.num_windows + sum(s.rejected.values())
    want = (f"windows: {s.num_windows} kept of {s.candidates} candidates (stride 50, 1 recordings); rejected: "
            f"{s.rejected['track_too_short']} track too short, {s.rejected['gap_in_track']} gap in track, "
            f"{s.rejected['track_ends_in_window']} track ends in window")
    assert want in err, err


def test_plan_takes_config_overrides(capsys):
    """``sigp plan --sigp KEY=VALUE`` plans with the changed config (the JSON's score
    equals the planner's on the demo scene), bad keys and values are one line."""
    import json

    from sigp_torch import SIGPConfig, SIGPPlanner
    from sigp_torch.scenes import demo_scene

    assert main(["plan", "--json", "--sigp", "ped_noise_scale=0.05", "--sigp", "robot_speeds=[0.5, 1.0]"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = SIGPPlanner(SIGPConfig(ped_noise_scale=0.05, robot_speeds=(0.5, 1.0))).eval()
    ref = want.plan(*demo_scene())
    assert got["score"] == pytest.approx(float(ref.score), rel=1e-6)
    assert got["robot_basis"] == int(ref.robot_basis)
    _one_line_error(capsys, ["plan", "--sigp", "nope=1"], "unknown SIGPConfig field(s) ['nope']")
    _one_line_error(capsys, ["plan", "--sigp", "ped_acceleration=0"], "SIGPConfig.ped_acceleration")
