"""``sigp evaluate --by-step``: each future step's most likely error and the NLL
of the true position at that step alone, against scipy (the mixture of 2-D
Gaussians written out), the library's masked Gaussian density (one observed
step) and the whole-window ADE/FDE of the same run."""
import json
import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from sigp_torch import evaluate as ev
from sigp_torch.checkpoint import load_planner
from sigp_torch.cli import main
from sigp_torch.learn import bases_log_density, crowd_posterior, joint_terms, split_ego


def test_step_metrics_equal_a_scipy_mixture_and_a_numpy_ranking():
    g = torch.Generator().manual_seed(3)
    b, i, s, t = 3, 4, 2, 5
    k = i * s
    log_post = torch.log_softmax(torch.randn(b, k, generator=g, dtype=torch.float64), -1)
    means = torch.randn(b, k, t, 2, generator=g, dtype=torch.float64)
    means = means.reshape(b, i, s, t, 2)[:, :, :1].expand(b, i, s, t, 2).reshape(b, k, t, 2)  # scales share a mean
    var = 0.05 + torch.rand(b, k, t, generator=g, dtype=torch.float64)
    truth = torch.randn(b, t, 2, generator=g, dtype=torch.float64)
    out = ev.step_metrics(log_post, means, var, truth, s)
    w = np.exp(log_post.numpy())
    for bi in range(b):
        per_intent = w[bi].reshape(i, s).sum(-1)
        best = int(np.argmax(per_intent))
        for ti in range(t):
            dens = sum(w[bi, kk] * multivariate_normal(means[bi, kk, ti].numpy(), var[bi, kk, ti].item() * np.eye(2))
                       .pdf(truth[bi, ti].numpy()) for kk in range(k))
            assert out["step_nll"][bi, ti].item() == pytest.approx(-math.log(dens), rel=1e-10, abs=1e-12)
            err = np.linalg.norm(means[bi, best * s, ti].numpy() - truth[bi, ti].numpy())
            assert out["step_error"][bi, ti].item() == pytest.approx(err, rel=1e-12)


@pytest.fixture(scope="module")
def run():
    torch.set_num_threads(1)
    planner = load_planner(None)
    windows = ev.load_windows(None, "zara1", 8, 12, 12, stride=40)
    res = ev.evaluate_windows(windows, planner, 8, progress=False, by_step=True)
    return planner, windows, res


def test_step_errors_average_to_ade_and_end_at_fde(run):
    _, _, res = run
    for model in (ev.LEARNED, ev.NO_INTERACTION, ev.UNTRAINED, ev.CV):
        row = res[model]["zara1"]
        assert len(row["step_error"]) == 12
        assert np.mean(row["step_error"]) == pytest.approx(row["ade"], rel=1e-6)  # float32 planner
        assert row["step_error"][-1] == pytest.approx(row["fde"], rel=1e-6)
        assert res[model]["average"]["step_error"] == pytest.approx(row["step_error"], rel=1e-12)
    assert "step_nll" not in res[ev.CV]["zara1"]  # constant velocity has no density


def test_step_nll_equals_the_masked_gaussian_density_of_each_window(run):
    """Reference: one window at a time, the library's full-covariance density
    (``bases_log_density``, Cholesky of the step's 1x1 block) of the focal
    agent's true position at one step, mixed over ``crowd_posterior``."""
    planner, windows, res = run
    cfg = planner.config
    total = torch.zeros(12, dtype=torch.float64)
    for w in windows:
        batch = ev.collate_focal([w])
        positions = batch["positions"].to(cfg.torch_dtype)
        ego_index, has_ego = ev.choose_ego(batch["complete"], batch["agent_mask"])
        pos, msk, am = ev.with_dummy_slot(positions, batch["mask"], batch["agent_mask"])
        ego, crowd, cmask, _ = split_ego(pos, msk, am, ego_index)
        m_r = min(cfg.robot_history, 8)
        with torch.no_grad():
            terms = joint_terms(planner, ego[:, 8 - m_r:8], ego[:, -1], crowd[:, :, :8], cmask[:, :, :8],
                                has_robot=has_ego)
            post = crowd_posterior(terms)[:, 0]
            truth = crowd[:, 0, 8:]
            focal = terms.peds._replace(mean=terms.peds.mean[:, 0], cov=terms.peds.cov[:, 0])
            for t in range(12):
                one = torch.zeros(1, 12, dtype=torch.bool)
                one[:, t] = True
                lp = bases_log_density(focal, terms.ped_flex, truth, one)  # shape: (1, K)
                total[t] += -torch.logsumexp(post + lp, -1).double().item()
    ref = (total / len(windows)).tolist()
    assert res[ev.LEARNED]["zara1"]["step_nll"] == pytest.approx(ref, rel=2e-4, abs=2e-4)


def test_without_by_step_the_results_have_no_step_metrics():
    planner = load_planner(None)
    windows = ev.load_windows(None, "zara1", 8, 12, 12, stride=80)
    res = ev.evaluate_windows(windows, planner, 8, progress=False)
    assert all(k not in r for rows in res.values() for r in rows.values() for k in ev.STEP_METRICS)


def test_cli_by_step_prints_the_horizon_table_and_json_lists(capsys):
    args = ["evaluate", "--split", "zara1", "--stride", "80", "--no-progress", "--by-step"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "By horizon" in out and "| 1.6 s |" in out and "NLL of the position (nats)" in out
    assert main(args + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    row = data["results"][ev.LEARNED]["average"]
    assert len(row["step_nll"]) == 12 and all(math.isfinite(v) for v in row["step_nll"])


def test_checkpoint_none_scores_the_navigation_defaults_crowd_model(capsys):
    from sigp_torch.config import SIGPConfig

    shipped = load_planner(None)
    heur = ev.heuristic_planner(shipped.config)
    assert heur.config.part("crowd") == SIGPConfig().part("crowd")
    assert heur.config.part("robot") == shipped.config.part("robot")  # the ego stays a pedestrian
    assert main(["evaluate", "--checkpoint", "none", "--split", "zara1", "--stride", "80", "--no-progress",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["train_overlap"] is None  # nothing trained: no overlap warning
    assert list(data["results"])[:2] == [ev.HEURISTIC, ev.HEURISTIC + ", no interaction"]
    # its no-interaction NLL is that of the heuristic crowd model alone: independent of the ego
    nav = ev.heuristic_planner(SIGPConfig())  # the navigation robot as the ego
    windows = ev.load_windows(None, "zara1", 8, 12, 12, stride=80)
    a = ev.evaluate_windows(windows, heur, 8, progress=False, by_step=True, label=ev.HEURISTIC)
    b = ev.evaluate_windows(windows, nav, 8, progress=False, by_step=True, label=ev.HEURISTIC)
    key = ev.HEURISTIC + ", no interaction"
    assert a[key]["zara1"]["step_nll"] == pytest.approx(b[key]["zara1"]["step_nll"], rel=1e-5)
    assert a[key]["zara1"]["ade"] == pytest.approx(data["results"][key]["zara1"]["ade"], rel=1e-9)
