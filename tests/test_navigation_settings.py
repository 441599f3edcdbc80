"""Navigation settings stored with a crowd model (``meta["navigation"]``): the shipped
checkpoints carry the contact limit tuned with their crowd model, every path that puts a
checkpoint's crowd model on a robot (``load_crowd_model``, ``SIGPPlanner.for_robot``,
``from_checkpoint(crowd_only=True)``, ``sigp simulate --checkpoint``, ``sigp plan``,
``sigp export``) applies it, and a value the user sets wins."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.checkpoint import (NAVIGATION_FIELDS, load_crowd_model, load_planner, navigation_settings,
                                   read_checkpoint, save_navigation_settings, save_planner)
from sigp_torch.sim.controllers import EpisodeInfo, make_controller

SHIPPED_LIMIT = 0.3  # the contact limit stored with the shipped default (README, "learned crowd model")


def _info():
    return EpisodeInfo("t", 0, 0.25, 10.0, np.zeros(2), np.ones(2), 0.3, 1.0, 1.0, 0.3, 0.3)


def test_the_shipped_default_carries_its_contact_limit_and_it_differs_from_the_heuristic_one():
    data = read_checkpoint(None)
    assert navigation_settings(data) == {"max_collision_prob": SHIPPED_LIMIT}
    assert "tuning seeds" in data["meta"]["navigation_note"]
    assert SIGPConfig().max_collision_prob != SHIPPED_LIMIT  # else the tests below could not fail


def test_load_crowd_model_applies_the_settings_and_an_explicit_value_wins():
    assert load_crowd_model(None).config.max_collision_prob == SHIPPED_LIMIT
    # a config object cannot say which of its values were chosen: the stored settings apply over it
    assert load_crowd_model(None, config=SIGPConfig(max_speed=1.2)).config.max_collision_prob == SHIPPED_LIMIT
    assert load_crowd_model(None, config=SIGPConfig(max_speed=1.2)).config.max_speed == 1.2
    assert load_crowd_model(None, max_collision_prob=0.05).config.max_collision_prob == 0.05
    off = load_crowd_model(None, config=SIGPConfig(max_collision_prob=0.2), navigation=False)
    assert off.config.max_collision_prob == 0.2
    assert SIGPPlanner.from_checkpoint(None, crowd_only=True).config.max_collision_prob == SHIPPED_LIMIT
    # the full checkpoint as fitted (a pedestrian as the robot) is not a navigation planner: unchanged
    assert load_planner(None).config.max_collision_prob == SIGPConfig.from_dict(
        read_checkpoint(None)["config"]).max_collision_prob


def test_for_robot_applies_the_settings_and_keeps_every_given_field():
    assert SIGPPlanner.for_robot(None, checkpoint="default").config.max_collision_prob == SHIPPED_LIMIT
    assert SIGPPlanner.for_robot(None).config.max_collision_prob == SIGPConfig().max_collision_prob
    given = SIGPPlanner.for_robot(None, checkpoint="default", max_collision_prob=0.07, ped_goal_noise=0.9)
    assert given.config.max_collision_prob == 0.07
    assert given.config.ped_goal_noise == 0.9  # a crowd field given here is not replaced by the stored one


def test_simulate_controller_takes_the_settings_unless_the_user_or_the_variant_sets_them():
    ctrl = make_controller("sigp", checkpoint="default")
    ctrl.reset(_info())
    assert ctrl.config.max_collision_prob == SHIPPED_LIMIT
    ctrl = make_controller("sigp", checkpoint="default", sigp_overrides={"max_collision_prob": 0.12})
    ctrl.reset(_info())
    assert ctrl.config.max_collision_prob == 0.12
    ctrl = make_controller("sigp", sigp_overrides={"ped_goal_noise": 0.7})  # no checkpoint: the heuristic's
    ctrl.reset(_info())
    assert ctrl.config.max_collision_prob == SIGPConfig().max_collision_prob
    ctrl = make_controller("sigp", checkpoint="default", sigp_overrides={"ped_goal_noise": 0.7})
    ctrl.reset(_info())
    assert ctrl.config.ped_goal_noise == 0.7 and ctrl.config.robot_radius == 0.3


def test_the_variant_fields_win_over_stored_settings(tmp_path):
    """A checkpoint that stores settings the ``sigp-paper`` variant also sets: the variant's win."""
    path = save_navigation_settings(None, tmp_path / "tuned.pt", max_collision_prob=0.25, safety_horizon=1.2,
                                    selection="star", interaction_weight=3.0)
    ctrl = make_controller("sigp", checkpoint=str(path))
    ctrl.reset(_info())
    cfg = ctrl.config
    assert (cfg.max_collision_prob, cfg.safety_horizon, cfg.selection, cfg.interaction_weight) == (0.25, 1.2, "star", 3.0)
    ctrl = make_controller("sigp-paper", checkpoint=str(path), sigp_overrides={"max_collision_prob": 0.05})
    ctrl.reset(_info())
    cfg = ctrl.config
    assert (cfg.safety_horizon, cfg.selection, cfg.interaction_weight, cfg.overlap) == (0.0, "sampled", 1.0, "paper-joint")
    assert cfg.max_collision_prob == 0.05


