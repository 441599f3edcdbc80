"""The pedestrians' random acceleration (``SIGPConfig.ped_acceleration``): the heuristic
crowd model's kernel takes it; a pedestrian basis's covariance equals a numpy GP
posterior written from the kernel's formula with that acceleration (float64); the
spread it adds grows like ``t^3``; checkpoints write the learned value into their
config, old ones get it from their kernel, ``load_crowd_model`` keeps a given one; the
prediction benchmark's untrained fan and the training recipe keep the 0.1 they were
measured with; bad values name the field."""
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.bases import pedestrian_bases
from sigp_torch.checkpoint import load_crowd_model, load_planner, read_checkpoint, save_planner
from sigp_torch.evaluate import UNTRAINED_ACCELERATION, untrained_planner
from sigp_torch.numerics import inv_softplus

ROOT = Path(__file__).resolve().parents[1]


def _np_kernel(s: np.ndarray, t: np.ndarray, pos_var: float, vel_var: float, acc: float) -> np.ndarray:
    """Constant + linear + integrated Brownian motion, written out independently."""
    k = np.empty((s.size, t.size))
    for i, a in enumerate(s):
        for j, b in enumerate(t):
            lo, hi = min(a, b), max(a, b)
            k[i, j] = pos_var + vel_var * a * b + acc * lo * lo * (3 * hi - lo) / 6
    return k


def test_default_and_given_acceleration_reach_the_kernel():
    assert SIGPConfig().ped_acceleration == pytest.approx(SIGPConfig().crowd.ped_acceleration)
    for q in (0.1, 0.2, 0.37):
        p = SIGPPlanner(SIGPConfig(dtype="float64", ped_acceleration=q))
        assert float(p.crowd.kernel.acceleration().detach()) == pytest.approx(q, rel=1e-6)
        assert float(p.crowd.kernel.hyper()[2].detach()) == pytest.approx(q, rel=1e-6)
    # the robot's own kernel is not the crowd's
    assert float(SIGPPlanner(SIGPConfig(ped_acceleration=0.3)).robot_kernel.acceleration().detach()) \
        == pytest.approx(0.1, rel=1e-6)


@pytest.mark.parametrize("q", [0.1, 0.3])
def test_basis_covariance_is_the_gp_posterior_with_that_acceleration(q):
    cfg = SIGPConfig(dtype="float64", ped_acceleration=q)
    p = SIGPPlanner(cfg)
    kern = p.crowd.kernel
    m, horizon, dt = 8, 12, 0.4
    rng = np.random.default_rng(3)
    hist = np.cumsum(np.full((m, 2), [0.5, 0.1]) + 0.02 * rng.standard_normal((m, 2)), 0)
    goal = hist[-1] + np.array([6.0, 1.0])
    flex = torch.tensor([0.1, 0.3], dtype=torch.float64)
    b = pedestrian_bases(kern, torch.tensor(hist)[None], torch.ones(1, m, dtype=torch.bool), dt, horizon,
                         torch.tensor(goal)[None, None], cfg.ped_goal_noise, flex,
                         torch.log(torch.full((2,), 0.5, dtype=torch.float64)))
    with torch.no_grad():
        pv, vv = float(kern.position_scale()) ** 2, float(kern.velocity_scale()) ** 2
        nz = float(kern.noise_scale()) ** 2
    t_hist = np.arange(m) * dt
    t_fut = (np.arange(horizon) + m) * dt
    t_cond = np.concatenate([t_fut[-1:], t_hist])
    noise = np.diag(np.concatenate([[cfg.ped_goal_noise ** 2], np.full(m, nz)]))
    gram = _np_kernel(t_cond, t_cond, pv, vv, q) + noise
    cross = _np_kernel(t_fut, t_cond, pv, vv, q)
    post = _np_kernel(t_fut, t_fut, pv, vv, q) - cross @ np.linalg.solve(gram, cross.T)
    for s in range(2):
        got = b.cov[0, s].detach().numpy()  # intention 0, flexibility s
        want = float(flex[s]) * post
        # (a position variance of 100 m^2 against a 0.02 m noise: the Gram matrix's condition
        # number is about 1e8, so float64 agrees to about 1e-8 of the largest entry)
        assert np.abs(got - want).max() < 1e-7 * np.abs(want).max()


