"""TrackBuffer: tracker messages at any rate -> the planner's histories (checked against numpy.interp)."""
import numpy as np
import pytest
import torch

from sigp_torch import SIGPConfig, SIGPPlanner
from sigp_torch.tracks import TrackBuffer


def _path(pid, t):
    t = np.asarray(t, float)
    return np.stack([0.3 * pid + 1.1 * t + 0.2 * np.sin(2 * t + pid), -2.0 * pid + 0.4 * np.cos(1.3 * t)], -1)


# id -> (first, last) observed time
SPANS = {"a": (0.0, 6.0), "b": (2.0, 6.0), 7: (0.0, 4.5)}


def _feed(buf, times):
    log = {pid: [] for pid in SPANS}
    for t in times:
        ids = [pid for pid, (lo, hi) in SPANS.items() if lo - 1e-9 <= t <= hi + 1e-9]
        k = {"a": 0, "b": 1, 7: 2}
        pos = np.stack([_path(k[p], t) for p in ids]) if ids else np.zeros((0, 2))
        buf.update(float(t), ids, pos)
        for p, xy in zip(ids, pos):
            log[p].append((t, xy))
    return log


def _by_hand(log, now, dt, m, max_gap):
    """The expected history: numpy.interp between the observations around each query time."""
    q = now - (m - 1 - np.arange(m)) * dt
    out = {}
    for pid, obs in log.items():
        if not obs:
            continue
        ts = np.array([o[0] for o in obs])
        xy = np.stack([o[1] for o in obs])
        vals = np.zeros((m, 2))
        ok = np.zeros(m, bool)
        for j, qt in enumerate(q):
            hit = np.nonzero(np.abs(ts - qt) <= 1e-9)[0]
            if hit.size:
                vals[j], ok[j] = xy[hit[0]], True
                continue
            if qt < ts[0] or qt > ts[-1]:
                continue
            i = np.searchsorted(ts, qt)
            if ts[i] - ts[i - 1] > max_gap:
                continue
            vals[j] = [np.interp(qt, ts, xy[:, 0]), np.interp(qt, ts, xy[:, 1])]
            ok[j] = True
        if ok.any():
            out[pid] = (vals, ok)
    return out


def _check(buf, log, now):
    hist, mask, ids = buf.scene(now)
    want = _by_hand(log, now, buf.dt, buf.history, buf.max_gap)
    assert sorted(map(str, ids)) == sorted(map(str, want))
    for i, pid in enumerate(ids):
        vals, ok = want[pid]
        assert np.array_equal(mask[i].numpy(), ok), pid
        np.testing.assert_allclose(hist[i].numpy()[ok], vals[ok], rtol=0, atol=1e-12)
        assert bool((hist[i][~mask[i]] == 0).all())
    return hist, mask, ids


def test_10hz_input_gives_the_histories_of_resampling_by_hand():
    buf = TrackBuffer(dt=0.4, history=8)
    log = _feed(buf, np.round(np.arange(0, 6.0001, 0.1), 10))
    for now in (6.0, 5.85, 6.3):
        _check(buf, log, now)
    with pytest.raises(ValueError, match="more than max_gap"):
        buf.scene(3.3)
    early = TrackBuffer(dt=0.4, history=8)
    _check(early, _feed(early, np.round(np.arange(0, 3.30001, 0.1), 10)), 3.3)
    hist, mask, ids = buf.scene()
    assert hist.shape == (3, 8, 2) and ids == ["a", 7, "b"]  # order of first appearance
    # the planner's step: a's full history equals its path at the query times
    np.testing.assert_allclose(hist[0].numpy(), _path(0, 6.0 - 0.4 * np.arange(7, -1, -1)), atol=1e-12)


def test_irregular_input_gives_the_histories_of_resampling_by_hand():
    rng = np.random.default_rng(4)
    times = np.cumsum(rng.uniform(0.03, 0.35, size=40))
    buf = TrackBuffer(dt=0.4, history=8, max_gap=0.5)
    log = _feed(buf, times)
    for now in (times[-1], times[-1] - 0.17, times[-1] + 0.3):
        _check(buf, log, now)


def test_ids_that_vanish_become_masked_then_dropped():
    buf = TrackBuffer(dt=0.4, history=8)
    log = _feed(buf, np.round(np.arange(0, 6.0001, 0.1), 10))
    hist, mask, ids = _check(buf, log, 6.0)
    m7 = mask[ids.index(7)]
    q = 6.0 - 0.4 * np.arange(7, -1, -1)
    assert np.array_equal(m7.numpy(), q <= 4.5 + 1e-9)  # seen until 4.5 s, masked after
    for t in np.round(np.arange(6.1, 8.0, 0.1), 10):
        buf.update(float(t), ["a"], _path(0, [t]))
    _, _, ids = buf.scene()
    assert 7 not in ids and "b" in ids  # 7 left the window; b still has observations in it
    assert 7 not in buf._times  # forgotten (memory proportional to the window)


