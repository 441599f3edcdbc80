"""``sigp simulate`` / ``sigp demo`` (run in-process through the sim CLI's main)."""

import argparse
import json

import pytest
import torch

from sigp_torch.sim import cli


def test_add_subcommands_wires_into_a_parser():
    parser = argparse.ArgumentParser(prog="sigp")
    sub = parser.add_subparsers(dest="command", required=True)
    cli.add_subcommands(sub)
    args = parser.parse_args(["simulate", "--scenario", "corridor", "--planner", "orca,straight", "--visible"])
    assert args.func is cli.cmd_simulate and args.visible is True and args.episodes == 10
    args = parser.parse_args(["demo"])
    assert args.func is cli.cmd_demo and args.out == "out/demo" and args.episodes == 20


def test_unknown_names_list_the_valid_ones(capsys):
    assert cli.main(["simulate", "--scenario", "moon", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "moon" in err and "circle_crossing" in err and "corridor" in err
    assert cli.main(["simulate", "--planner", "orca,warp", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "warp" in err and "predict-then-act" in err and "straight" in err
    assert cli.main(["simulate", "--set", "bogus=1", "--no-progress"]) == 2
    assert "bogus" in capsys.readouterr().err


def test_simulate_table_and_progress(capsys):
    rc = cli.main(["simulate", "--scenario", "circle_crossing", "--planner", "straight,orca",
                   "--episodes", "2", "--max-steps", "10"])
    assert rc == 0
    out, err = capsys.readouterr()
    lines = [ln for ln in out.splitlines() if ln.startswith("|")]
    assert lines[0].startswith("| planner |") and len(lines) == 4
    assert lines[2].startswith("| straight |") and lines[3].startswith("| orca |")
    assert "4/4 episodes" in err


def test_simulate_json_and_plots(tmp_path, capsys):
    rc = cli.main(["simulate", "--scenario", "square_crossing", "--planner", "orca", "--episodes", "2",
                   "--max-steps", "8", "--json", "--plot", str(tmp_path), "--no-progress", "--seed", "3",
                   "--set", "num_humans=3"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scenario"]["kind"] == "square_crossing" and data["scenario"]["num_humans"] == 3
    eps = data["planners"]["orca"]["episodes"]
    assert len(eps) == 2 and {"status", "seed", "min_gap", "success", "error_message"} <= set(eps[0])
    summ = data["planners"]["orca"]["summary"]
    assert summ["episodes"] == 2 and set(summ["success"]) == {"value", "low", "high", "n"}
    for name in ("trajectories.png", "metrics.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    pytest.importorskip("sigp_torch")
    missing = tmp_path / "nope.pt"
    rc = cli.main(["simulate", "--planner", "sigp", "--episodes", "1", "--checkpoint", str(missing),
                   "--no-progress"])
    assert rc == 2
    assert "nope.pt" in capsys.readouterr().err


def test_checkpoint_gives_the_learned_crowd_model_on_the_navigation_robot_side():
    from sigp_torch import SIGPConfig
    from sigp_torch.checkpoint import read_checkpoint
    from sigp_torch.sim.controllers import EpisodeInfo, SIGPController

    ctrl = SIGPController("sigp", checkpoint="default", overrides={"safety_margin": 0.15})
    import numpy as np

    info = EpisodeInfo(scenario="t", seed=0, sim_dt=0.25, time_limit=10.0, robot_start=np.zeros(2),
                       robot_goal=np.array([0.0, 4.0]), robot_radius=0.3, max_speed=1.0, pref_speed=1.0,
                       human_radius=0.3, goal_tolerance=0.2)
    planner, cfg = ctrl._build(info)
    stored = read_checkpoint(None)
    nav = SIGPConfig()
    assert cfg.robot_laterals == nav.robot_laterals and cfg.robot_speeds == nav.robot_speeds
    assert cfg.safety_margin == 0.15 and cfg.max_speed == 1.0
    assert list(cfg.ped_flex_scales) == pytest.approx(stored["config"]["ped_flex_scales"])
    assert type(planner.proposer).__name__ == "LearnedProposer"
    for k, v in stored["state_dict"].items():
        if k.startswith(("crowd.kernel.", "crowd.proposer.")):
            assert torch.equal(planner.state_dict()[k].to(v.dtype), v), k
    # the robot kernel is the navigation default, not the one fitted to pedestrians
    fresh = SIGPController("sigp")._build(info)[0]
    for k, v in fresh.state_dict().items():
        if k.startswith("robot_kernel."):
            assert torch.equal(planner.state_dict()[k], v), k
    # the decoupled baseline ignores the checkpoint
    pta, _ = SIGPController("predict-then-act", checkpoint="default")._build(info)
    assert type(pta.proposer).__name__ == "HeuristicProposer"


def test_demo_small(tmp_path, capsys):
    sigp_torch = pytest.importorskip("sigp_torch")
    if not hasattr(sigp_torch, "SIGPPlanner"):
        pytest.skip("no planner")
    rc = cli.main(["demo", "--episodes", "1", "--workers", "1", "--out", str(tmp_path), "--no-progress",
                   "--max-steps", "12"])
    assert rc == 0
    out = capsys.readouterr().out
    for p in ("sigp", "predict-then-act", "orca"):
        assert f"| {p} |" in out
    assert (tmp_path / "trajectories.png").exists() and (tmp_path / "results.json").exists()


def test_sigp_overrides_are_checked_before_running(capsys):
    sigp_torch = pytest.importorskip("sigp_torch")
    if not hasattr(sigp_torch, "SIGPConfig"):
        pytest.skip("no planner")
    rc = cli.main(["simulate", "--planner", "sigp", "--episodes", "1", "--sigp", "warp_factor=9", "--no-progress"])
    assert rc == 2 and "warp_factor" in capsys.readouterr().err
    rc = cli.main(["simulate", "--planner", "sigp", "--episodes", "1", "--max-steps", "3", "--no-progress",
                   "--json", "--sigp", "robot_speeds=[0.5, 1.0]", "--sigp", "safety_margin=0.25"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["planners"]["sigp"]["episodes"][0]["status"] != "error"
