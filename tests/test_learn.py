"""Tests of the learned parts: proposer, joint likelihood, checkpoints, evaluation."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
import torch
from torch.distributions import MultivariateNormal

from sigp_torch import HeuristicProposer, SIGPConfig, SIGPPlanner
from sigp_torch.checkpoint import load_planner, planner_to_dict, read_checkpoint, save_planner
from sigp_torch.evaluate import (choose_ego, constant_velocity, displacement_metrics, evaluate_windows,
                                 intent_ranking, markdown_table)
from sigp_torch.learn import (JointNLL, LearnedProposer, bases_log_density, crowd_marginal_log_density, crowd_posterior,
                              fan_intents, gaussian_log_density, joint_log_likelihood, joint_terms,
                              split_ego)

ROOT = Path(__file__).resolve().parents[1]


def tiny_config(**kw) -> SIGPConfig:
    base = dict(dtype="float64", horizon=3, history=4, robot_history=2, max_speed=1.5,
                robot_speeds=(0.5, 1.0), robot_laterals=(-0.5, 0.5), robot_flex_scales=(0.5, 1.0),
                ped_flex_scales=(0.5, 2.0), pointwise_method="exact", robot_radius=0.3, ped_radius=0.3,
                safety_margin=0.1)
    base.update(kw)
    return SIGPConfig(**base)


def tiny_planner(seed: int = 0, **kw) -> SIGPPlanner:
    torch.manual_seed(seed)
    cfg = tiny_config(**kw)
    prop = LearnedProposer(2, hidden=8, history=4, social=True, social_hidden=4).double()
    with torch.no_grad():
        for p in prop.parameters():
            p.normal_(0.0, 0.3)
    return SIGPPlanner(cfg, proposer=prop)


def tiny_window(seed: int = 1):
    """Ego + 3 crowd members (one with a missing future step and a missing
    history step, one close to the ego) + 1 padding slot; 4 + 3 steps."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(7, dtype=torch.float64) * 0.4
    pos = torch.zeros(1, 5, 7, 2, dtype=torch.float64)
    pos[0, 0, :, 0] = t * 1.0
    pos[0, 1, :, 0] = 2.5 - t * 0.9
    pos[0, 1, :, 1] = 0.3 + 0.05 * t
    pos[0, 2, :, 0] = 1.0 + 0.1 * t
    pos[0, 2, :, 1] = 2.0 - t * 0.8
    pos[0, 3, :, 0] = 0.2 + t * 1.1
    pos[0, 3, :, 1] = -0.5
    pos = pos + 0.02 * torch.randn(pos.shape, generator=g, dtype=torch.float64)
    mask = torch.ones(1, 5, 7, dtype=torch.bool)
    mask[0, 2, 5] = False
    mask[0, 1, 0] = False
    mask[0, 4] = False
    pos[0, 4] = 0.0
    agent_mask = torch.tensor([[True, True, True, True, False]])
    return pos, mask, agent_mask


def brute_force_loglik(terms, pos, mask, obs_len: int) -> float:
    """log of sum over ALL joint bases (l, k_1..k_n) of alpha * prod densities, over sum of alpha."""
    r, p, lam, valid = terms.robot, terms.peds, terms.log_lambda, terms.valid
    big_l = r.log_w.shape[-1]
    k = p.log_w.shape[-1]
    crowd = [i for i in range(valid.shape[-1]) if bool(valid[0, i])]

    def dens(mean, cov, y, m):
        idx = torch.nonzero(m).flatten()
        if idx.numel() == 0:
            return 0.0
        c = cov[idx][:, idx]
        return float(sum(MultivariateNormal(mean[idx, d], c).log_prob(y[idx, d]) for d in range(2)))

    y_r = pos[0, 0, obs_len:]
    d_r = [dens(r.mean[0, l], r.cov[0, l], y_r, torch.ones(y_r.shape[0], dtype=torch.bool)) for l in range(big_l)]
    # crowd index i -> window index i + 1 (the ego is 0)
    d_p = {(i, ki): dens(p.mean[0, i, ki], p.cov[0, i, ki], pos[0, i + 1, obs_len:], mask[0, i + 1, obs_len:])
           for i in crowd for ki in range(k)}
    lw_r = r.log_w[0].tolist()
    lw_p = p.log_w[0].tolist()
    lam_l = lam[0].tolist()
    num = 0.0
    z = 0.0
    import itertools

    for l in range(big_l):
        for ks in itertools.product(range(k), repeat=len(crowd)):
            la = lw_r[l]
            d = d_r[l]
            for i, ki in zip(crowd, ks):
                la += lw_p[i][ki] + lam_l[l][i][ki]
                d += d_p[(i, ki)]
            z += math.exp(la)
            num += math.exp(la + d)
    return math.log(num / z)


