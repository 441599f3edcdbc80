"""Selection over joint bases (SIGP.md section 5).

The joint log-weight of robot basis ``l`` and one basis ``k_i`` per pedestrian is

``log alpha = log w_l + sum_i [log w_{k_i} + log Lambda_{l k_i}^{R,i}]
              (+ sum_{i<j} log Lambda_{k_i k_j}^{i,j})``.

* ``argmax_star``: robot-pedestrian terms only; the maximisation factorises
  exactly, cost ``O(L n K)``.
* ``logsumexp_star``: the same factorisation with ``logsumexp``: exact
  log-normaliser and posterior over robot bases (differentiable).
* ``select_full``: with pedestrian-pedestrian terms; exact enumeration when
  ``L K^n`` is small, coordinate ascent from the star solution otherwise.
* ``select_sampled``: the paper's procedure, best of ``N`` sampled joint bases.

Masked pedestrians (``ped_mask`` False) contribute nothing and get index -1.
"""
from typing import Optional, Tuple

import torch


def _masked_terms(log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                  ped_mask: Optional[torch.Tensor]) -> Tuple[torch.Tensor, torch.Tensor]:
    """Per robot basis, per pedestrian, per basis terms ``(..., L, n, K)`` and mask ``(..., n)``."""
    terms = log_w_peds.unsqueeze(-3) + log_lambda  # shape: (..., L, n, K)
    if ped_mask is None:
        mask = torch.ones(terms.shape[:-3] + terms.shape[-2:-1], dtype=torch.bool, device=terms.device)
    else:
        mask = ped_mask
    return terms, mask


def marginal_per_robot(terms: torch.Tensor, ped_mask: torch.Tensor) -> torch.Tensor:
    """``sum_i logsumexp_k terms_lik`` ``(..., L)`` of per robot basis, pedestrian and
    basis terms ``(..., L, n, K)`` (e.g. ``log w_ik + log Lambda_lik``: the pedestrians
    summed out), pedestrians not in ``ped_mask (..., n)`` counting 0."""
    per_ped = torch.logsumexp(terms, -1)  # shape: (..., L, n)
    per_ped = torch.where(ped_mask.unsqueeze(-2), per_ped, torch.zeros_like(per_ped))
    return per_ped.sum(-1)


def star_scores(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                ped_mask: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, torch.Tensor]:
    """Per robot basis, the best ``log alpha`` of the star mixture ``(..., L)``
    (``log w_l + sum_i max_k (log w_ik + log Lambda_lik)``) and the maximising
    pedestrian bases ``(..., L, n)``. Shapes as ``argmax_star``."""
    terms, mask = _masked_terms(log_w_peds, log_lambda, ped_mask)
    best, best_k = terms.max(-1)  # shape: (..., L, n)
    best = torch.where(mask.unsqueeze(-2), best, torch.zeros_like(best))
    return log_w_robot + best.sum(-1), best_k


