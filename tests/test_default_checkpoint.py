"""The shipped default checkpoint: loads as plain tensors, plans (also with no
pedestrians, where the learned proposer's neighbour pooling is empty) and
scripts to the same outputs."""
import pytest
import torch

from sigp_torch import SIGPPlanner
from sigp_torch.checkpoint import default_checkpoint_path
from sigp_torch.scenes import demo_scene, random_scene


def test_default_checkpoint_is_plain_tensors_and_plans():
    data = torch.load(default_checkpoint_path(), weights_only=True)
    assert isinstance(data, dict)
    planner = SIGPPlanner.from_checkpoint(None)
    rh, goal, peds, mask = demo_scene()
    for n in (0, 1, 3):
        out = planner.plan(rh, goal, peds[:n], mask[:n])
        assert torch.isfinite(out.velocity).all() and torch.isfinite(out.score)
        assert out.ped_bases.shape == (n,)
        assert float(out.velocity.norm()) <= planner.config.max_speed + 1e-5


def test_default_checkpoint_scripts_to_the_same_plan():
    from sigp_torch.export import export_torchscript

    planner = SIGPPlanner.from_checkpoint(None)
    scripted = export_torchscript(planner)
    for seed, n in ((0, 0), (1, 2), (2, 9)):
        rh, goal, peds, mask = random_scene(n, planner.config.history, planner.config.dt, seed=seed)
        eager = planner.plan(rh, goal, peds, mask)
        vel, mean, l_idx, k_idx, score, *_ = scripted(rh, goal, peds, mask)
        assert int(l_idx) == int(eager.robot_basis)
        assert torch.equal(k_idx, eager.ped_bases)
        assert torch.allclose(vel, eager.velocity, rtol=1e-5, atol=1e-6)
        assert torch.allclose(score, eager.score, rtol=1e-5, atol=1e-6)


def test_replace_keeps_the_learned_proposer():
    planner = SIGPPlanner.from_checkpoint(None)
    other = planner.replace(max_speed=1.0, robot_radius=0.3)
    assert type(other.proposer) is type(planner.proposer)
    for (k, a), (_, b) in zip(planner.proposer.state_dict().items(), other.proposer.state_dict().items()):
        assert torch.equal(a, b), k
    rh, goal, peds, mask = demo_scene()
    assert torch.equal(planner.replace(selection="star").plan(rh, goal, peds, mask).ped_bases,
                       planner.plan(rh, goal, peds, mask).ped_bases)


def test_load_crowd_model_takes_the_crowd_and_leaves_the_robot_side_to_the_caller(tmp_path):
    from sigp_torch import SIGPConfig
    from sigp_torch.checkpoint import CROWD_FIELDS, load_crowd_model, read_checkpoint

    data = read_checkpoint(None)
    nav = SIGPConfig(max_speed=1.2, safety_margin=0.3)
    planner = load_crowd_model(None, config=nav)
    cfg = planner.config
    stored = SIGPConfig.from_dict(data["config"])
    for f in CROWD_FIELDS:
        assert getattr(cfg, f) == getattr(stored, f), f
    for f in ("max_speed", "safety_margin", "robot_speeds", "robot_laterals", "robot_flex_scales",
              "interaction_weight", "robot_radius"):
        assert getattr(cfg, f) == getattr(nav, f), f
    state = planner.state_dict()
    crowd_keys = [k for k in data["state_dict"]
                  if k.startswith("crowd.")]
    assert len(crowd_keys) > 10
    for k in crowd_keys:
        assert torch.equal(state[k].to(data["state_dict"][k].dtype), data["state_dict"][k]), k
    fresh = SIGPPlanner(nav)
    for k, v in fresh.state_dict().items():
        if k.startswith(("robot_kernel.", "raw_robot_flex")):
            assert torch.equal(state[k], v), k
    # overriding the flexibility scales keeps them (uniform prior); the rest stays learned
    over = load_crowd_model(None, config=nav, ped_flex_scales=(0.1, 0.3))
    assert over.ped_flex().tolist() == pytest.approx([0.1, 0.3], rel=1e-5)
    assert torch.equal(over.state_dict()["crowd.kernel.raw_acceleration"], state["crowd.kernel.raw_acceleration"])
    # the robot plans within its own speed limit
    out = planner.plan(torch.tensor([[0.0, -0.4], [0.0, 0.0]]), torch.tensor([0.0, 4.0]),
                       torch.tensor([[[2.0 - 0.4 * i, 1.0] for i in range(8)]]))
    assert torch.isfinite(out.velocity).all() and float(out.velocity.norm()) <= 1.2 + 1e-5
    # a crowd parameter whose shape does not fit is an error naming it
    data["state_dict"]["crowd.raw_flex"] = torch.zeros(3)
    bad = tmp_path / "bad.pt"
    torch.save(data, bad)
    with pytest.raises(ValueError, match="crowd.raw_flex"):
        load_crowd_model(bad, config=nav)
