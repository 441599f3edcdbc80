"""The batched ``sigp evaluate`` path (sorted batches, compacted crowds, shared
densities) against an independent per-window loop built from the library's
own likelihood functions (``learn.joint_terms`` / ``joint_log_likelihood`` /
``crowd_posterior``, one window at a time, always with the dummy ego slot)."""
from collections import OrderedDict

import pytest
import torch

from sigp_torch import evaluate as ev
from sigp_torch.checkpoint import load_planner
from sigp_torch.learn import crowd_posterior, intent_ranking, joint_log_likelihood, joint_terms, split_ego

METRICS = ("ade", "fde", "min_ade", "min_fde")


@pytest.fixture(scope="module")
def setup():
    torch.set_num_threads(1)
    planner = load_planner(None)
    # eth: sparse, about half the windows without an ego; zara1: mixed crowd sizes
    windows = (ev.load_windows(None, "eth", 8, 12, 12, stride=4)
               + ev.load_windows(None, "zara1", 8, 12, 12, stride=12))
    return planner, ev.untrained_planner(planner.config), windows


def _reference_window(planner, w, obs_len=8, top=20, interaction=True):
    """Metrics of one window, written out from the library functions."""
    batch = ev.collate_focal([w])
    cfg = planner.config
    positions = batch["positions"].to(cfg.torch_dtype)
    ego_index, has_ego = ev.choose_ego(batch["complete"], batch["agent_mask"])
    pos, msk, am = ev.with_dummy_slot(positions, batch["mask"], batch["agent_mask"])
    ego, crowd, cmask, _ = split_ego(pos, msk, am, ego_index)
    m_r = min(cfg.robot_history, obs_len)
    with torch.no_grad():
        terms = joint_terms(planner, ego[:, obs_len - m_r:obs_len], ego[:, -1], crowd[:, :, :obs_len],
                            cmask[:, :, :obs_len], has_robot=has_ego, interaction=interaction)
        out = {}
        for name, t in (("interaction", terms), ("no_interaction", ev.no_interaction(terms))):
            loglik, count = joint_log_likelihood(t, ego[:, obs_len:], crowd[:, :, obs_len:], cmask[:, :, obs_len:])
            lp, mu = intent_ranking(crowd_posterior(t)[:, 0], t.peds.mean[:, 0], planner.raw_ped_flex.shape[0])
            err = torch.sqrt(((mu[0] - crowd[0, 0, obs_len:]) ** 2).sum(-1))  # shape: (I, T)
            order = torch.argsort(lp[0], descending=True)
            best, tops = int(order[0]), order[:top]
            out[name] = {"ade": float(err[best].mean()), "fde": float(err[best, -1]),
                         "min_ade": float(err[tops].mean(-1).min()), "min_fde": float(err[tops, -1].min()),
                         "loglik": float(loglik[0]), "count": float(count[0]), "has_ego": float(has_ego[0])}
    return out


def _reference_table(planner, heur, windows):
    per = OrderedDict()
    for w in windows:
        r = _reference_window(planner, w)
        u = _reference_window(heur, w)["interaction"]
        for model, met in ((ev.LEARNED, r["interaction"]), (ev.NO_INTERACTION, r["no_interaction"]),
                           (ev.UNTRAINED, u)):
            d = per.setdefault(model, OrderedDict()).setdefault(w.scene, {"n": 0})
            d["n"] += 1
            for k, v in met.items():
                d[k] = d.get(k, 0.0) + v
    table = {}
    for model, scenes in per.items():
        table[model] = {sc: {"windows": d["n"], **{k: d[k] / d["n"] for k in METRICS},
                             "nll": -d["loglik"] / d["count"], "ego_share": d["has_ego"] / d["n"]}
                        for sc, d in scenes.items()}
    return table