def test_given_intentions_replace_the_learned_proposer():
    """``ped_intents`` given with a checkpoint: the heuristic proposer of those intentions (a learned
    proposer would ignore them), the rest of the crowd model learned, as ``SIGPPlanner.replace`` does."""
    from sigp_torch.bases import HeuristicProposer

    learned = load_crowd_model(None)
    one = SIGPPlanner.for_robot(None, checkpoint="default", ped_intents=((1.0, 0.0),))
    assert isinstance(one.proposer, HeuristicProposer) and not isinstance(learned.proposer, HeuristicProposer)
    assert torch.equal(one.crowd.kernel.raw_acceleration, learned.crowd.kernel.raw_acceleration)
    assert torch.equal(one.crowd.flex_logits, learned.crowd.flex_logits)
    rh = torch.tensor([[0.0, -0.4], [0.0, 0.0]])
    peds = torch.tensor([[[2.0 - 0.4 * i, 1.0] for i in range(8)]])
    out = one.plan(rh, torch.tensor([0.0, 4.0]), peds)
    assert out.ped_bases.tolist() and int(out.ped_bases[0]) < len(one.config.ped_flex_scales)  # K = 1 x S
    assert one.replace(ped_goal_noise=0.2).proposer.__class__ is HeuristicProposer


def test_the_setting_reaches_the_selection():
    """A person standing 1 m ahead: the stored limit plans exactly like the same limit given by
    hand, and it accepts a basis the heuristic's limit refuses (risk between the two limits)."""
    with_nav = load_crowd_model(None, dtype="float64")
    by_hand = load_crowd_model(None, navigation=False, dtype="float64", max_collision_prob=SHIPPED_LIMIT)
    without = load_crowd_model(None, navigation=False, dtype="float64")
    rh = torch.tensor([[0.0, -0.4], [0.0, 0.0]], dtype=torch.float64)
    goal = torch.tensor([0.0, 6.0], dtype=torch.float64)
    peds = torch.tensor([[[0.0, 1.0]] * 8], dtype=torch.float64)  # shape: (1, 8, 2)
    a, b, c = with_nav.plan(rh, goal, peds), by_hand.plan(rh, goal, peds), without.plan(rh, goal, peds)
    assert torch.equal(a.velocity, b.velocity) and int(a.robot_basis) == int(b.robot_basis)
    assert bool(a.feasible) and SIGPConfig().max_collision_prob < float(a.risk) <= SHIPPED_LIMIT
    assert not bool(c.feasible) and not torch.equal(a.velocity, c.velocity)


def test_save_navigation_settings_changes_only_the_meta(tmp_path):
    path = save_planner(SIGPPlanner(SIGPConfig()), tmp_path / "mine.pt")
    assert navigation_settings(read_checkpoint(path)) == {}
    assert load_crowd_model(path).config.max_collision_prob == SIGPConfig().max_collision_prob
    out = save_navigation_settings(path, tmp_path / "tuned.pt", note="chosen at seeds 1-3",
                                   max_collision_prob=0.25, safety_horizon=1.2)
    before, after = read_checkpoint(path), read_checkpoint(out)
    assert before["config"] == after["config"] and before["proposer"] == after["proposer"]
    assert set(before["state_dict"]) == set(after["state_dict"])
    assert all(torch.equal(before["state_dict"][k], after["state_dict"][k]) for k in before["state_dict"])
    assert after["meta"]["navigation"] == {"max_collision_prob": 0.25, "safety_horizon": 1.2}
    assert after["meta"]["navigation_note"] == "chosen at seeds 1-3"
    cfg = load_crowd_model(out).config
    assert (cfg.max_collision_prob, cfg.safety_horizon) == (0.25, 1.2)
    save_navigation_settings(out)  # none: cleared, in place, and the old note with them
    assert navigation_settings(read_checkpoint(out)) == {}
    assert "navigation_note" not in read_checkpoint(out)["meta"]
    # a numpy number is stored as the plain float the config holds: the file still loads weights_only
    save_navigation_settings(out, max_collision_prob=np.float64(0.2), safety_horizon=np.float32(1.5))
    stored = read_checkpoint(out)["meta"]["navigation"]
    assert stored == {"max_collision_prob": 0.2, "safety_horizon": 1.5}
    assert all(type(v) is float for v in stored.values())


@pytest.mark.parametrize("settings, needle", [
    ({"max_speed": 2.0}, "'max_speed', which is not an inference setting"),
    ({"ped_goal_noise": 0.5}, "'ped_goal_noise', which is not an inference setting"),
    ({"max_collision_prob": "high"}, "max_collision_prob"),
    ({"selection": "best"}, "selection"),
])
def test_bad_navigation_settings_are_refused_naming_the_field(tmp_path, settings, needle):
    path = save_planner(SIGPPlanner(SIGPConfig()), tmp_path / "mine.pt")
    with pytest.raises(ValueError, match=needle) as err:
        save_navigation_settings(path, tmp_path / "bad.pt", **settings)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "bad.pt").exists()
    data = read_checkpoint(path)
    data["meta"]["navigation"] = settings
    torch.save(data, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=needle):
        load_crowd_model(tmp_path / "bad.pt")
    data["meta"]["navigation"] = [0.3]
    torch.save(data, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="must be a mapping"):
        read_checkpoint(tmp_path / "bad.pt")
    assert "max_collision_prob" in NAVIGATION_FIELDS and "max_speed" not in NAVIGATION_FIELDS


def test_sigp_plan_reports_the_applied_limit():
    def run(*extra):
        out = subprocess.run([sys.executable, "-m", "sigp_torch", "plan", "--json", *extra],
                             capture_output=True, text=True, timeout=300,
                             env={**os.environ, "OMP_NUM_THREADS": "1"})  # one core per test worker
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)["config"]

    assert run("--checkpoint", "default")["max_collision_prob"] == SHIPPED_LIMIT
    assert run("--checkpoint", "default", "--sigp", "max_collision_prob=0.05")["max_collision_prob"] == 0.05
    assert run()["max_collision_prob"] == SIGPConfig().max_collision_prob
