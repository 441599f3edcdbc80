"""Tests of the ETH/UCY data layer (sigp_torch.data)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sigp_torch import data as D

_ROOT = Path(__file__).resolve().parents[1]
# the shared data folder: inside the checkout or next to it (tests using it skip otherwise)
SHARED = next(
    (c for c in (_ROOT / "shared" / "data" / "eth_ucy", _ROOT.parent / "shared" / "data" / "eth_ucy")
     if c.is_dir()),
    _ROOT / "shared" / "data" / "eth_ucy",
)


def sha1(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- hand-made file

# frame ped x y; step 10, rows deliberately not sorted, mixed tabs/spaces, float ids.
# ped 1: frames 0..50 at (k, 0)            complete track of 6 steps
# ped 2: frames 20..40 at (k, 3)           3 steps (too short for T=4)
# ped 3: frames 0, 10 at (k, 2)            2 steps
# ped 4: frames 0,10,30,40,50 at (k, -1)   5 steps with a gap at 20
SMALL = """\
0.0\t1.0\t0.0\t0.0
0.0\t3.0\t0.0\t2.0
0 4 0 -1
10.0 1.0 1.0 0.0
10.0  3.0  1.0  2.0
10\t4\t1\t-1
20.0\t1.0\t2.0\t0.0
20.0\t2.0\t2.0\t3.0
30.0\t2.0\t3.0\t3.0
30.0\t1.0\t3.0\t0.0
30.0\t4.0\t3.0\t-1.0
40.0\t1.0\t4.0\t0.0
40.0\t2.0\t4.0\t3.0
40.0\t4.0\t4.0\t-1.0
50.0\t1.0\t5.0\t0.0
50.0\t4.0\t5.0\t-1.0