def test_more_acceleration_widens_the_far_future_more_than_the_near():
    """The acceleration term's prior variance is ``q t^3 / 3``: doubling ``q`` widens a
    walker's predicted position at 4.8 s ahead several times more than at 0.4 s."""
    var = {}
    for q in (0.1, 0.2):
        p = SIGPPlanner(SIGPConfig(dtype="float64", ped_acceleration=q))
        hist = torch.tensor(np.stack([np.arange(8) * 0.5, np.zeros(8)], -1))[None]
        b = pedestrian_bases(p.crowd.kernel, hist, torch.ones(1, 8, dtype=torch.bool), 0.4, 12,
                             hist[:, -1:] + torch.tensor([[[6.0, 0.0]]], dtype=torch.float64), 0.5,
                             torch.ones(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64))
        var[q] = torch.diagonal(b.cov[0, 0], dim1=-2, dim2=-1).detach().numpy()
    gain = var[0.2] - var[0.1]
    assert (gain > 0).all()
    assert gain[-6] > 5 * gain[0]  # 2.4 s ahead against 0.4 s
    assert math.isfinite(float(gain.sum()))


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_acceleration_names_the_field(bad):
    with pytest.raises(ValueError, match="ped_acceleration"):
        SIGPConfig(ped_acceleration=bad)


KERNEL_FIELDS = [("ped_noise_scale", "raw_noise_scale", "noise_scale", 0.037, 0.05),
                 ("ped_acceleration", "raw_acceleration", "acceleration", 0.137, 0.25)]


@pytest.mark.parametrize("field,raw,value,learned,given", KERNEL_FIELDS)
def test_checkpoint_writes_the_learned_kernel_value_and_loads_it(tmp_path, field, raw, value, learned, given):
    """Both crowd-kernel fields (tracking noise, random acceleration): the saved config
    holds the learned value, loading restores it, ``load_crowd_model`` on another robot
    side keeps it and a given value replaces it."""
    p = SIGPPlanner(SIGPConfig(dtype="float64"))
    with torch.no_grad():
        getattr(p.crowd.kernel, raw).copy_(inv_softplus(torch.tensor(learned, dtype=torch.float64)))
    path = save_planner(p, tmp_path / "k.pt")
    assert read_checkpoint(path)["config"][field] == pytest.approx(learned, rel=1e-9)
    q = load_planner(path)
    assert getattr(q.config, field) == pytest.approx(learned, rel=1e-9)
    assert float(getattr(q.crowd.kernel, value)()) == pytest.approx(learned, rel=1e-9)
    c = load_crowd_model(path, config=SIGPConfig(dtype="float64", max_speed=0.8))
    assert float(getattr(c.crowd.kernel, value)()) == pytest.approx(learned, rel=1e-9)
    g = load_crowd_model(path, config=SIGPConfig(dtype="float64"), **{field: given})
    assert getattr(g.config, field) == given
    assert float(getattr(g.crowd.kernel, value)()) == pytest.approx(given, rel=1e-6)


def test_a_checkpoint_without_the_field_gets_its_kernels_acceleration(tmp_path):
    p = SIGPPlanner(SIGPConfig(dtype="float64"))
    with torch.no_grad():
        p.crowd.kernel.raw_acceleration.copy_(inv_softplus(torch.tensor(0.083, dtype=torch.float64)))
    raw = torch.load(save_planner(p, tmp_path / "old.pt"), weights_only=True)
    del raw["config"]["ped_acceleration"]  # as written before the field existed
    del raw["config"]["ped_noise_scale"]  # (and before the noise field: both are filled)
    torch.save(raw, tmp_path / "old2.pt")
    q = load_planner(tmp_path / "old2.pt")
    assert q.config.ped_acceleration == pytest.approx(0.083, rel=1e-9)
    assert float(q.crowd.kernel.acceleration()) == pytest.approx(0.083, rel=1e-9)
    assert q.config.ped_noise_scale == pytest.approx(float(p.crowd.kernel.noise_scale()), rel=1e-9)


@pytest.mark.parametrize("field,raw", [(f[0], f[1]) for f in KERNEL_FIELDS])
def test_shipped_checkpoints_config_agrees_with_their_kernel(field, raw):
    for name in ("default.pt", "zara1.pt"):
        data = read_checkpoint(ROOT / "checkpoints" / name)
        value = float(torch.nn.functional.softplus(data["state_dict"]["crowd.kernel." + raw].double()))
        assert data["config"][field] == pytest.approx(value, rel=1e-12)


def test_untrained_fan_and_training_recipe_keep_the_measured_acceleration():
    assert UNTRAINED_ACCELERATION == 0.1
    fan = untrained_planner(SIGPConfig(ped_acceleration=0.4))
    assert float(fan.crowd.kernel.acceleration()) == pytest.approx(0.1, rel=1e-6)
    for name in ("base.yaml", "tiny.yaml"):
        cfg = yaml.safe_load((ROOT / "configs" / "train" / name).read_text())
        assert cfg["model"]["planner"]["init_args"]["config"]["ped_acceleration"] == 0.1