# ------------------------------------------------------------------ likelihood


def test_loss_equals_brute_force_mixture_likelihood():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    with torch.no_grad():
        out = JointNLL(planner)(pos, mask, am, 4)
    terms = out["terms"]
    assert terms.valid.tolist() == [[True, True, True, False]]
    assert float(terms.log_lambda.abs().max()) > 1e-3  # the interaction is active
    ref = brute_force_loglik(terms, pos, mask, 4)
    assert float(out["loglik"][0]) == pytest.approx(ref, abs=1e-7)
    # 3 ego steps + 2 + 3 + 3 observed crowd future steps
    assert float(out["count"][0]) == 11.0
    assert float(out["nll"]) == pytest.approx(-ref / 11.0, abs=1e-8)


def test_loss_uses_the_planners_log_lambda():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    nll = JointNLL(planner)
    terms = nll.terms(pos, mask, am, 4)[0]
    # training scores the planner's objective: beta log Lambda
    ref = planner.config.interaction_weight * planner.log_lambda(terms.robot, terms.peds)
    v = terms.valid.unsqueeze(-2).unsqueeze(-1)
    assert torch.allclose(terms.log_lambda * v, ref * v, atol=1e-12)


def test_gradients_reach_every_learnable_parameter():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    out = JointNLL(planner)(pos, mask, am, 4)
    out["nll"].backward()
    names = [n for n, p in planner.named_parameters() if p.requires_grad]
    assert any(n.startswith("crowd.proposer.social_net") for n in names)
    missing = [n for n, p in planner.named_parameters() if p.grad is None or not bool((p.grad != 0).any())]
    assert not missing, f"no gradient reaches {missing}"


def test_gradients_reach_parameters_from_a_fresh_proposer():
    """A freshly initialised proposer (output layer ~0) still passes gradients to its trunk."""
    torch.manual_seed(0)
    planner = SIGPPlanner(tiny_config(), proposer=LearnedProposer(2, hidden=8, history=4).double())
    pos, mask, am = tiny_window()
    JointNLL(planner)(pos, mask, am, 4)["nll"].backward()
    for n, p in planner.proposer.named_parameters():
        assert p.grad is not None and bool((p.grad != 0).any()), n


def test_gaussian_log_density_marginalises_missing_steps():
    torch.manual_seed(0)
    a = torch.randn(5, 5, dtype=torch.float64)
    cov = a @ a.T + 0.5 * torch.eye(5, dtype=torch.float64)
    mean = torch.randn(5, 2, dtype=torch.float64)
    y = torch.randn(5, 2, dtype=torch.float64)
    m = torch.tensor([True, False, True, True, False])
    idx = torch.nonzero(m).flatten()
    ref = sum(MultivariateNormal(mean[idx, d], cov[idx][:, idx]).log_prob(y[idx, d]) for d in range(2))
    assert float(gaussian_log_density(mean, cov, y, m)) == pytest.approx(float(ref), abs=1e-8)
    full = sum(MultivariateNormal(mean[:, d], cov).log_prob(y[:, d]) for d in range(2))
    assert float(gaussian_log_density(mean, cov, y)) == pytest.approx(float(full), abs=1e-8)
    assert float(gaussian_log_density(mean, cov, y, torch.zeros(5, dtype=torch.bool))) == 0.0


def test_bases_log_density_shares_one_factorisation_per_intention():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    terms = JointNLL(planner).terms(pos, mask, am, 4)[0]
    peds = terms.peds
    y = pos[:, 1:, 4:]
    m = mask[:, 1:, 4:]
    fast = bases_log_density(peds, planner.ped_flex(), y, m)
    slow = gaussian_log_density(peds.mean, peds.cov, y.unsqueeze(-3), m.unsqueeze(-2))
    assert torch.allclose(fast, slow, atol=1e-8)
    assert torch.allclose(bases_log_density(peds, None, y, m), slow)