"""


@pytest.fixture
def small_file(tmp_path: Path) -> Path:
    p = tmp_path / "small.txt"
    p.write_text(SMALL)
    return p


def test_load_small(small_file):
    rec = D.load_recording(small_file)
    assert rec.num_rows == 16 and rec.num_peds == 4
    assert rec.frame_range == (0, 50)
    assert rec.frames.dtype == np.int64 and rec.ped_ids.dtype == np.int64
    # sorted by (frame, ped)
    assert rec.frames.tolist() == [0, 0, 0, 10, 10, 10, 20, 20, 30, 30, 30, 40, 40, 40, 50, 50]
    assert rec.ped_ids[:3].tolist() == [1, 3, 4]
    assert rec.ped_ids[8:11].tolist() == [1, 2, 4]  # the file lists 2, 1, 4 at frame 30
    assert rec.line_numbers[8:11].tolist() == [10, 9, 11]
    f, pos = rec.track(4)
    assert f.tolist() == [0, 10, 30, 40, 50]
    np.testing.assert_array_equal(pos, [[0, -1], [1, -1], [3, -1], [4, -1], [5, -1]])
    t = rec.as_tensors()
    assert t["positions"].dtype == torch.float32 and t["positions"].shape == (16, 2)
    # directory loading
    (small_file.parent / "b.txt").write_text("5 7 1.5 2.5\n")
    recs = D.load_recordings(small_file.parent)
    assert [r.name for r in recs] == ["b", "small"]


def _f(*rows):
    return torch.tensor(rows, dtype=torch.float32)


# expected focal windows for obs=2, pred=2 (hand computed, see the file comment):
# order = focal, then neighbours observed at the last observed step (index 1) by
# distance there, then the others by distance at their observed step nearest to index 1.
EXPECTED_FOCAL = [
    dict(
        start=0,
        ped_ids=[1, 4, 3, 2],
        positions=[
            [[0, 0], [1, 0], [2, 0], [3, 0]],
            [[0, -1], [1, -1], [0, 0], [3, -1]],
            [[0, 2], [1, 2], [0, 0], [0, 0]],
            [[0, 0], [0, 0], [2, 3], [3, 3]],
        ],
        mask=[[1, 1, 1, 1], [1, 1, 0, 1], [1, 1, 0, 0], [0, 0, 1, 1]],
    ),
    dict(
        start=10,
        ped_ids=[1, 2, 4, 3],
        positions=[
            [[1, 0], [2, 0], [3, 0], [4, 0]],
            [[0, 0], [2, 3], [3, 3], [4, 3]],
            [[1, -1], [0, 0], [3, -1], [4, -1]],
            [[1, 2], [0, 0], [0, 0], [0, 0]],
        ],
        mask=[[1, 1, 1, 1], [0, 1, 1, 1], [1, 0, 1, 1], [1, 0, 0, 0]],
    ),
    dict(
        start=20,
        ped_ids=[1, 4, 2],
        positions=[
            [[2, 0], [3, 0], [4, 0], [5, 0]],
            [[0, 0], [3, -1], [4, -1], [5, -1]],
            [[2, 3], [3, 3], [4, 3], [0, 0]],
        ],
        mask=[[1, 1, 1, 1], [0, 1, 1, 1], [1, 1, 1, 0]],
    ),
]


def test_focal_windows_small(small_file):
    ds = D.focal_windows(small_file, obs_len=2, pred_len=2)
    s = ds.summary
    assert len(ds) == s.num_windows == 3
    assert s.candidates == 16
    assert s.rejected == {D.REJECT_TOO_SHORT: 5, D.REJECT_GAP: 2, D.REJECT_TRACK_ENDS: 6}
    assert s.agent_slots == 11 and s.complete_agents == 3
    assert s.neighbours_dropped == 0 and s.windows_capped == 0
    assert s.per_recording == {
        "small": {"windows": 3, "candidates": 16, D.REJECT_TOO_SHORT: 5, D.REJECT_GAP: 2,
                  D.REJECT_TRACK_ENDS: 6}
    }
    for w, e in zip(ds, EXPECTED_FOCAL):
        assert w.kind == "focal"
        assert w.start_frame == e["start"]
        assert w.frames.tolist() == [e["start"] + 10 * k for k in range(4)]
        assert w.ped_ids.tolist() == e["ped_ids"]
        assert w.positions.dtype == torch.float32
        torch.testing.assert_close(w.positions, _f(*e["positions"]), rtol=0, atol=0)
        assert w.mask.dtype == torch.bool
        assert w.mask.tolist() == [[bool(v) for v in row] for row in e["mask"]]
        assert w.complete.tolist() == [True] + [False] * (len(e["ped_ids"]) - 1)
        assert w.recording == "small" and w.path == str(small_file) and w.scene == "small"
        assert w.obs_len == 2 and w.pred_len == 2 and w.dt == pytest.approx(0.4)
        assert w.obs.shape == (len(e["ped_ids"]), 2, 2) and w.fut_mask.shape == (len(e["ped_ids"]), 2)
        assert w.last_obs_frame == e["start"] + 10
    assert ds[-1].start_frame == 20
    with pytest.raises(IndexError):
        ds[3]


def test_focal_windows_cap(small_file):
    ds = D.focal_windows(small_file, obs_len=2, pred_len=2, max_neighbours=1)
    s = ds.summary
    assert s.num_windows == 3
    assert s.neighbours_dropped == 5 and s.windows_capped == 3
    assert s.agent_slots == 6 and s.complete_agents == 3
    assert [w.ped_ids.tolist() for w in ds] == [[1, 4], [1, 2], [1, 4]]
    assert "dropped 5" in str(s)
    ds0 = D.focal_windows(small_file, obs_len=2, pred_len=2, max_neighbours=0)
    assert [w.ped_ids.tolist() for w in ds0] == [[1], [1], [1]]
    assert ds0.summary.neighbours_dropped == 8 and ds0.summary.windows_capped == 3
    ds3 = D.focal_windows(small_file, obs_len=2, pred_len=2, max_neighbours=3)
    assert ds3.summary.neighbours_dropped == 0 and ds3.summary.windows_capped == 0


def test_focal_windows_stride(small_file):
    ds = D.focal_windows(small_file, obs_len=2, pred_len=2, stride=2)
    s = ds.summary
    assert [w.start_frame for w in ds] == [0, 20]
    assert s.candidates == 8
    assert s.rejected == {D.REJECT_TOO_SHORT: 3, D.REJECT_GAP: 1, D.REJECT_TRACK_ENDS: 2}


def test_scene_windows_small(small_file):
    ds = D.scene_windows(small_file, obs_len=2, pred_len=2)
    s = ds.summary
    assert s.kind == "scene"
    assert len(ds) == s.num_windows == 3
    assert s.candidates == 6 and s.rejected == {D.REJECT_NO_COMPLETE: 3}
    assert s.agent_slots == 11 and s.complete_agents == 3
    ws = list(ds)
    assert [w.start_frame for w in ws] == [0, 10, 20]
    assert [w.ped_ids.tolist() for w in ws] == [[1, 2, 3, 4], [1, 2, 3, 4], [1, 2, 4]]
    assert [w.complete.tolist() for w in ws] == [[True, False, False, False]] * 2 + [
        [True, False, False]
    ]
    # same agents and tracks as the focal windows, in another order
    for w, e in zip(ws, EXPECTED_FOCAL):
        for j, pid in enumerate(w.ped_ids.tolist()):
            k = e["ped_ids"].index(pid)
            torch.testing.assert_close(w.positions[j], _f(*e["positions"][k]), rtol=0, atol=0)
            assert w.mask[j].tolist() == [bool(v) for v in e["mask"][k]]


def test_collate_small(small_file):
    ds = D.focal_windows(small_file, obs_len=2, pred_len=2)
    b = D.collate_windows(list(ds))
    assert len(b) == 3
    assert b.positions.shape == (3, 4, 4, 2) and b.mask.shape == (3, 4, 4)
    assert b.agent_mask.tolist() == [[True] * 4, [True] * 4, [True, True, True, False]]
    assert b.ped_ids.tolist() == [[1, 4, 3, 2], [1, 2, 4, 3], [1, 4, 2, -1]]
    assert b.complete.tolist() == [[True, False, False, False]] * 2 + [[True, False, False, False]]
    assert b.frames[2].tolist() == [20, 30, 40, 50]
    assert b.start_frames.tolist() == [0, 10, 20]
    assert not b.mask[2, 3].any() and (b.positions[2, 3] == 0).all()
    torch.testing.assert_close(b.positions[0], _f(*EXPECTED_FOCAL[0]["positions"]))
    assert b.obs.shape == (3, 4, 2, 2) and b.fut_mask.shape == (3, 4, 2)
    assert b.scenes == ["small"] * 3 and b.dt.tolist() == pytest.approx([0.4] * 3)
    b6 = D.collate_windows(list(ds), max_agents=6)
    assert b6.positions.shape == (3, 6, 4, 2) and not b6.agent_mask[:, 4:].any()
    with pytest.raises(ValueError):
        D.collate_windows(list(ds), max_agents=3)
    b64 = b.to(torch.float64)
    assert b64.positions.dtype == torch.float64 and b64.mask.dtype == torch.bool
    loader = torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=D.collate_windows)
    shapes = [tuple(x.positions.shape) for x in loader]
    assert shapes == [(2, 4, 4, 2), (1, 3, 4, 2)]


def test_from_arrays_matches_file(small_file):
    rec = D.load_recording(small_file)
    rec2 = D.Recording.from_arrays(rec.frames, rec.ped_ids, rec.positions)
    a = [w.positions for w in D.focal_windows(rec, 2, 2)]
    b = [w.positions for w in D.focal_windows(rec2, 2, 2)]
    assert all(torch.equal(x, y) for x, y in zip(a, b)) and len(a) == len(b) == 3
    with pytest.raises(ValueError, match="line 2"):
        D.Recording.from_arrays([0, 0], [1, 1], [[0, 0], [1, 1]])


# --------------------------------------------------------------------------- malformed input

GOOD = "0\t1\t0.0\t0.0\n10\t1\t1.0\t0.0\n"


@pytest.mark.parametrize(
    "bad, needle",
    [
        ("20\t1\t2.0\n", "4 columns"),
        ("20 1 2.0 0.0 7\n", "4 columns"),
        ("20\t1\tabc\t0.0\n", "not a number"),
        ("x\t1\t2.0\t0.0\n", "not a number"),
        ("20\t1\tnan\t0.0\n", "not finite"),
        ("20\t1\t2.0\t-inf\n", "not finite"),
        ("20\tinf\t2.0\t0.0\n", "not finite"),
        ("20.5\t1\t2.0\t0.0\n", "not an integer"),
        ("20\t1.25\t2.0\t0.0\n", "not an integer"),
        ("0.0\t1.0\t5.0\t5.0\n", "duplicated"),
    ],
)
def test_malformed_rows(tmp_path, bad, needle):
    p = tmp_path / "bad.txt"
    p.write_text(GOOD + bad + "30\t2\t0\t0\n")
    with pytest.raises(ValueError) as exc:
        D.load_recording(p)
    msg = str(exc.value)
    assert str(p) in msg and "line 3" in msg and needle in msg
    with pytest.raises(ValueError, match="line 3"):  # also through the window builders
        D.focal_windows(p)


def test_malformed_other(tmp_path):
    empty = tmp_path / "empty.txt"
    empty.write_text("\n\n")
    with pytest.raises(ValueError, match="no data rows"):
        D.load_recording(empty)
    with pytest.raises(FileNotFoundError):
        D.load_recordings(tmp_path / "missing.txt")
    (tmp_path / "d").mkdir()
    with pytest.raises(ValueError, match="no .txt"):
        D.load_recordings(tmp_path / "d")
    off = tmp_path / "off.txt"
    off.write_text("0 1 0 0\n10 1 1 0\n15 2 0 0\n")
    D.load_recording(off)  # fine as a file, but not on a 10-frame grid
    with pytest.raises(ValueError, match=r"off\.txt, line 3: frame id 15"):
        D.focal_windows(off)
    D.focal_windows(off, 1, 0, frame_step=5)


# --------------------------------------------------------------------------- brute force reference


def reference_windows(rows, obs_len, pred_len, step, stride):
    """Plain-Python focal windows + rejection counts, straight from the definition."""
    t = obs_len + pred_len
    pos = {(f, p): (x, y) for f, p, x, y in rows}
    tracks: dict[int, set[int]] = {}
    for f, p, _, _ in rows:
        tracks.setdefault(p, set()).add(f)
    f0, f1 = min(r[0] for r in rows), max(r[0] for r in rows)
    windows, rejected = [], {D.REJECT_TOO_SHORT: 0, D.REJECT_GAP: 0, D.REJECT_TRACK_ENDS: 0}
    for s in range(f0, f1 + 1, step * stride):
        frames = [s + k * step for k in range(t)]
        for p in sorted(tracks):
            if s not in tracks[p]:
                continue
            if all(f in tracks[p] for f in frames):
                others = [q for q in sorted(tracks) if q != p and any(f in tracks[q] for f in frames)]
                windows.append((s, p, set(others)))
            elif len(tracks[p]) < t:
                rejected[D.REJECT_TOO_SHORT] += 1
            elif all(f in tracks[p] for f in frames if f <= max(tracks[p])):
                rejected[D.REJECT_TRACK_ENDS] += 1
            else:
                rejected[D.REJECT_GAP] += 1
    return windows, rejected, pos


@st.composite
def random_rows(draw):
    n_peds = draw(st.integers(1, 6))
    rows = []
    for p in range(n_peds):
        present = draw(st.lists(st.booleans(), min_size=12, max_size=12))
        for k, on in enumerate(present):
            if on:
                x = draw(st.integers(-20, 20)) / 4
                y = draw(st.integers(-20, 20)) / 4
                rows.append((10 * k + 30, 7 + 3 * p, x, y))
    return rows


@settings(max_examples=60, deadline=None)
@given(rows=random_rows(), obs_len=st.integers(1, 3), pred_len=st.integers(0, 3),
       stride=st.integers(1, 2))
def test_focal_windows_match_reference(rows, obs_len, pred_len, stride):
    if not rows:
        return
    rec = D.Recording.from_arrays([r[0] for r in rows], [r[1] for r in rows],
                                  [(r[2], r[3]) for r in rows])
    ds = D.focal_windows(rec, obs_len, pred_len, stride=stride, dtype=torch.float64)
    ref, rejected, pos = reference_windows(rows, obs_len, pred_len, 10, stride)
    assert ds.summary.rejected == rejected
    assert len(ds) == len(ref) == ds.summary.num_windows
    t = obs_len + pred_len
    for w, (s, p, others) in zip(ds, ref):
        ids = w.ped_ids.tolist()
        assert w.start_frame == s and ids[0] == p and set(ids[1:]) == others
        for j, q in enumerate(ids):
            for k in range(t):
                f = s + 10 * k
                if (f, q) in pos:
                    assert w.mask[j, k] and tuple(w.positions[j, k].tolist()) == pos[(f, q)]
                else:
                    assert not w.mask[j, k] and (w.positions[j, k] == 0).all()
        # neighbours present at the last observed step come first, by distance there
        lo = obs_len - 1
        at = [j for j in range(1, len(ids)) if w.mask[j, lo]]
        assert at == list(range(1, 1 + len(at)))
        d = [float((w.positions[j, lo] - w.positions[0, lo]).norm()) for j in at]
        assert d == sorted(d)
    sw = D.scene_windows(rec, obs_len, pred_len, stride=stride)
    assert sw.summary.complete_agents == len(ref)
    assert sorted({s for s, _, _ in ref}) == [w.start_frame for w in sw]


# --------------------------------------------------------------------------- vendored data

README_COUNTS = {  # file: (rows, peds), from shared/data/README.md section 3
    "biwi_eth": (5492, 360), "biwi_eth_train": (3666, 250), "biwi_eth_val": (1826, 120),
    "biwi_hotel": (6543, 389), "biwi_hotel_train": (4946, 311), "biwi_hotel_val": (1597, 81),
    "crowds_zara01": (5153, 148), "crowds_zara01_train": (4307, 125),
    "crowds_zara01_val": (846, 29),
    "crowds_zara02": (9722, 204), "crowds_zara02_train": (7621, 171),
    "crowds_zara02_val": (2101, 47),
    "crowds_zara03": (5005, 137), "crowds_zara03_train": (3708, 106),
    "crowds_zara03_val": (1297, 33),
    "students001": (21813, 415), "students001_train": (18353, 375),
    "students001_val": (3460, 96),
    "students003": (17953, 434), "students003_train": (15641, 364),
    "students003_val": (2312, 92),
    "uni_examples": (2747, 118), "uni_examples_train": (2266, 96),
    "uni_examples_val": (481, 24),
}
SPLIT_COUNTS = {  # scene: train (rows, peds), val (rows, peds), test (rows, peds)
    "eth": ((56842, 1548), (12094, 402), (5492, 360)),
    "hotel": ((55562, 1487), (12323, 441), (6543, 389)),
    "univ": ((26514, 1059), (8148, 334), (39766, 849)),
    "zara1": ((56201, 1673), (13074, 493), (5153, 148)),
    "zara2": ((52887, 1627), (11819, 475), (9722, 204)),
}


@pytest.fixture(scope="module")
def all_recs():
    recs = D.load_recordings([D.RAW_DIR / "all_data", D.RAW_DIR / "train", D.RAW_DIR / "val"])
    return {r.name: r for r in recs}


def test_vendored_counts(all_recs):
    assert {k: (r.num_rows, r.num_peds) for k, r in all_recs.items()} == README_COUNTS
    for name in D.RECORDINGS:
        full, tr, va = all_recs[name], all_recs[name + "_train"], all_recs[name + "_val"]
        assert tr.frame_range[1] < va.frame_range[0]
        joined = np.concatenate(
            [np.c_[r.frames, r.ped_ids, r.positions] for r in (tr, va)]
        )
        np.testing.assert_array_equal(joined, np.c_[full.frames, full.ped_ids, full.positions])


@pytest.mark.parametrize("scene", list(D.LOO_SCENES))
def test_split_counts(all_recs, scene):
    split = D.loo_split(scene)
    for part, (rows, peds) in zip(D.PARTS, SPLIT_COUNTS[scene]):
        recs = [all_recs[p.stem] for p in split[part]]
        assert sum(r.num_rows for r in recs) == rows
        assert sum(r.num_peds for r in recs) == peds


def test_vendored_raw_matches_shared():
    raw = SHARED / "raw"
    if not raw.is_dir():
        pytest.skip(f"{raw} not present")
    for sub in ("all_data", "train", "val"):
        ours = {p.name: sha1(p) for p in (D.RAW_DIR / sub).glob("*.txt")}
        theirs = {p.name: sha1(p) for p in (raw / sub).glob("*.txt")}
        assert ours == theirs and len(ours) == 8


@pytest.mark.parametrize("scene", list(D.LOO_SCENES))
@pytest.mark.parametrize("part", D.PARTS)
def test_loo_split_matches_shared(scene, part):
    folder = SHARED / scene / part
    if not folder.is_dir():
        pytest.skip(f"{folder} not present")
    ours = {p.name: sha1(p) for p in D.loo_split(scene)[part]}
    theirs = {p.name: sha1(p) for p in folder.iterdir() if p.is_file()}
    assert ours == theirs


def test_all_recordings_split():
    split = D.get_split("all")
    assert [p.name for p in split["train"]] == [f"{r}_train.txt" for r in D.RECORDINGS]
    assert [p.name for p in split["val"]] == [f"{r}_val.txt" for r in D.RECORDINGS]
    assert split["test"] == []
    univ = D.loo_split("univ")
    assert [p.name for p in univ["test"]] == ["students001.txt", "students003.txt"]
    assert "uni_examples_train.txt" in [p.name for p in univ["train"]]
    with pytest.raises(KeyError):
        D.loo_split("zara3")


def test_scene_labels_and_dt():
    assert D.scene_of("biwi_eth_train.txt") == "eth"
    assert D.scene_of("students003") == "univ"
    assert D.scene_of("crowds_zara02_val") == "zara2"
    assert D.time_step("eth") == pytest.approx(0.4)
    assert D.time_step("eth", true_eth_time=True) == pytest.approx(2 / 3)
    assert D.time_step("hotel", true_eth_time=True) == pytest.approx(0.4)


def brute_force_count(rec, t, step=10):
    have = set(zip(rec.frames.tolist(), rec.ped_ids.tolist()))
    return sum(all((f + k * step, p) in have for k in range(t)) for f, p in have)


# obs=8, pred=12 windows of each LOO test part (focal, scene)
EXPECTED_TEST_WINDOWS = {
    "eth": (364, 253),
    "hotel": (1197, 445),
    "univ": (24334, 947),
    "zara1": (2356, 705),
    "zara2": (5910, 998),
}


@pytest.mark.parametrize("scene", list(D.LOO_SCENES))
def test_real_test_windows(all_recs, scene):
    split = D.loo_split(scene)
    recs = [all_recs[p.stem] for p in split["test"]]
    ds = D.focal_windows(recs, 8, 12)
    sw = D.scene_windows(recs, 8, 12)
    s = ds.summary
    s.check()
    assert (len(ds), len(sw)) == EXPECTED_TEST_WINDOWS[scene]
    assert s.num_windows == sum(brute_force_count(r, 20) for r in recs)
    assert s.candidates == sum(r.num_rows for r in recs)  # stride 1: every row starts a candidate
    assert s.rejected[D.REJECT_GAP] == 0  # the README: no track has an internal gap
    assert sw.summary.complete_agents == s.num_windows
    idx = np.linspace(0, len(ds) - 1, 25).astype(int)
    sample = [ds[int(i)] for i in idx]
    for w in sample:
        assert w.mask[0].all() and w.complete[0]
        assert w.mask[1:].any(dim=1).all()  # every listed neighbour is seen at least once
        assert torch.isfinite(w.positions).all()
        assert (w.positions[~w.mask] == 0).all()
        assert w.scene == scene
    b = D.collate_windows(sample)
    assert b.positions.shape[:3] == (25, int(b.agent_mask.sum(1).max()), 20)
