"""Resampling a fine-grained position log at the planner's step times.

A robot's tracker logs people (and the robot) at its own rate; the planner
reads histories ``dt`` apart (``SIGPConfig.dt``). ``resample_history`` turns
the log into the planner's ``(n, m, 2)`` history and ``(n, m)`` mask
(interpolating between measured entries, never inventing unmeasured ones).
``interpolate_track`` samples one person's irregularly timed track at given
times (the rule ``tracks.TrackBuffer`` and ``data.bags`` share).
"""

from __future__ import annotations

from typing import Optional

import numpy as np


def resample_history(
    log: np.ndarray,
    ok: Optional[np.ndarray],
    sim_dt: float,
    now: int,
    dt: float,
    m: int,
    *,
    pad_first: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Resample a fine-grained log at the controller's step times.

    ``log (K, n, 2)`` holds entries at times ``j * sim_dt``, ``ok (K, n)``
    whether entry ``j`` of agent ``i`` was measured (None: all). The ``m``
    query times are ``now * sim_dt - (m - 1 - i) * dt``, ``i = 0 .. m - 1``.

    At a query time between log entries ``j`` and ``j + 1`` (fraction ``a``),
    the value is the linear interpolation when both are measured; otherwise the
    nearer entry (``j`` when ``a <= 0.5``) when that one is measured; else it is
    unmeasured. Query times before 0 are unmeasured, or with ``pad_first``
    take entry 0 (the robot's padding). Unmeasured values are 0.

    Returns ``values (n, m, 2)`` and ``mask (n, m)``.
    """
    log = np.asarray(log, float)
    K, n = log.shape[0], log.shape[1]
    ok = np.ones((K, n), bool) if ok is None else np.asarray(ok, bool)
    t_now = now * sim_dt
    q = t_now - (m - 1 - np.arange(m)) * dt
    u = q / sim_dt
    u = np.where(np.abs(u - np.round(u)) < 1e-6, np.round(u), u)
    before = u < 0
    if pad_first:
        u = np.where(before, 0.0, u)
    uc = np.clip(u, 0.0, now)
    j0 = np.floor(uc).astype(int)
    a = uc - j0
    j1 = np.minimum(j0 + 1, now)
    a = np.where(j1 == j0, 0.0, a)
    v0, v1 = log[j0], log[j1]  # (m, n, 2)
    o0, o1 = ok[j0], ok[j1]  # (m, n)
    lin = (1 - a)[:, None, None] * v0 + a[:, None, None] * v1
    exact = (a == 0)[:, None]
    near_is_0 = (a <= 0.5)[:, None]
    both = o0 & o1
    near_ok = np.where(near_is_0, o0, o1)
    near_val = np.where(near_is_0[..., None], v0, v1)
    mask = np.where(exact, o0, both | near_ok)
    val = np.where((exact | ~both)[..., None], np.where(exact[..., None], v0, near_val), lin)
    if not pad_first:
        mask = mask & ~before[:, None]
    val = np.where(mask[..., None], val, 0.0)
    return np.transpose(val, (1, 0, 2)), mask.T


def interpolate_track(
    times: np.ndarray,
    xy: np.ndarray,
    query: np.ndarray,
    max_gap: float,
    tol: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """One track, observed at strictly increasing ``times`` ``(K,)`` with positions
    ``xy`` ``(K, 2)``, sampled at ``query`` ``(q,)`` (same unit as ``times``).

    A query within ``tol`` of an observation takes it exactly; one between two
    observations at most ``max_gap`` apart is their linear interpolation;
    anything else (before the first, after the last observation, inside a
    longer gap) is not observed: nothing is extrapolated.

    Returns ``values (q, 2)`` (0 where not observed) and ``ok (q,)`` bool.
    """
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(query, dtype=np.float64)
    last = len(t) - 1
    i = np.minimum(np.searchsorted(t, q - tol), last)  # the first observation at or after q - tol
    exact = np.abs(t[i] - q) <= tol
    j = np.searchsorted(t, q)  # t[j - 1] < q <= t[j]
    lo, hi = np.clip(j - 1, 0, last), np.minimum(j, last)
    between = (j > 0) & (j <= last) & (t[hi] - t[lo] <= max_gap)
    ok = exact | between
    lin = np.stack([np.interp(q, t, p[:, 0]), np.interp(q, t, p[:, 1])], -1)
    vals = np.where(exact[:, None], p[i], lin)
    return np.where(ok[:, None], vals, 0.0), ok
