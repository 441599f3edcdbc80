"""Loader robustness: values float32 cannot hold, other encodings, huge frame gaps (memory follows the rows)."""
import numpy as np
import pytest
import torch

from sigp_torch import data as D


def test_values_float32_cannot_hold_are_refused_naming_the_line(tmp_path):
    from sigp_torch.data.recordings import Recording, load_recording

    p = tmp_path / "big.txt"
    p.write_text("0 1 1.0 2.0\n10 1 1e39 2.0\n")
    with pytest.raises(ValueError, match=r"big.txt, line 2: x '1e39' is beyond float32's range"):
        load_recording(p)
    with pytest.raises(ValueError, match="line 2: position .* beyond float32's range"):
        Recording.from_arrays([0, 10], [1, 1], [[1.0, 2.0], [1.0, -5e38]])
    p.write_text("0 1 1.0 2.0\n10 1 3e38 2.0\n")  # within range: read
    assert load_recording(p).num_rows == 2


@pytest.mark.parametrize("encoding", ["utf-16", "latin-1"])
def test_files_in_other_encodings_name_the_file_and_line(tmp_path, encoding):
    from sigp_torch.data.recordings import load_recording

    p = tmp_path / "enc.txt"
    text = "0 1 1.0 2.0\n10 1 1.5 2.0\n" + ("# caf\u00e9\n" if encoding == "latin-1" else "")
    p.write_bytes(text.encode(encoding))
    line = 1 if encoding == "utf-16" else 3
    with pytest.raises(ValueError, match=rf"enc.txt, line {line}: not UTF-8 text"):
        load_recording(p)


def _gap_recording(gap_steps: int, seed: int = 0):
    """Two crowds of walkers 10 frame ids apart, the second starting ``gap_steps`` steps after the first ends."""
    rng = np.random.default_rng(seed)
    rows = []
    for part, first in ((0, 0), (1, 40 + gap_steps)):
        for ped in range(6):
            start = first + int(rng.integers(0, 10))
            length = int(rng.integers(5, 30))
            holes = set(rng.choice(length, size=2, replace=False).tolist()) if ped % 3 == 0 else set()
            for k in range(length):
                if k not in holes:
                    rows.append((10 * (start + k), 100 * part + ped, 0.1 * k + ped, 0.05 * k - part))
    arr = np.array(rows)
    return D.Recording.from_arrays(arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2:])


@pytest.mark.parametrize("stride", [1, 3])
@pytest.mark.parametrize("kind", ["focal", "scene"])
def test_a_long_empty_stretch_changes_nothing_but_the_frame_ids(kind, stride):
    make = D.focal_windows if kind == "focal" else D.scene_windows
    base = make(_gap_recording(25), obs_len=4, pred_len=4, stride=stride)  # 25 steps: kept as is
    for gap in (25 + 6 * stride, 25 + 10 ** 6 * stride):  # the same phase modulo the stride
        other = make(_gap_recording(gap), obs_len=4, pred_len=4, stride=stride)
        assert len(other) == len(base) > 0
        assert other.summary.rejected == base.summary.rejected
        assert other.summary.candidates == base.summary.candidates
        shift = 10 * (gap - 25)
        for a, b in zip(base, other):
            assert torch.equal(a.positions, b.positions) and torch.equal(a.mask, b.mask)
            late = a.frames >= 10 * 40
            assert torch.equal(b.frames[late], a.frames[late] + shift)
            assert torch.equal(b.frames[~late], a.frames[~late])


def test_a_huge_frame_gap_does_not_allocate_frames_times_people(tmp_path):
    import tracemalloc

    p = tmp_path / "gap.txt"
    p.write_text("".join(f"{10 * k} {ped} {k * 0.1} {ped}\n" for ped in range(50) for k in range(30))
                 + "".join(f"{10 ** 12 + 10 * k} {ped} {k * 0.1} {ped}\n" for ped in range(50) for k in range(30)))
    tracemalloc.start()
    w = D.focal_windows(D.load_recording(p), obs_len=8, pred_len=12)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(w) == 2 * 50 * (30 - 20 + 1)
    assert peak < 50e6, peak  # the dense grid would need 50 x 1e11 steps