def star_pick(per_robot: torch.Tensor, best_k: torch.Tensor, ped_mask: Optional[torch.Tensor] = None
              ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The argmax from ``star_scores``: robot_index ``(...)``, ped_index
    ``(..., n)`` (-1 where masked) and score ``(...)``."""
    score, robot_index = per_robot.max(-1)
    idx = robot_index.unsqueeze(-1).unsqueeze(-1).expand(robot_index.shape + (1, best_k.shape[-1]))
    ped_index = torch.gather(best_k, -2, idx).squeeze(-2)  # shape: (..., n)
    if ped_mask is not None:
        ped_index = torch.where(ped_mask, ped_index, torch.full_like(ped_index, -1))
    return robot_index, ped_index, score


def argmax_star(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                ped_mask: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Exact argmax of the star (robot-pedestrian) joint mixture.

    Args:
        log_w_robot: ``(..., L)`` robot basis log-weights.
        log_w_peds: ``(..., n, K)`` pedestrian basis log-weights.
        log_lambda: ``(..., L, n, K)`` robot-pedestrian log-overlaps.
        ped_mask: ``(..., n)`` bool, False for absent pedestrians.

    Returns:
        robot_index ``(...)`` int64, ped_index ``(..., n)`` int64 (-1 where
        masked), score ``(...)`` = ``log alpha`` of the chosen joint basis.
    """
    per_robot, best_k = star_scores(log_w_robot, log_w_peds, log_lambda, ped_mask)
    return star_pick(per_robot, best_k, ped_mask)


def logsumexp_star(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                   ped_mask: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, torch.Tensor]:
    """Exact log-normaliser of the star joint mixture and the robot posterior.

    Returns:
        log_z ``(...)`` = ``log sum_{l, k_1..k_n} alpha``, and
        log_post_robot ``(..., L)`` = ``log p(l | data)``, normalised.
    """
    terms, mask = _masked_terms(log_w_peds, log_lambda, ped_mask)
    per_robot = log_w_robot + marginal_per_robot(terms, mask)  # shape: (..., L)
    log_z = torch.logsumexp(per_robot, -1)
    return log_z, per_robot - log_z.unsqueeze(-1)


def joint_score(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                robot_index: torch.Tensor, ped_index: torch.Tensor,
                ped_mask: Optional[torch.Tensor] = None,
                log_lambda_peds: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``log alpha`` of given joint bases (any number ``N`` of them).

    Args:
        robot_index: ``(..., N)``; ped_index: ``(..., N, n)`` (entries of masked
            pedestrians are ignored).
        log_lambda_peds: optional ``(..., n, K, n, K)`` pedestrian-pedestrian
            log-overlaps (pairs ``i < j`` are used).

    Returns:
        ``(..., N)``.
    """
    n = log_w_peds.shape[-2]
    if ped_mask is None:
        mask = torch.ones(log_w_peds.shape[:-1], dtype=torch.bool, device=log_w_peds.device)
    else:
        mask = ped_mask
    k_safe = ped_index.clamp_min(0)  # shape: (..., N, n)
    score = torch.gather(log_w_robot, -1, robot_index)  # shape: (..., N)
    lw = log_w_peds.unsqueeze(-3).expand(k_safe.shape + (log_w_peds.shape[-1],))
    ped_w = torch.gather(lw, -1, k_safe.unsqueeze(-1)).squeeze(-1)  # shape: (..., N, n)
    lam_rows = torch.gather(log_lambda, -3, robot_index.unsqueeze(-1).unsqueeze(-1).expand(
        robot_index.shape + log_lambda.shape[-2:]))  # shape: (..., N, n, K)
    lam = torch.gather(lam_rows, -1, k_safe.unsqueeze(-1)).squeeze(-1)  # shape: (..., N, n)
    maskn = mask.unsqueeze(-2).to(score.dtype)
    score = score + ((ped_w + lam) * maskn).sum(-1)
    if log_lambda_peds is not None:
        k = log_w_peds.shape[-1]
        for i in range(n):
            for j in range(i + 1, n):
                block = log_lambda_peds[..., i, :, j, :].reshape(log_lambda_peds.shape[:-4] + (k * k,))
                flat = k_safe[..., i] * k + k_safe[..., j]  # shape: (..., N)
                val = torch.gather(block.unsqueeze(-2).expand(flat.shape + (k * k,)), -1,
                                   flat.unsqueeze(-1)).squeeze(-1)
                both = (mask[..., i] & mask[..., j]).unsqueeze(-1).to(score.dtype)
                score = score + val * both
    return score


def select_sampled(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                   num_samples: int, generator: Optional[torch.Generator] = None,
                   ped_mask: Optional[torch.Tensor] = None,
                   log_lambda_peds: Optional[torch.Tensor] = None
                   ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The paper's selection: draw ``num_samples`` joint bases from the
    per-agent weights, keep the one with the highest ``log alpha``.

    Shapes as ``argmax_star`` (single leading batch dims ``...`` allowed).
    """
    if num_samples < 1:
        raise ValueError(f"num_samples must be >= 1, got {num_samples}")
    batch = log_w_robot.shape[:-1]
    n, k = log_w_peds.shape[-2], log_w_peds.shape[-1]
    pr = torch.softmax(log_w_robot, -1).reshape(-1, log_w_robot.shape[-1])
    robot_s = torch.multinomial(pr, num_samples, replacement=True, generator=generator)
    robot_s = robot_s.reshape(batch + (num_samples,))
    if n > 0:
        pp = torch.softmax(log_w_peds, -1).reshape(-1, k)
        ped_s = torch.multinomial(pp, num_samples, replacement=True, generator=generator)  # (B*n, N)
        ped_s = ped_s.reshape(batch + (n, num_samples)).transpose(-1, -2)  # shape: (..., N, n)
    else:
        ped_s = torch.zeros(batch + (num_samples, 0), dtype=torch.long, device=log_w_robot.device)
    scores = joint_score(log_w_robot, log_w_peds, log_lambda, robot_s, ped_s, ped_mask, log_lambda_peds)
    score, best = scores.max(-1)
    robot_index = torch.gather(robot_s, -1, best.unsqueeze(-1)).squeeze(-1)
    ped_index = torch.gather(ped_s, -2, best.unsqueeze(-1).unsqueeze(-1).expand(batch + (1, n))).squeeze(-2)
    if ped_mask is not None:
        ped_index = torch.where(ped_mask, ped_index, torch.full_like(ped_index, -1))
    return robot_index, ped_index, score


def enumerate_full(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                   log_lambda_peds: Optional[torch.Tensor], ped_mask: Optional[torch.Tensor] = None,
                   chunk: int = 1 << 16) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Exact argmax by enumerating all ``L K^n'`` joint bases of ONE scene
    (``n'`` = unmasked pedestrians). Inputs without batch dims."""
    L = log_w_robot.shape[-1]
    n, k = log_w_peds.shape[-2], log_w_peds.shape[-1]
    mask = torch.ones(n, dtype=torch.bool) if ped_mask is None else ped_mask
    active = torch.nonzero(mask).flatten().tolist()
    total = L * (k ** len(active))
    best_score = torch.tensor(float("-inf"), dtype=log_w_robot.dtype)
    best_l = torch.tensor(0)
    best_k = torch.full((n,), -1, dtype=torch.long)
    for start in range(0, total, chunk):
        codes = torch.arange(start, min(total, start + chunk))
        robot_idx = codes % L
        rest = codes // L
        ped_idx = torch.zeros(codes.shape[0], n, dtype=torch.long)
        for a in active:
            ped_idx[:, a] = rest % k
            rest = rest // k
        s = joint_score(log_w_robot, log_w_peds, log_lambda, robot_idx, ped_idx, mask, log_lambda_peds)
        val, arg = s.max(-1)
        if bool(val > best_score):
            best_score = val
            best_l = robot_idx[arg]
            best_k = torch.where(mask, ped_idx[arg], torch.full_like(ped_idx[arg], -1))
    return best_l, best_k, best_score


def coordinate_ascent(log_w_robot: torch.Tensor, log_w_peds: torch.Tensor, log_lambda: torch.Tensor,
                      log_lambda_peds: torch.Tensor, robot_index: torch.Tensor, ped_index: torch.Tensor,
                      ped_mask: Optional[torch.Tensor] = None, max_sweeps: int = 50
                      ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """Improve a joint basis of ONE scene one variable at a time until no
    single change raises ``log alpha`` (a local optimum). Returns the
    indices, the score and the number of sweeps used."""
    n, k = log_w_peds.shape[-2], log_w_peds.shape[-1]
    mask = torch.ones(n, dtype=torch.bool) if ped_mask is None else ped_mask
    l_cur = int(robot_index)
    ks = ped_index.clone().clamp_min(0)
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):
        changed = False
        # robot: all robot-pedestrian terms given the pedestrians' bases
        lam = log_lambda[:, torch.arange(n), ks]  # shape: (L, n)
        cand = log_w_robot + (lam * mask.to(lam.dtype)).sum(-1)
        l_new = int(cand.argmax())
        if l_new != l_cur and bool(cand[l_new] > cand[l_cur]):
            l_cur = l_new
            changed = True
        for i in range(n):
            if not bool(mask[i]):
                continue
            c = log_w_peds[i] + log_lambda[l_cur, i]  # shape: (K,)
            for j in range(n):
                if j != i and bool(mask[j]):
                    # the pair (min, max) as ``joint_score`` reads it
                    if i < j:
                        c = c + log_lambda_peds[i, :, j, ks[j]]
                    else:
                        c = c + log_lambda_peds[j, ks[j], i, :]
            k_new = int(c.argmax())
            if k_new != int(ks[i]) and bool(c[k_new] > c[ks[i]]):
                ks[i] = k_new
                changed = True
        if not changed:
            break
    ks = torch.where(mask, ks, torch.full_like(ks, -1))
    score = joint_score(log_w_robot, log_w_peds, log_lambda, torch.tensor([l_cur]), ks.unsqueeze(0),
                        mask, log_lambda_peds)[0]
    return torch.tensor(l_cur), ks, score, sweeps
