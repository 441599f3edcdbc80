"""Selection over joint bases (sigp_torch.select) against brute-force
enumeration of every joint basis (itertools.product, float64 numpy).

The brute-force reference scores a joint basis ``(l, k_1..k_n)`` as
``log w_l + sum_i [log w_{k_i} + log Lambda_{l, i, k_i}]
 + sum_{i<j} log Lambda^{pp}_{i, k_i, j, k_j}`` over unmasked pedestrians only.
"""
import itertools

import numpy as np
import pytest
import torch
from scipy.special import logsumexp

import sigp_torch
from sigp_torch.select import coordinate_ascent, enumerate_full

F64 = torch.float64


def random_problem(rng, batch, L, n, K, p_mask=0.3):
    lw_r = rng.normal(0, 1.0, batch + (L,))
    lw_p = rng.normal(0, 1.0, batch + (n, K))
    lam = -rng.exponential(1.0, batch + (L, n, K))
    mask = rng.random(batch + (n,)) > p_mask
    return lw_r, lw_p, lam, mask


def brute_scores(lw_r, lw_p, lam, mask, lam_pp=None):
    """All joint bases of ONE scene: list of (l, ks (full length, -1 masked), score)."""
    L = lw_r.shape[-1]
    n, K = lw_p.shape
    active = [i for i in range(n) if mask[i]]
    out = []
    for l in range(L):
        for combo in itertools.product(range(K), repeat=len(active)):
            ks = [-1] * n
            s = lw_r[l]
            for i, k in zip(active, combo):
                ks[i] = k
                s += lw_p[i, k] + lam[l, i, k]
            if lam_pp is not None:
                for a in range(len(active)):
                    for b in range(a + 1, len(active)):
                        i, j = active[a], active[b]
                        s += lam_pp[i, ks[i], j, ks[j]]
            out.append((l, ks, s))
    return out


def brute_best(rows):
    best = max(rows, key=lambda r: r[2])
    # continuous random inputs: the optimum is unique (check it)
    ties = [r for r in rows if abs(r[2] - best[2]) < 1e-9]
    assert len(ties) == 1
    return best


def symmetric_pp(rng, n, K):
    x = -rng.exponential(1.0, (n, K, n, K))
    return 0.5 * (x + x.transpose(2, 3, 0, 1))


SIZES = [(L, n, K) for L in (1, 2, 4) for n in (0, 1, 2, 3) for K in (1, 2, 3)]


@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_argmax_star_equals_brute_force(rng, batch):
    for L, n, K in SIZES:
        lw_r, lw_p, lam, mask = random_problem(rng, batch, L, n, K)
        r_idx, p_idx, score = sigp_torch.argmax_star(torch.tensor(lw_r), torch.tensor(lw_p),
                                                     torch.tensor(lam), torch.tensor(mask))
        assert r_idx.shape == batch and p_idx.shape == batch + (n,) and score.shape == batch
        assert r_idx.dtype == torch.int64 and p_idx.dtype == torch.int64
        for b in itertools.product(*[range(d) for d in batch]):
            l, ks, s = brute_best(brute_scores(lw_r[b], lw_p[b], lam[b], mask[b]))
            assert int(r_idx[b]) == l
            assert p_idx[b].tolist() == ks  # masked pedestrians: -1
            assert abs(float(score[b]) - s) <= 1e-12 * max(1.0, abs(s))


def test_argmax_star_without_mask_equals_all_observed(rng):
    for L, n, K in SIZES:
        lw_r, lw_p, lam, _ = random_problem(rng, (2,), L, n, K)
        args = (torch.tensor(lw_r), torch.tensor(lw_p), torch.tensor(lam))
        a = sigp_torch.argmax_star(*args)
        b = sigp_torch.argmax_star(*args, torch.ones(2, n, dtype=torch.bool))
        for x, y in zip(a, b):
            assert torch.equal(x, y)


def test_masked_pedestrian_contributes_nothing(rng):
    # Whatever the masked pedestrian's numbers (even huge), the result is that
    # of the scene without it.
    lw_r, lw_p, lam, _ = random_problem(rng, (), 3, 3, 3)
    mask = np.array([True, False, True])
    lw_p2, lam2 = lw_p.copy(), lam.copy()
    lw_p2[1] = 1e6
    lam2[:, 1] = -1e6 * rng.random((3, 3))
    r1, p1, s1 = sigp_torch.argmax_star(torch.tensor(lw_r), torch.tensor(lw_p2), torch.tensor(lam2),
                                        torch.tensor(mask))
    keep = [0, 2]
    r0, p0, s0 = sigp_torch.argmax_star(torch.tensor(lw_r), torch.tensor(lw_p[keep]),
                                        torch.tensor(lam[:, keep]))
    assert int(r1) == int(r0) and p1.tolist() == [int(p0[0]), -1, int(p0[1])]
    assert abs(float(s1) - float(s0)) < 1e-12
    z1, post1 = sigp_torch.logsumexp_star(torch.tensor(lw_r), torch.tensor(lw_p2), torch.tensor(lam2),
                                          torch.tensor(mask))
    z0, post0 = sigp_torch.logsumexp_star(torch.tensor(lw_r), torch.tensor(lw_p[keep]), torch.tensor(lam[:, keep]))
    assert abs(float(z1) - float(z0)) < 1e-12 and torch.allclose(post1, post0, atol=1e-12)


