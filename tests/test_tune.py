"""``sigp tune``: the grid, its ranking and the command line."""
import json

import pytest

from sigp_torch.sim.tune import TUNING_SEED, parse_grid, rank_key, run_grid


def test_parse_grid_reads_yaml_values():
    assert parse_grid(["max_collision_prob=0.05,0.1", "risk_weights=prior,conditional"]) == {
        "max_collision_prob": [0.05, 0.1], "risk_weights": ["prior", "conditional"]}
    with pytest.raises(ValueError, match="KEY=V1"):
        parse_grid(["max_collision_prob"])


def test_rank_prefers_success_then_fewer_collisions_then_speed():
    rows = [{"success": 0.9, "collision": 0.1, "nav_time": 9.0},
            {"success": 1.0, "collision": 0.0, "nav_time": 12.0},
            {"success": 1.0, "collision": 0.0, "nav_time": 11.0},
            {"success": 0.9, "collision": 0.05, "nav_time": 10.0}]
    assert [r["nav_time"] for r in sorted(rows, key=rank_key)] == [11.0, 12.0, 10.0, 9.0]


def test_run_grid_runs_every_combination_on_the_same_episodes():
    rows = run_grid(["circle_crossing"], {"max_collision_prob": [0.05, 0.5]}, episodes=2, seed=TUNING_SEED + 1)
    assert sorted(r["overrides"]["max_collision_prob"] for r in rows) == [0.05, 0.5]
    for r in rows:
        assert 0.0 <= r["success"] <= 1.0 and r["scenarios"]["circle_crossing"]["seconds"] > 0
    assert rows == sorted(rows, key=rank_key)
    with pytest.raises(ValueError, match="unknown SIGPConfig"):
        run_grid(["circle_crossing"], {"no_such_field": [1]}, episodes=1, seed=0)


def test_cli(tmp_path, capsys):
    from sigp_torch.cli import main

    out = tmp_path / "tune.json"
    assert main(["tune", "--episodes", "1", "--grid", "safety_horizon=0,1.2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"tuning seed {TUNING_SEED}" in text and "| safety_horizon |" in text
    assert len(json.loads(out.read_text())["rows"]) == 2
    assert main(["tune", "--episodes", "1", "--grid", "max_collision_prob=0"]) == 2