def test_without_neighbours_the_loss_is_the_egos_own_mixture():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    pos, mask, am = pos[:, :1], mask[:, :1], am[:, :1]
    pos = torch.cat((pos, torch.zeros_like(pos)), 1)
    mask = torch.cat((mask, torch.zeros_like(mask)), 1)
    am = torch.cat((am, torch.zeros_like(am)), 1)
    with torch.no_grad():
        out = JointNLL(planner)(pos, mask, am, 4)
    r = out["terms"].robot
    dens = gaussian_log_density(r.mean, r.cov, pos[:, 0, 4:].unsqueeze(-3))
    assert float(out["loglik"][0]) == pytest.approx(float(torch.logsumexp(r.log_w + dens, -1)[0]), abs=1e-9)
    assert float(out["count"][0]) == 3.0


def test_crowd_posterior_is_normalised_and_reduces_to_weights_without_interaction():
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    nll = JointNLL(planner)
    with torch.no_grad():
        terms = nll.terms(pos, mask, am, 4)[0]
        post = crowd_posterior(terms)
        off = crowd_posterior(nll.terms(pos, mask, am, 4, interaction=False)[0])
    v = terms.valid[0]
    assert torch.allclose(torch.logsumexp(post[0, v], -1), torch.zeros(int(v.sum()), dtype=post.dtype), atol=1e-10)
    assert torch.allclose(off[0, v], terms.peds.log_w[0, v], atol=1e-10)
    assert not torch.allclose(post[0, v], terms.peds.log_w[0, v], atol=1e-4)


def test_crowd_marginal_density_matches_brute_force():
    """log p(y_i | obs) = log of the joint mixture summed over everybody else's future."""
    planner = tiny_planner()
    pos, mask, am = tiny_window()
    nll = JointNLL(planner)
    with torch.no_grad():
        terms, _, crowd_f, crowd_m, _ = nll.terms(pos, mask, am, 4)
        got = crowd_marginal_log_density(terms, crowd_f, crowd_m)[0, 0]
    r, p, lam = terms.robot, terms.peds, terms.log_lambda
    crowd = [i for i in range(3)]
    import itertools

    k = p.log_w.shape[-1]
    d0 = [sum(float(MultivariateNormal(p.mean[0, 0, kk, :, c], p.cov[0, 0, kk]).log_prob(pos[0, 1, 4:, c]))
              for c in range(2)) for kk in range(k)]
    lw_r, lw_p, lam_l = r.log_w[0].tolist(), p.log_w[0].tolist(), lam[0].tolist()
    num = 0.0
    z = 0.0
    for l in range(len(lw_r)):
        for ks in itertools.product(range(k), repeat=len(crowd)):
            la = lw_r[l] + sum(lw_p[i][kk] + lam_l[l][i][kk] for i, kk in zip(crowd, ks))
            z += math.exp(la)
            num += math.exp(la + d0[ks[0]])
    assert float(got) == pytest.approx(math.log(num / z), abs=1e-7)


def test_split_ego_removes_the_ego_from_the_crowd():
    pos = torch.arange(2 * 4 * 3 * 2, dtype=torch.float64).reshape(2, 4, 3, 2)
    mask = torch.ones(2, 4, 3, dtype=torch.bool)
    am = torch.tensor([[True, True, True, False], [True, True, True, True]])
    ego, crowd, cmask, idx = split_ego(pos, mask, am, torch.tensor([0, 2]))
    assert torch.equal(ego[0], pos[0, 0]) and torch.equal(ego[1], pos[1, 2])
    assert idx.tolist() == [[1, 2, 3], [0, 1, 3]]
    assert cmask[0, 2].sum() == 0  # padding stays masked
    assert torch.equal(crowd[1, 1], pos[1, 1])


# -------------------------------------------------------------------- proposer


@pytest.mark.parametrize("speed_normalised", [False, True])
def test_fresh_proposer_is_the_heuristic_fan(speed_normalised):
    torch.manual_seed(0)
    prop = LearnedProposer(20, hidden=16, speed_normalised=speed_normalised).double()
    with torch.no_grad():
        prop.head.weight.zero_()
    heur = HeuristicProposer(torch.tensor(fan_intents(), dtype=torch.float64))
    hist = torch.randn(3, 4, 8, 2, dtype=torch.float64).cumsum(-2) * 0.4
    mask = torch.ones(3, 4, 8, dtype=torch.bool)
    cur = hist[..., -1, :]
    end = cur + torch.randn(3, 4, 2, dtype=torch.float64) * 3.0
    g1, lp1 = prop(hist, mask, cur, end)
    g2, _ = heur(hist, mask, cur, end)
    assert torch.allclose(g1, g2, atol=1e-9)
    assert torch.allclose(lp1, torch.full_like(lp1, -math.log(20)))


