"""The shipped default checkpoint: loads as plain tensors, plans (also with no
pedestrians, where the learned proposer's neighbour pooling is empty) and
scripts to the same outputs."""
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
        vel, mean, l_idx, k_idx, score = scripted(rh, goal, peds, mask)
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
