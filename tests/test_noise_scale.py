"""The pedestrians' tracking noise (``SIGPConfig.ped_noise_scale``): the heuristic crowd
model's kernel takes it; the constant-velocity estimate equals a numpy GP posterior
with that noise on the observed positions (float64); old checkpoints get the noise
from their kernel (the round trip through a checkpoint, ``load_crowd_model``'s given
value and the shipped checkpoints: ``test_ped_acceleration.py``, for both kernel
fields); the prediction benchmark's untrained fan and the training recipe keep
the 0.05 m they were measured with; bad values name the field."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.bases import constant_velocity_estimate_hyper, cv_times
from sigp_torch.checkpoint import load_planner, read_checkpoint, save_planner
from sigp_torch.evaluate import UNTRAINED_NOISE_SCALE, untrained_planner
from sigp_torch.kernels import time_kernel
from sigp_torch.numerics import inv_softplus

ROOT = Path(__file__).resolve().parents[1]


def _turn(m: int = 8, dt: float = 0.4, after: float = 0.5) -> np.ndarray:
    """Positions ``(m, 2)`` of a person walking along +x at 1.3 m/s who turned to +y
    ``after`` seconds before the last sample (exact, no noise)."""
    tt = np.arange(m) * dt - (m - 1) * dt + after
    return np.where(tt[:, None] < 0, np.stack([1.3 * tt, 0 * tt], -1), np.stack([0 * tt, 1.3 * tt], -1))


def test_default_and_given_noise_reach_the_kernel():
    assert SIGPConfig().ped_noise_scale == 0.02
    for nz in (0.02, 0.05, 0.013):
        p = SIGPPlanner(SIGPConfig(dtype="float64", ped_noise_scale=nz))
        # (the kernel's raw parameters are made in float32, then cast)
        assert float(p.crowd.kernel.noise_scale().detach()) == pytest.approx(nz, rel=1e-6)
        assert float(p.crowd.kernel.hyper()[3].detach()) == pytest.approx(nz * nz, rel=1e-6)
    # the robot's own kernel is not the crowd's
    assert float(SIGPPlanner(SIGPConfig(ped_noise_scale=0.01)).robot_kernel.noise_scale().detach()) == pytest.approx(0.05)


@pytest.mark.parametrize("nz", [0.02, 0.05])
def test_constant_velocity_estimate_is_the_gp_posterior_with_that_noise(nz):
    p = SIGPPlanner(SIGPConfig(dtype="float64", ped_noise_scale=nz))
    hyper = p.crowd.kernel.hyper().detach()
    pos = _turn()
    m = pos.shape[0]
    cur, end = constant_velocity_estimate_hyper(hyper, torch.tensor(pos).unsqueeze(0),
                                                torch.ones(1, m, dtype=torch.bool), 0.4, 12)
    th, t2 = cv_times(m, 12, 0.4, torch.float64, torch.device("cpu"))
    gram = time_kernel(th, th, hyper).numpy() + nz * nz * np.eye(m)  # noise on the observed positions only
    cross = time_kernel(t2, th, hyper).numpy()
    ref = pos[-1]
    want = cross @ np.linalg.solve(gram, pos - ref) + ref  # (now, horizon) x 2
    got = np.stack([cur[0].numpy(), end[0].numpy()])
    assert np.abs(got - want).max() < 1e-6


def test_smaller_noise_follows_a_turn_sooner():
    """0.5 s after a 90 degree turn the estimate's heading is within 5 degrees of the new
    direction with 0.02 m, more than 15 degrees off with 0.05 m (the previous default)."""
    pos = _turn(after=0.5)
    err = {}
    for nz in (0.02, 0.05):
        p = SIGPPlanner(SIGPConfig(dtype="float64", ped_noise_scale=nz))
        cur, end = constant_velocity_estimate_hyper(p.crowd.kernel.hyper().detach(), torch.tensor(pos).unsqueeze(0),
                                                    torch.ones(1, 8, dtype=torch.bool), 0.4, 12)
        v = (end - cur)[0].numpy()
        err[nz] = abs(math.degrees(math.atan2(v[0], v[1])))  # angle from +y
    assert err[0.02] < 5.0 and err[0.05] > 15.0, err


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_noise_names_the_field(bad):
    with pytest.raises(ValueError, match="ped_noise_scale"):
        SIGPConfig(ped_noise_scale=bad)


def test_a_checkpoint_without_the_field_gets_its_kernels_noise(tmp_path):
    p = SIGPPlanner(SIGPConfig(dtype="float64"))
    with torch.no_grad():
        p.crowd.kernel.raw_noise_scale.copy_(inv_softplus(torch.tensor(0.011, dtype=torch.float64)))
    path = save_planner(p, tmp_path / "old.pt")
    raw = torch.load(path, weights_only=True)
    del raw["config"]["ped_noise_scale"]  # as written before the field existed
    torch.save(raw, tmp_path / "old2.pt")
    q = load_planner(tmp_path / "old2.pt")
    assert q.config.ped_noise_scale == pytest.approx(0.011, rel=1e-9)
    assert float(q.crowd.kernel.noise_scale()) == pytest.approx(0.011, rel=1e-9)


def test_untrained_fan_and_training_recipe_keep_the_measured_noise():
    assert UNTRAINED_NOISE_SCALE == 0.05
    fan = untrained_planner(SIGPConfig())
    assert float(fan.crowd.kernel.noise_scale()) == pytest.approx(0.05)
    for name in ("base.yaml", "tiny.yaml"):
        cfg = yaml.safe_load((ROOT / "configs" / "train" / name).read_text())
        assert cfg["model"]["planner"]["init_args"]["config"]["ped_noise_scale"] == 0.05


def test_a_saved_config_differs_from_the_planners_only_in_the_learned_fields(tmp_path):
    """``LEARNED_CONFIG_FIELDS`` (which ``training.prior_temperature`` ignores when it
    matches a checkpoint to its training configs) lists every field the save rewrites."""
    import dataclasses

    from sigp_torch.checkpoint_format import LEARNED_CONFIG_FIELDS
    cfg = SIGPConfig(dtype="float64", ped_speed_flex=True)
    p = SIGPPlanner(cfg)
    with torch.no_grad():
        for prm in p.parameters():
            prm.add_(0.1)  # every parameter off its initial value
    saved = read_checkpoint(save_planner(p, tmp_path / "x.pt"))["config"]
    mine = dataclasses.asdict(cfg)
    as_lists = json.loads(json.dumps(mine))  # tuples (nested) as the saved lists
    changed = {k for k in mine if k in saved and saved[k] != as_lists[k]}
    assert changed == set(LEARNED_CONFIG_FIELDS)