@pytest.mark.parametrize("speed_normalised", [False, True])
def test_proposer_is_invariant_to_rotation_and_translation(speed_normalised):
    torch.manual_seed(1)
    prop = LearnedProposer(6, hidden=16, speed_normalised=speed_normalised).double()
    with torch.no_grad():
        for p in prop.parameters():
            p.normal_(0.0, 0.2)
    hist = torch.randn(2, 5, 8, 2, dtype=torch.float64).cumsum(-2) * 0.4
    mask = torch.rand(2, 5, 8) > 0.2
    mask[..., -1] = True
    cur = hist[..., -1, :]
    end = cur + torch.randn(2, 5, 2, dtype=torch.float64) * 3.0
    ang = 0.7
    rot = torch.tensor([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]], dtype=torch.float64)
    shift = torch.tensor([3.0, -2.0], dtype=torch.float64)

    def tf(x):
        return x @ rot.T + shift

    g1, lp1 = prop(hist, mask, cur, end)
    g2, lp2 = prop(tf(hist), mask, tf(cur), tf(end))
    assert torch.allclose(tf(g1), g2, atol=1e-9)
    assert torch.allclose(lp1, lp2, atol=1e-9)


def test_speed_normalised_proposer_scales_with_the_walker():
    """Without neighbours and far above the speed floor, a walker c times faster
    (history and endpoint stretched by c about the current position) gets goals
    stretched by c (up to the floor's effect)."""
    torch.manual_seed(4)
    prop = LearnedProposer(5, hidden=16, social=False, speed_normalised=True).double()
    with torch.no_grad():
        for p in prop.parameters():
            p.normal_(0.0, 0.2)
    t = torch.arange(8, dtype=torch.float64)
    hist = torch.stack((t * 4.0, 0.05 * t * t), -1).view(1, 1, 8, 2)
    mask = torch.ones(1, 1, 8, dtype=torch.bool)
    cur = hist[..., -1, :]
    end = cur + torch.tensor([48.0, 1.0], dtype=torch.float64)
    g1, lp1 = prop(hist, mask, cur, end)
    c = 1.7
    g2, lp2 = prop(cur.unsqueeze(-2) + c * (hist - cur.unsqueeze(-2)), mask, cur, cur + c * (end - cur))
    want = cur.unsqueeze(-2) + c * (g1 - cur.unsqueeze(-2))
    assert float((want - g2).norm(dim=-1).max()) < 0.005 * float((want - cur.unsqueeze(-2)).norm(dim=-1).min())
    assert torch.allclose(lp1, lp2, atol=0.05)


def test_proposer_neighbours_change_the_proposals_only_when_social():
    torch.manual_seed(2)
    hist = torch.randn(1, 3, 8, 2, dtype=torch.float64).cumsum(-2) * 0.3
    mask = torch.ones(1, 3, 8, dtype=torch.bool)
    cur = hist[..., -1, :]
    end = cur + 2.0
    for social in (True, False):
        prop = LearnedProposer(4, hidden=8, social=social).double()
        with torch.no_grad():
            for p in prop.parameters():
                p.normal_(0.0, 0.3)
        g_all, _ = prop(hist, mask, cur, end)
        m2 = mask.clone()
        m2[0, 2] = False
        g_less, _ = prop(hist, m2, cur, end)
        changed = not torch.allclose(g_all[0, 0], g_less[0, 0])
        assert changed == social


# ------------------------------------------------------------------ checkpoints


def test_checkpoint_roundtrip_is_plain_tensors(tmp_path):
    planner = tiny_planner(dtype="float32", pointwise_method="table")
    planner.float()
    with torch.no_grad():
        planner.raw_ped_flex.add_(0.3)
        planner.ped_kernel.raw_acceleration.add_(0.2)
    path = save_planner(planner, tmp_path / "p.pt", {"split": "test"})
    data = torch.load(path, map_location="cpu", weights_only=True)  # never a pickled module
    assert data["proposer"]["name"] == "learned"
    assert all(isinstance(v, torch.Tensor) for v in data["state_dict"].values())
    assert data["meta"] == {"split": "test"}
    loaded = load_planner(path)
    assert isinstance(loaded.proposer, LearnedProposer)
    assert torch.allclose(loaded.ped_flex(), planner.ped_flex())
    assert list(loaded.config.ped_flex_scales) == pytest.approx(planner.ped_flex().tolist())
    pos, mask, am = tiny_window()
    with torch.no_grad():
        a = JointNLL(planner)(pos.float(), mask, am, 4)["loglik"]
        b = JointNLL(loaded)(pos.float(), mask, am, 4)["loglik"]
    assert torch.allclose(a, b)
    changed = load_planner(path, max_speed=1.0)
    assert changed.config.max_speed == 1.0
    assert torch.allclose(changed.ped_kernel.acceleration(), planner.ped_kernel.acceleration())


