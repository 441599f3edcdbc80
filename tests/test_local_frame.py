"""Planning in the robot's local frame: map-scale coordinates (UTM-like, up to 1e7 m) give the
plan of the same scene at the origin; Python lists are read at full precision."""
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.export import export_torchscript
from sigp_torch.parity import parity_scene

OFFSETS = [(4.5e5, 5.3e6), (1e7, 1e7), (-1e7, 3.2e6), (123456.789, -9876543.21)]


def _scenes(count, seed=5):
    gen = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(count):
        n = int(torch.randint(0, 15, (1,), generator=gen))
        out.append(parity_scene(gen, n, torch.float64, 8))
    return out


def _shift(scene, off):
    rh, rg, ph, pm = scene
    o = torch.tensor(off, dtype=torch.float64)
    return rh + o, rg + o, torch.where(pm.unsqueeze(-1), ph + o, ph), pm


def _same(a, b, origin_shift):
    assert int(a.robot_basis) == int(b.robot_basis)
    assert torch.equal(a.ped_bases, b.ped_bases)
    assert bool(a.feasible) == bool(b.feasible)
    torch.testing.assert_close(a.velocity, b.velocity, rtol=0, atol=1e-6)
    torch.testing.assert_close(a.score, b.score, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(a.origin, b.origin + torch.tensor(origin_shift, dtype=torch.float64),
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("off", OFFSETS)
def test_float32_planner_plans_offset_scenes_like_the_origin(off):
    planner = SIGPPlanner(SIGPConfig())  # float32
    for scene in _scenes(40):
        at_origin = planner.plan(*scene)
        far = planner.plan(*_shift(scene, off))
        _same(far, at_origin, off)
        # the mean comes back in the world frame (float32 there: rounded to its spacing at 1e7 m, 1 m)
        want = at_origin.robot_mean.double() + torch.tensor(off, dtype=torch.float64)
        torch.testing.assert_close(far.robot_mean.double(), want, rtol=0, atol=1.0)


def test_python_lists_are_read_in_float64():
    planner = SIGPPlanner(SIGPConfig())
    off = (4.5e5, 5.3e6)
    for scene in _scenes(15, seed=9):
        rh, rg, ph, pm = _shift(scene, off)
        ph = torch.where(pm.unsqueeze(-1), ph, torch.zeros_like(ph))  # lists cannot carry the NaN junk
        as_lists = planner.plan(rh.tolist(), rg.tolist(), ph.tolist(), pm.tolist())
        as_f64 = planner.plan(rh, rg, ph, pm)
        _same(as_lists, as_f64, (0.0, 0.0))


def test_exported_module_plans_offset_scenes_like_the_origin():
    planner = SIGPPlanner(SIGPConfig())
    module = export_torchscript(planner)
    off = (1e7, -1e7)
    for scene in _scenes(20, seed=13):
        a = module(*scene)
        b = module(*_shift(scene, off))
        assert int(a[2]) == int(b[2]) and torch.equal(a[3], b[3])
        torch.testing.assert_close(a[0], b[0], rtol=0, atol=1e-6)


def test_soft_plan_is_translation_invariant_with_gradients():
    planner = SIGPPlanner(SIGPConfig(dtype="float64"))
    scene = _scenes(3, seed=2)[2]
    grads = []
    for off in ((0.0, 0.0), (4.5e5, 5.3e6)):
        rh, rg, ph, pm = _shift(scene, off)
        rg = rg.clone().requires_grad_(True)
        out = planner.soft_plan(rh, rg, ph, pm, temperature=0.5)
        out.velocity.sum().backward()
        grads.append((out.velocity.detach(), rg.grad))
    torch.testing.assert_close(grads[0][0], grads[1][0], rtol=1e-7, atol=1e-9)
    torch.testing.assert_close(grads[0][1], grads[1][1], rtol=1e-5, atol=1e-7)