def test_batched_evaluation_equals_a_per_window_loop(setup):
    planner, heur, windows = setup
    assert len(windows) >= 150
    no_ego = sum(1 for w in windows if not bool(w.complete[1:].any()))
    assert 10 <= no_ego < len(windows)  # both kinds of batch are exercised
    assert len({w.num_agents for w in windows}) > 5
    ref = _reference_table(planner, heur, windows)
    got = ev.evaluate_windows(windows, planner, 8, batch_size=16, progress=False, untrained=heur)
    for model, scenes in ref.items():
        for sc, row in scenes.items():
            for k, v in row.items():
                assert got[model][sc][k] == pytest.approx(v, rel=1e-5, abs=1e-5), (model, sc, k)
    # constant velocity, from the windows themselves
    for sc in ("eth", "zara1"):
        errs = []
        for w in (w for w in windows if w.scene == sc):
            p = w.positions[0].double()
            pred = p[7] + torch.arange(1, 13, dtype=torch.float64).view(-1, 1) * (p[7] - p[6])
            errs.append(torch.linalg.norm(pred - p[8:], dim=-1).mean())
        assert got[ev.CV][sc]["ade"] == pytest.approx(float(torch.stack(errs).mean()), rel=1e-9)


def test_results_do_not_depend_on_the_batch_size(setup):
    planner, heur, windows = setup
    sub = windows[::3]
    a = ev.evaluate_windows(sub, planner, 8, batch_size=1, progress=False, untrained=heur)
    b = ev.evaluate_windows(sub, planner, 8, batch_size=64, progress=False, untrained=heur)
    for model, scenes in a.items():
        for sc, row in scenes.items():
            for k, v in row.items():
                assert b[model][sc][k] == pytest.approx(v, rel=1e-5, abs=1e-6), (model, sc, k)


def test_one_joint_terms_call_per_planner_and_batch(setup, monkeypatch):
    planner, heur, windows = setup
    calls = []
    real = ev.joint_terms

    def counting(p, *args, **kwargs):
        calls.append(args[2].shape[:2])  # crowd history (B, n)
        return real(p, *args, **kwargs)

    monkeypatch.setattr(ev, "joint_terms", counting)
    ev.evaluate_windows(windows[:40], planner, 8, batch_size=40, progress=False, untrained=heur)
    # one batch of 40 windows per planner; the crowd is cut to the batch's largest observed crowd
    assert len(calls) == 2 and all(c[0] == 40 for c in calls)
    seen = max(int(w.mask[:, :8].any(-1).sum()) for w in windows[:40])
    assert calls[0][1] <= seen  # the ego left the crowd; no dummy slot unless a window lacks an ego


def test_shared_densities_equal_the_library_likelihood(setup):
    planner, _, windows = setup
    batch = ev.collate_focal(windows[:24])
    ego, crowd, cmask, has_ego = ev.focal_split(batch, 8, planner.config.torch_dtype)
    with torch.no_grad():
        terms = joint_terms(planner, ego[:, 6:8], ego[:, -1], crowd[:, :, :8], cmask[:, :, :8], has_robot=has_ego)
        lams = [terms.log_lambda, torch.zeros_like(terms.log_lambda[:, :1])]
        got, count = ev.joint_log_likelihoods(terms, lams, ego[:, 8:], crowd[:, :, 8:], cmask[:, :, 8:])
        for lam, g in zip(lams, got):
            t = terms._replace(log_lambda=lam.expand_as(terms.log_lambda))
            want, want_count = joint_log_likelihood(t, ego[:, 8:], crowd[:, :, 8:], cmask[:, :, 8:])
            assert torch.allclose(g, want, rtol=1e-5, atol=1e-4)
            assert torch.equal(count, want_count)


def test_batch_order_puts_windows_with_an_ego_first_and_groups_crowd_sizes(setup):
    _, _, windows = setup
    order = ev.batch_order(windows, 8)
    assert sorted(order) == list(range(len(windows)))
    has = [bool(windows[i].complete[1:].any()) for i in order]
    assert has == sorted(has, reverse=True)
    sizes = [int(windows[i].mask[:, :8].any(-1).sum()) for i, h in zip(order, has) if h]
    assert sizes == sorted(sizes)


def test_keep_freed_memory_is_harmless(setup):
    planner, heur, windows = setup
    sub = windows[:20]
    before = ev.evaluate_windows(sub, planner, 8, progress=False, untrained=heur)
    assert isinstance(ev.keep_freed_memory(), bool)
    assert ev.evaluate_windows(sub, planner, 8, progress=False, untrained=heur) == before