def test_heuristic_planner_checkpoint(tmp_path):
    planner = SIGPPlanner(SIGPConfig())
    path = save_planner(planner, tmp_path / "h.pt")
    loaded = load_planner(path)
    assert isinstance(loaded.proposer, HeuristicProposer)
    assert planner_to_dict(loaded)["config"] == planner_to_dict(planner)["config"]


def test_not_a_checkpoint(tmp_path):
    p = tmp_path / "x.pt"
    torch.save({"a": torch.zeros(1)}, p)
    with pytest.raises(ValueError, match="not a sigp-torch planner checkpoint"):
        read_checkpoint(p)


SHIPPED = ["default", "eth_ucy_all", "eth", "hotel", "univ", "zara1", "zara2", "sim_crowdnav_pp"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoints_load(name):
    path = ROOT / "checkpoints" / f"{name}.pt"
    if not path.is_file():
        pytest.skip(f"{path} not trained yet")
    assert path.stat().st_size < 1_000_000
    data = torch.load(path, map_location="cpu", weights_only=True)
    if name == "sim_crowdnav_pp":  # simulated people only (configs/train/sim_crowdnav_pp.yaml), no ETH/UCY
        assert data["meta"]["split"] in (None, "None") and data["meta"]["data_dirs"] == ["cnpp3000"]
        assert all(f.startswith("cnpp_tracks/cnpp3000/") for f in data["meta"]["train_files"])
    else:
        assert data["meta"]["split"] == ("all" if name in ("default", "eth_ucy_all") else name)
    if name == "default":  # every dataset whose terms allow it, listed; never SDD (CC BY-NC-SA)
        assert data["meta"]["data_dirs"] == ["gc", "hermes", "citr", "pets2009"]
        files = data["meta"]["train_files"] + data["meta"]["val_files"]
        assert any(f.startswith("multisite/gc/") for f in files) and not any("sdd" in f for f in files)
    planner = load_planner(path)
    assert isinstance(planner.proposer, LearnedProposer)
    assert planner.proposer.num_intents == 20


def test_load_planner_none_is_the_shipped_default():
    path = ROOT / "checkpoints" / "default.pt"
    if not path.is_file():
        pytest.skip("default checkpoint not trained yet")
    planner = load_planner(None)
    ref = load_planner(path)
    for (n1, a), (n2, b) in zip(planner.state_dict().items(), ref.state_dict().items()):
        assert n1 == n2 and torch.equal(a, b)


# ------------------------------------------------------------------- evaluation


def test_displacement_metrics_and_constant_velocity():
    truth = torch.zeros(1, 3, 2)
    truth[0, :, 0] = torch.tensor([1.0, 2.0, 3.0])
    means = torch.stack((truth[0] + torch.tensor([0.0, 1.0]), truth[0] + torch.tensor([0.0, 0.5]),
                         truth[0] * 0.0)).unsqueeze(0)
    lp = torch.log(torch.tensor([[0.5, 0.3, 0.2]]))
    met = displacement_metrics(means, lp, truth, top=2)
    assert float(met["ade"]) == pytest.approx(1.0) and float(met["fde"]) == pytest.approx(1.0)
    assert float(met["min_ade"]) == pytest.approx(0.5) and float(met["min_fde"]) == pytest.approx(0.5)
    met3 = displacement_metrics(means, lp, truth, top=3)
    assert float(met3["min_ade"]) == pytest.approx(0.5)
    obs = torch.tensor([[0.0, 0.0], [1.0, 0.5]])
    assert constant_velocity(obs, 2).tolist() == [[2.0, 1.0], [3.0, 1.5]]


def test_intent_ranking_sums_over_flexibility():
    lp = torch.log(torch.tensor([[0.1, 0.2, 0.3, 0.4]]))
    means = torch.arange(4.0).view(1, 4, 1, 1).expand(1, 4, 2, 2)
    lpi, mu = intent_ranking(lp, means, 2)
    assert torch.allclose(lpi.exp(), torch.tensor([[0.3, 0.7]]))
    assert mu[0, :, 0, 0].tolist() == [0.0, 2.0]


def test_choose_ego_is_the_first_complete_neighbour_never_the_focal():
    complete = torch.tensor([[True, False, True, True], [True, False, False, False]])
    am = torch.tensor([[True, True, True, True], [True, True, True, False]])
    idx, has = choose_ego(complete, am)
    assert idx.tolist() == [2, 4] and has.tolist() == [True, False]


def _window_list(n_agents: int = 4, n_windows: int = 3):
    from sigp_torch.data import Recording, focal_windows

    frames, peds, xy = [], [], []
    for a in range(n_agents):
        for f in range(24):
            frames.append(f * 10)
            peds.append(a)
            xy.append((0.4 * f * (1 if a % 2 else -1) + a, 0.8 * a + 0.02 * f * a))
    rec = Recording.from_arrays(frames, peds, xy, path="synthetic_scene.txt")
    ds = focal_windows(rec, 8, 12)
    return [ds[i] for i in range(min(len(ds), n_windows * n_agents))]


def test_evaluate_windows_reports_all_models():
    torch.manual_seed(0)
    planner = SIGPPlanner(SIGPConfig(max_speed=2.0, ped_flex_scales=(0.5, 2.0)), proposer=LearnedProposer(20)).eval()
    windows = _window_list()
    res = evaluate_windows(windows, planner, 8, batch_size=5, progress=False)
    assert list(res) == ["sIGP learned", "sIGP learned, no interaction", "sIGP untrained (fan of 20)",
                         "constant velocity"]
    for model, rows in res.items():
        assert set(rows) == {"synthetic_scene", "average"}
        r = rows["average"]
        assert r["windows"] == len(windows)
        assert r["min_ade"] <= r["ade"] + 1e-9 and r["min_fde"] <= r["fde"] + 1e-9
        assert ("nll" in r) == (model != "constant velocity")
    # straight lines at constant speed: constant velocity is exact
    assert res["constant velocity"]["average"]["ade"] < 1e-5
    table = markdown_table(res)
    assert table.count("\n") == 1 + 2 * 4


def test_sigp_evaluate_cli(tmp_path, capsys):
    from sigp_torch.cli import build_parser

    torch.manual_seed(0)
    planner = SIGPPlanner(SIGPConfig(max_speed=2.0, ped_flex_scales=(0.5, 2.0)), proposer=LearnedProposer(20))
    ckpt = save_planner(planner, tmp_path / "m.pt")
    data = tmp_path / "data"
    data.mkdir()
    lines = []
    for a in range(3):
        for f in range(22):
            lines.append(f"{f * 10}\t{a}\t{0.4 * f + a * 0.1:.3f}\t{1.0 * a + 0.01 * f:.3f}")
    (data / "crowds_zara01.txt").write_text("\n".join(lines) + "\n")
    parser = build_parser()  # sigp's parser (sigp evaluate is defined in sigp_torch.cli.evaluate)
    args = parser.parse_args(["evaluate", "--checkpoint", str(ckpt), "--data", str(data), "--json", "--no-progress",
                              "--plot", str(tmp_path / "plots"), "--plot-count", "2"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["results"]["sIGP learned"]) == {"zara1", "average"}
    assert len(list((tmp_path / "plots").glob("*.png"))) == 2
    args = parser.parse_args(["evaluate", "--checkpoint", str(ckpt), "--data", str(data), "--no-progress",
                              "--no-baselines"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "| sIGP learned | zara1 |" in text and "constant velocity" not in text
    args = parser.parse_args(["evaluate", "--checkpoint", str(ckpt), "--no-progress"])
    assert args.func(args) == 2


def test_sigp_evaluate_split_option(tmp_path, capsys):
    from sigp_torch.cli import build_parser

    torch.manual_seed(0)
    planner = SIGPPlanner(SIGPConfig(max_speed=2.0, ped_flex_scales=(0.5, 2.0)), proposer=LearnedProposer(20))
    ckpt = save_planner(planner, tmp_path / "m.pt")
    parser = build_parser()  # sigp's parser (sigp evaluate is defined in sigp_torch.cli.evaluate)
    args = parser.parse_args(["evaluate", "--checkpoint", str(ckpt), "--split", "eth", "--stride", "25", "--json",
                              "--no-progress"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["results"]["constant velocity"]
    assert set(rows) == {"eth", "average"} and rows["eth"]["windows"] > 0