def test_a_gap_longer_than_max_gap_is_not_interpolated():
    buf = TrackBuffer(dt=0.4, history=3, max_gap=0.5)
    buf.update(0.0, [1], [[0.0, 0.0]])
    buf.update(1.0, [1], [[1.0, 0.0]])
    hist, mask, _ = buf.scene(1.0)  # query 0.2, 0.6, 1.0: 0.2 and 0.6 fall in a 1 s gap
    assert mask.tolist() == [[False, False, True]]
    buf = TrackBuffer(dt=0.4, history=3, max_gap=1.5)
    buf.update(0.0, [1], [[0.0, 0.0]])
    buf.update(1.0, [1], [[1.0, 0.0]])
    hist, mask, _ = buf.scene(1.0)
    assert mask.tolist() == [[True, True, True]]
    np.testing.assert_allclose(hist[0, :, 0].numpy(), [0.2, 0.6, 1.0])


@pytest.mark.parametrize("t, ids, pos, needle", [
    (1.0, [1], [[0.0, 0.0]], "repeats the previous"),
    (0.5, [1], [[0.0, 0.0]], "is before the previous"),
    (float("nan"), [1], [[0.0, 0.0]], "finite number"),
    (2.0, [1, 1], [[0.0, 0.0], [1.0, 1.0]], "id 1 appears twice"),
    (2.0, [1], [[float("inf"), 0.0]], "id 1 at t=2.0 is not finite"),
    (2.0, [1, 2], [[0.0, 0.0]], "shape \\(2, 2\\)"),
])
def test_bad_updates_are_refused_and_leave_the_buffer_unchanged(t, ids, pos, needle):
    buf = TrackBuffer()
    buf.update(1.0, [1], [[0.0, 0.0]])
    before = buf.scene()
    with pytest.raises(ValueError, match=needle) as err:
        buf.update(t, ids, pos)
    assert "\n" not in str(err.value)
    after = buf.scene()
    assert torch.equal(before[0], after[0]) and before[2] == after[2] and buf.last_time == 1.0


def test_bad_constructor_arguments():
    for kw, needle in (({"dt": 0}, "dt"), ({"history": 0}, "history"), ({"max_gap": -1.0}, "max_gap")):
        with pytest.raises(ValueError, match=needle):
            TrackBuffer(**kw)


def test_the_planner_takes_the_buffers_scene():
    cfg = SIGPConfig()
    buf = TrackBuffer(dt=cfg.dt, history=cfg.history)
    _feed(buf, np.round(np.arange(0, 6.0001, 0.1), 10))
    hist, mask, ids = buf.scene()
    planner = SIGPPlanner(cfg)
    out = planner.plan(torch.tensor([[0.0, -4.4], [0.0, -4.0]]), torch.tensor([0.0, 4.0]), hist, mask)
    assert out.ped_bases.shape == (len(ids),) and bool(torch.isfinite(out.velocity).all())
    empty = TrackBuffer().scene()
    assert empty[0].shape == (0, 8, 2) and empty[1].shape == (0, 8) and empty[2] == []


def test_radii_follow_their_ids_to_the_planner():
    """``update(..., radii)`` keeps each id's latest radius; ``radius(ids, default)`` gives
    them in ``scene``'s order (the default for an id never reported with one), and a
    forgotten id's radius goes with it; the planner takes them as ``peds_radius``."""
    cfg = SIGPConfig()
    buf = TrackBuffer(dt=cfg.dt, history=cfg.history)
    buf.update(0.0, ["a", "b"], [[1.0, 2.0], [3.0, 1.0]], radii=[0.25, 0.4])
    buf.update(0.4, ["a", "b", "c"], [[1.2, 2.0], [3.0, 1.4], [0.0, 5.0]])  # no radii in this message
    buf.update(0.8, ["b"], [[3.0, 1.8]], radii=[0.45])
    hist, mask, ids = buf.scene()
    assert ids == ["a", "b", "c"]
    assert buf.radius(ids, default=0.3).tolist() == [0.25, 0.45, 0.3]
    out = SIGPPlanner(cfg).plan(torch.tensor([[0.0, 0.0]]), torch.tensor([0.0, 6.0]), hist, mask,
                                peds_radius=buf.radius(ids, cfg.ped_radius))
    assert bool(torch.isfinite(out.velocity).all())
    buf.update(20.0, ["d"], [[0.0, 0.0]], radii=[0.2])  # a, b and c are forgotten
    assert buf.scene()[2] == ["d"] and buf.radius(["d", "b"], 0.3).tolist() == [0.2, 0.3]


@pytest.mark.parametrize("radii, needle", [
    ([0.3, float("nan")], "radius of id 2 at t=2.0 is nan"),
    ([0.3, -0.1], "radius of id 2 at t=2.0 is -0.1"),
    ([0.3], r"radii must have shape \(2,\)"),
])
def test_bad_radii_are_refused_and_leave_the_buffer_unchanged(radii, needle):
    buf = TrackBuffer()
    buf.update(1.0, [1], [[0.0, 0.0]], radii=[0.35])
    with pytest.raises(ValueError, match=needle) as err:
        buf.update(2.0, [1, 2], [[0.1, 0.0], [1.0, 1.0]], radii=radii)
    assert "\n" not in str(err.value)
    assert buf.last_time == 1.0 and buf.scene()[2] == [1] and buf.radius([1], 0.3).tolist() == [0.35]