@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_logsumexp_star_equals_brute_force(rng, batch):
    for L, n, K in SIZES:
        lw_r, lw_p, lam, mask = random_problem(rng, batch, L, n, K)
        log_z, log_post = sigp_torch.logsumexp_star(torch.tensor(lw_r), torch.tensor(lw_p),
                                                    torch.tensor(lam), torch.tensor(mask))
        assert log_z.shape == batch and log_post.shape == batch + (L,)
        for b in itertools.product(*[range(d) for d in batch]):
            rows = brute_scores(lw_r[b], lw_p[b], lam[b], mask[b])
            all_s = np.array([r[2] for r in rows])
            ref_z = logsumexp(all_s)
            assert abs(float(log_z[b]) - ref_z) <= 1e-12 * max(1.0, abs(ref_z))
            for l in range(L):
                ref_post = logsumexp([r[2] for r in rows if r[0] == l]) - ref_z
                assert abs(float(log_post[b][l]) - ref_post) <= 1e-11
            assert abs(np.exp(log_post[b].numpy()).sum() - 1.0) < 1e-12


def test_joint_score_equals_brute_force(rng):
    for L, n, K in SIZES:
        if n < 2:
            continue
        lw_r, lw_p, lam, mask = random_problem(rng, (), L, n, K)
        lam_pp = -rng.exponential(1.0, (n, K, n, K))  # deliberately not symmetric: pairs i < j are used
        table = {(r[0], tuple(r[1])): r[2] for r in brute_scores(lw_r, lw_p, lam, mask, lam_pp)}
        keys = list(table)
        pick = [keys[i] for i in rng.integers(0, len(keys), 20)]
        r_idx = torch.tensor([p[0] for p in pick])
        # masked entries carry arbitrary indices: they must be ignored
        p_idx = torch.tensor([[k if k >= 0 else int(rng.integers(-1, K)) for k in p[1]] for p in pick])
        got = sigp_torch.joint_score(torch.tensor(lw_r), torch.tensor(lw_p), torch.tensor(lam), r_idx, p_idx,
                                     torch.tensor(mask), torch.tensor(lam_pp))
        ref = np.array([table[p] for p in pick])
        assert np.allclose(got.numpy(), ref, rtol=0, atol=1e-12)


def test_enumerate_full_with_pedestrian_terms_equals_brute_force(rng):
    for L, n, K in SIZES:
        lw_r, lw_p, lam, mask = random_problem(rng, (), L, n, K)
        for lam_pp in (symmetric_pp(rng, n, K), -rng.exponential(1.0, (n, K, n, K))):
            l, ks, s = brute_best(brute_scores(lw_r, lw_p, lam, mask, lam_pp))
            r_idx, p_idx, score = enumerate_full(torch.tensor(lw_r), torch.tensor(lw_p), torch.tensor(lam),
                                                 torch.tensor(lam_pp), torch.tensor(mask), chunk=7)
            assert int(r_idx) == l and p_idx.tolist() == ks
            assert abs(float(score) - s) <= 1e-12 * max(1.0, abs(s))


def test_coordinate_ascent_is_local_optimum_and_improves_on_star(rng):
    n_improved = 0
    for trial in range(60):
        L, n, K = int(rng.integers(2, 5)), int(rng.integers(2, 5)), int(rng.integers(2, 4))
        lw_r, lw_p, lam, mask = random_problem(rng, (), L, n, K, p_mask=0.2)
        lam_pp = 3.0 * symmetric_pp(rng, n, K)  # strong pedestrian terms: star is often not optimal
        rows = brute_scores(lw_r, lw_p, lam, mask, lam_pp)
        table = {(r[0], tuple(r[1])): r[2] for r in rows}
        t = [torch.tensor(x) for x in (lw_r, lw_p, lam)]
        l0, k0, _ = sigp_torch.argmax_star(*t, torch.tensor(mask))
        star_full = table[(int(l0), tuple(k0.tolist()))]
        l1, k1, s1, sweeps = coordinate_ascent(*t, torch.tensor(lam_pp), l0, k0, torch.tensor(mask))
        key = (int(l1), tuple(k1.tolist()))
        assert key in table  # valid indices, -1 exactly on masked pedestrians
        assert abs(float(s1) - table[key]) <= 1e-12 * max(1.0, abs(table[key]))
        assert float(s1) >= star_full - 1e-12
        assert 1 <= sweeps <= 50
        n_improved += float(s1) > star_full + 1e-9
        # local optimum: no change of one variable (robot or one pedestrian) improves
        for l in range(L):
            assert table[(l, key[1])] <= table[key] + 1e-12
        for i in range(n):
            if not mask[i]:
                continue
            for k in range(K):
                alt = list(key[1])
                alt[i] = k
                assert table[(key[0], tuple(alt))] <= table[key] + 1e-12
        # and never above the global optimum
        assert float(s1) <= max(r[2] for r in rows) + 1e-12
    assert n_improved >= 5  # the test would notice a no-op


