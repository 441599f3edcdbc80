"""SIGPConfig's three parts and the crowd model as one sub-module (checkpoint format 2)."""
import dataclasses

import pytest
import torch

from sigp_torch.checkpoint import (CROWD_FIELDS, VERSION, load_crowd_model, load_planner, read_checkpoint,
                                   save_planner, upgrade_checkpoint)
from sigp_torch.config import CONFIG_PARTS, CrowdModelConfig, InferenceConfig, RobotSideConfig, SIGPConfig
from sigp_torch.crowd_model import CrowdModel, upgrade_state_keys
from sigp_torch.planner import SIGPPlanner


def test_every_field_is_in_exactly_one_part_and_flat_access_is_unchanged():
    names = [f.name for f in dataclasses.fields(SIGPConfig)]
    parts = [f.name for cls in CONFIG_PARTS.values() for f in dataclasses.fields(cls)]
    assert sorted(names) == sorted(parts) and len(set(parts)) == len(parts)
    assert CROWD_FIELDS == ("dt", "horizon", "history", "ped_intents", "ped_flex_scales", "ped_goal_noise",
                            "ped_noise_scale", "ped_acceleration", "ped_track_noise", "ped_speed_flex", "ped_speed_ref", "ped_speed_offset")
    cfg = SIGPConfig(max_speed=0.8, ped_goal_noise=0.2, selection="full")
    assert isinstance(cfg.part("crowd"), CrowdModelConfig) and cfg.crowd.ped_goal_noise == 0.2
    assert isinstance(cfg.part("robot"), RobotSideConfig) and cfg.part("robot").max_speed == 0.8
    assert isinstance(cfg.part("inference"), InferenceConfig) and cfg.part("inference").selection == "full"
    # taking a part from another config changes exactly that part's fields
    other = SIGPConfig(dt=0.25, horizon=16, max_speed=2.0)
    mixed = cfg.with_part(other.part("crowd"))
    assert (mixed.dt, mixed.horizon, mixed.max_speed, mixed.selection) == (0.25, 16, 0.8, "full")
    assert dataclasses.replace(cfg, max_speed=1.0).part("robot") == RobotSideConfig()
    with pytest.raises(ValueError, match="part: name must be one of"):
        cfg.part("people")
    with pytest.raises(ValueError, match="with_part: expected one of"):
        cfg.with_part(cfg)
    with pytest.raises(ValueError, match=r"CrowdModelConfig\.horizon: expected an integer"):
        CrowdModelConfig(horizon=2.5)


def test_the_crowd_model_is_one_submodule_holding_exactly_the_crowd_parameters():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    assert isinstance(planner.crowd, CrowdModel)
    crowd = {"crowd." + k for k in planner.crowd.state_dict()}
    assert crowd == {k for k in planner.state_dict() if k.startswith("crowd.")}
    assert {"crowd.raw_flex", "crowd.flex_logits", "crowd.kernel.raw_acceleration"} <= crowd
    # the old attribute names read the same objects
    assert planner.ped_kernel is planner.crowd.kernel and planner.proposer is planner.crowd.proposer
    assert planner.raw_ped_flex is planner.crowd.raw_flex and planner.ped_flex_logits is planner.crowd.flex_logits
    assert torch.allclose(planner.ped_flex(), torch.tensor([0.1, 0.3], dtype=torch.float64))


def _as_version_1(data):
    """The layout sigp-torch wrote before format 2 (written by hand, the inverse of the upgrade)."""
    old = {"crowd.kernel.": "ped_kernel.", "crowd.raw_flex": "raw_ped_flex", "crowd.flex_logits": "ped_flex_logits",
           "crowd.proposer.": "proposer."}
    state = {}
    for k, v in data["state_dict"].items():
        for new, before in old.items():
            if k.startswith(new):
                k = before + k[len(new):]
                break
        state[k] = v
    return {**data, "version": 1, "state_dict": state}


def test_version_1_checkpoints_load_unchanged(tmp_path):
    data = read_checkpoint(None)
    assert data["version"] == VERSION == 2
    v1 = _as_version_1(data)
    assert "ped_kernel.raw_acceleration" in v1["state_dict"] and "proposer.head.weight" in v1["state_dict"]
    assert upgrade_checkpoint(v1)["state_dict"].keys() == data["state_dict"].keys()
    assert upgrade_state_keys({"raw_robot_flex": 1, "robot_kernel.raw_noise_scale": 2}) == \
        {"raw_robot_flex": 1, "robot_kernel.raw_noise_scale": 2}
    path = tmp_path / "v1.pt"
    torch.save(v1, path)
    new, old = load_planner(None), load_planner(path)
    for k, v in new.state_dict().items():
        assert torch.equal(old.state_dict()[k], v), k
    a, b = load_crowd_model(None), load_crowd_model(path)
    for k, v in a.crowd.state_dict().items():
        assert torch.equal(b.crowd.state_dict()[k], v), k
    # written again, it is format 2
    again = read_checkpoint(save_planner(old, tmp_path / "v2.pt"))
    assert again["version"] == 2 and "crowd.proposer.head.weight" in again["state_dict"]


def test_load_crowd_model_changes_nothing_outside_the_crowd_submodule():
    nav = SIGPConfig(max_speed=1.3, robot_flex_scales=(0.2, 0.4))
    planner = load_crowd_model(None, config=nav)
    fresh = SIGPPlanner(planner.config)
    for k, v in fresh.state_dict().items():
        if not k.startswith("crowd."):
            assert torch.equal(planner.state_dict()[k], v), k
    stored = read_checkpoint(None)["state_dict"]
    for k, v in planner.crowd.state_dict().items():
        assert torch.equal(v.to(stored["crowd." + k].dtype), stored["crowd." + k]), k


def test_a_checkpoint_config_without_the_newer_fields_loads_as_it_was_fitted(tmp_path):
    from sigp_torch.checkpoint import LEGACY_CONFIG_VALUES, stored_config

    data = read_checkpoint(None)
    assert "robot_retime" not in data["config"]  # written before re-timing existed
    old = load_planner(None)
    assert old.config.robot_retime == 0 and old.config.escape_headings == 0
    assert SIGPConfig().robot_retime == 2 and SIGPConfig().escape_headings == 16
    assert set(LEGACY_CONFIG_VALUES) <= {f.name for f in dataclasses.fields(SIGPConfig)}
    # a config that names them keeps them; a crowd-only load takes the robot side from its own config
    assert stored_config({**data["config"], "robot_retime": 1}).robot_retime == 1
    assert load_crowd_model(None).config.robot_retime == 2
    again = read_checkpoint(save_planner(old, tmp_path / "again.pt"))
    assert again["config"]["robot_retime"] == 0 and again["config"]["escape_headings"] == 0
