"""``LearnedProposer(scene_speed=True)``: the proposer's one speed-level input is the
agent's speed relative to its scene (issue 12's scene-normalised speed), checked
against a loop re-implementation, the whole-scene speed-up it is invariant to,
padding, validation, checkpoints, TorchScript and a tiny training run."""
import math
from pathlib import Path

import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.checkpoint import load_planner, save_planner
from sigp_torch.learn import LearnedProposer

ROOT = Path(__file__).resolve().parents[1]
M = 8  # history steps


def _scene(seed: int, b: int = 2, n: int = 5, speed: float = 1.0):
    g = torch.Generator().manual_seed(seed)
    hist = (torch.randn(b, n, M, 2, generator=g, dtype=torch.float64) * 0.3
            + torch.randn(b, n, 1, 2, generator=g, dtype=torch.float64) * speed).cumsum(-2)
    hist = hist + torch.randn(b, n, 1, 2, generator=g, dtype=torch.float64) * 3.0
    mask = torch.rand(b, n, M, generator=g) > 0.2
    mask[..., -1] = True
    cur = hist[..., -1, :]
    end = cur + torch.randn(b, n, 2, generator=g, dtype=torch.float64) * 3.0 * speed
    return hist, mask, cur, end


def _random(prop: LearnedProposer, seed: int, std: float = 0.2) -> LearnedProposer:
    torch.manual_seed(seed)
    with torch.no_grad():
        for p in prop.parameters():
            p.normal_(0.0, std)
    return prop


def test_speed_input_is_the_log_speed_over_the_scenes_geometric_mean():
    """The feature column, against a plain-Python loop over scenes and agents."""
    prop = LearnedProposer(4, hidden=8, speed_normalised=True, scene_speed=True).double()
    hist, mask, cur, end = _scene(0, b=3, n=6)
    mask[0, 2] = False  # an unobserved agent: excluded from its scene's mean, feature 0
    mask[1, 1:] = False  # one agent alone: feature 0
    with torch.no_grad():
        feats, _, _ = prop.features(hist, mask, cur, end)
    got = feats[..., 3 * M]  # after the 2M history coordinates and the M mask flags
    for s in range(3):
        obs = [i for i in range(6) if bool(mask[s, i].any())]
        scale = {i: math.sqrt(float(((end[s, i] - cur[s, i]) ** 2).sum()) + 1e-12 + 0.25) for i in obs}
        ref = sum(math.log(v) for v in scale.values()) / len(obs)
        for i in range(6):
            want = math.log(scale[i]) - ref if i in obs else 0.0
            assert float(got[s, i]) == pytest.approx(want, abs=1e-9)
    assert float(got[1, 0]) == 0.0
    # the old input (0.5 / s) is what speed_normalised alone still reads
    old = LearnedProposer(4, hidden=8, speed_normalised=True).double()
    f_old, _, dist = old.features(hist, mask, cur, end)
    assert torch.allclose(f_old[..., 3 * M], 0.5 / torch.sqrt(dist * dist + 0.25))


def test_a_whole_scene_walking_faster_gets_the_same_proposals_scaled():
    """Every agent's history and endpoint stretched by c about its current position (far
    above the 0.5 m floor): goals stretched by c about it, same priors. The absolute-speed
    input (speed_normalised alone, same weights) is not invariant: the test can tell."""
    c = 1.8
    hist, mask, cur, _ = _scene(1, speed=25.0)
    g = torch.Generator().manual_seed(11)
    ang = torch.rand(cur.shape[:-1], generator=g, dtype=torch.float64) * 2 * math.pi
    far = 200.0 + 200.0 * torch.rand(cur.shape[:-1], generator=g, dtype=torch.float64)  # the floor: ~1e-6
    end = cur + far.unsqueeze(-1) * torch.stack((ang.cos(), ang.sin()), -1)
    here = cur.unsqueeze(-2)
    fast = (here + c * (hist - here), mask, cur, cur + c * (end - cur))
    errors = {}
    for scene in (True, False):
        prop = _random(LearnedProposer(6, hidden=16, speed_normalised=True, scene_speed=scene).double(), 2,
                       std=0.5)
        g1, lp1 = prop(hist, mask, cur, end)
        g2, lp2 = prop(*fast)
        want = here + c * (g1 - here)
        # goal error in units of each agent's (stretched) constant-velocity distance
        errors[scene] = (float(((want - g2).norm(dim=-1) / (c * far).unsqueeze(-1)).max()),
                         float((lp1 - lp2).abs().max()))
    assert errors[True][0] < 1e-4 and errors[True][1] < 1e-4
    assert errors[False][0] > 100 * errors[True][0] and errors[False][1] > 100 * errors[True][1]