@pytest.mark.parametrize("batch", [(), (4,)])
def test_select_sampled_bounded_by_star_and_scores_its_indices(rng, batch):
    gen = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    for L, n, K in SIZES:
        lw_r, lw_p, lam, mask = random_problem(rng, batch, L, n, K)
        t = [torch.tensor(x) for x in (lw_r, lw_p, lam)]
        m = torch.tensor(mask)
        _, _, star = sigp_torch.argmax_star(*t, m)
        r_idx, p_idx, score = sigp_torch.select_sampled(*t, 25, gen, m)
        assert r_idx.shape == batch and p_idx.shape == batch + (n,) and score.shape == batch
        assert (score <= star + 1e-12).all()
        again = sigp_torch.joint_score(*t, r_idx.unsqueeze(-1), p_idx.unsqueeze(-2), m)[..., 0]
        assert torch.allclose(again, score, rtol=0, atol=1e-12)
        assert ((r_idx >= 0) & (r_idx < L)).all()
        assert torch.equal(p_idx < 0, ~m) and (p_idx < K).all()


def test_select_sampled_finds_optimum_with_many_samples(rng):
    # 2 x 2^2 = 8 joint bases, flat-ish weights: every joint basis has sampling
    # probability >= p_min, so 4000 samples miss the optimum with prob <= (1 - p_min)^4000.
    gen = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    for _ in range(20):
        lw_r, lw_p, lam, _ = random_problem(rng, (), 2, 2, 2)
        lw_r *= 0.2
        lw_p *= 0.2
        pr = np.exp(lw_r - logsumexp(lw_r))
        pp = np.exp(lw_p - logsumexp(lw_p, axis=-1, keepdims=True))
        p_min = pr.min() * pp.min(-1).prod()
        assert (1 - p_min) ** 4000 < 1e-12
        t = [torch.tensor(x) for x in (lw_r, lw_p, lam)]
        l, ks, s = brute_best(brute_scores(lw_r, lw_p, lam, np.ones(2, bool)))
        r_idx, p_idx, score = sigp_torch.select_sampled(*t, 4000, gen)
        assert int(r_idx) == l and p_idx.tolist() == ks and abs(float(score) - s) < 1e-12


def test_select_sampled_with_pedestrian_terms_scores_full_objective(rng):
    gen = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    lw_r, lw_p, lam, mask = random_problem(rng, (), 3, 3, 2)
    lam_pp = symmetric_pp(rng, 3, 2)
    table = {(r[0], tuple(r[1])): r[2] for r in brute_scores(lw_r, lw_p, lam, mask, lam_pp)}
    r_idx, p_idx, score = sigp_torch.select_sampled(torch.tensor(lw_r), torch.tensor(lw_p), torch.tensor(lam), 50,
                                                    gen, torch.tensor(mask), torch.tensor(lam_pp))
    assert abs(float(score) - table[(int(r_idx), tuple(p_idx.tolist()))]) < 1e-12
    assert float(score) <= max(table.values()) + 1e-12


def test_select_sampled_rejects_zero_samples():
    z = torch.zeros(2, dtype=F64)
    with pytest.raises(ValueError, match="num_samples"):
        sigp_torch.select_sampled(z, torch.zeros(1, 2, dtype=F64), torch.zeros(2, 1, 2, dtype=F64), 0)


def test_coordinate_ascent_local_optimum_for_asymmetric_pedestrian_terms(rng):
    # joint_score / enumerate_full define the pedestrian-pedestrian term with
    # the i < j blocks of log_lambda_peds, for any tensor. coordinate_ascent
    # must reach a local optimum of that same objective (it promises "no
    # single change raises log alpha"), not of a symmetrised variant.
    for _ in range(30):
        L, n, K = 3, 3, 3
        lw_r, lw_p, lam, mask = random_problem(rng, (), L, n, K, p_mask=0.0)
        lam_pp = -3.0 * rng.exponential(1.0, (n, K, n, K))
        table = {(r[0], tuple(r[1])): r[2] for r in brute_scores(lw_r, lw_p, lam, mask, lam_pp)}
        t = [torch.tensor(x) for x in (lw_r, lw_p, lam)]
        l0, k0, _ = sigp_torch.argmax_star(*t, torch.tensor(mask))
        l1, k1, s1, _ = coordinate_ascent(*t, torch.tensor(lam_pp), l0, k0, torch.tensor(mask))
        key = (int(l1), tuple(k1.tolist()))
        for i in range(n):
            for k in range(K):
                alt = list(key[1])
                alt[i] = k
                assert table[(key[0], tuple(alt))] <= table[key] + 1e-12, (key, i, k)