def test_one_agent_faster_than_its_scene_is_told_apart():
    """Not a constant: the agent's speed relative to the others changes its proposals."""
    prop = _random(LearnedProposer(6, hidden=16, social=False, speed_normalised=True, scene_speed=True).double(), 3)
    hist, mask, cur, end = _scene(4, b=1, n=3, speed=5.0)
    g1, lp1 = prop(hist, mask, cur, end)
    end2 = end.clone()
    end2[0, 1] = cur[0, 1] + 3.0 * (end[0, 1] - cur[0, 1])  # agent 1 three times faster
    _, lp2 = prop(hist, mask, cur, end2)
    assert float((lp1[0, 0] - lp2[0, 0]).abs().max()) > 1e-3  # agent 0 is now slower than its scene


def test_unobserved_agents_change_nothing():
    prop = _random(LearnedProposer(5, hidden=16, speed_normalised=True, scene_speed=True).double(), 5)
    hist, mask, cur, end = _scene(6, b=2, n=4)
    g1, lp1 = prop(hist, mask, cur, end)
    pad_h = torch.cat((hist, torch.full_like(hist[:, :1], 7.0)), 1)
    pad_m = torch.cat((mask, torch.zeros_like(mask[:, :1])), 1)
    pad_c = torch.cat((cur, torch.full_like(cur[:, :1], 7.0)), 1)
    pad_e = torch.cat((end, torch.full_like(end[:, :1], 90.0)), 1)
    g2, lp2 = prop(pad_h, pad_m, pad_c, pad_e)
    assert torch.allclose(g1, g2[:, :4], atol=1e-12) and torch.allclose(lp1, lp2[:, :4], atol=1e-12)


def test_scene_speed_needs_speed_normalised_and_is_saved_only_when_on():
    with pytest.raises(ValueError, match="scene_speed needs speed_normalised"):
        LearnedProposer(scene_speed=True)
    assert "scene_speed" not in LearnedProposer(speed_normalised=True).spec()["kwargs"]
    assert LearnedProposer(speed_normalised=True, scene_speed=True).spec()["kwargs"]["scene_speed"] is True


def test_checkpoint_roundtrip_and_old_checkpoints(tmp_path):
    cfg = SIGPConfig(max_speed=2.0, ped_flex_scales=(0.5, 2.0))
    prop = _random(LearnedProposer(6, hidden=16, speed_normalised=True, scene_speed=True), 7)
    planner = SIGPPlanner(cfg, proposer=prop)
    path = save_planner(planner, tmp_path / "s.pt", {})
    assert torch.load(path, weights_only=True)["proposer"]["kwargs"]["scene_speed"] is True
    loaded = load_planner(path)
    assert loaded.proposer.scene_speed
    hist, mask, cur, end = _scene(8)
    a = prop(hist.float(), mask, cur.float(), end.float())
    b = loaded.proposer(hist.float(), mask, cur.float(), end.float())
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    # a shipped checkpoint (written before the field) loads with it off and saves the same spec
    default = ROOT / "checkpoints" / "default.pt"
    old = torch.load(default, weights_only=True)["proposer"]
    shipped = load_planner(default)
    assert not shipped.proposer.scene_speed
    assert shipped.proposer.spec() == old


def test_scripted_planner_carries_scene_speed():
    E = pytest.importorskip("sigp_torch.export")
    torch.manual_seed(0)
    prop = _random(LearnedProposer(num_intents=4, hidden=16, speed_normalised=True, scene_speed=True), 9, 0.1)
    p = SIGPPlanner(SIGPConfig(), proposer=prop)
    module = E.export_torchscript(p)
    res = E.parity(p, module, scenes=4, seed=1, max_n=12, min_n=1)
    assert res["ok"], f"{res['mismatching']}/{res['scenes']} scenes differ: {res['mismatches']}"
    scripted = torch.jit.script(prop)
    hist, mask, cur, end = _scene(10)
    for x, y in zip(scripted(hist.float(), mask, cur.float(), end.float()),
                    prop(hist.float(), mask, cur.float(), end.float())):
        assert torch.allclose(x, y, atol=1e-6)


def test_tiny_training_with_the_scene_speed_config(train_tiny):
    export = train_tiny("configs/train/scene_speed.yaml")
    kwargs = torch.load(export, weights_only=True)["proposer"]["kwargs"]
    assert kwargs["speed_normalised"] is True and kwargs["scene_speed"] is True
    assert load_planner(export).proposer.scene_speed
