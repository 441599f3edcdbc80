"""Several data folders: ``sigp evaluate --data`` on multisite-style folders,
the data module's extra sources, and the multisite / leave-one-dataset-out configs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sigp_torch import evaluate as ev
from sigp_torch.cli import main as sigp_main  # sigp evaluate (python -m sigp_torch.evaluate runs it)
from sigp_torch.checkpoint import load_planner
from sigp_torch.data import focal_windows, load_recording, load_recordings

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs" / "train"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "multisite"  # beside the repository
DATASETS = ("gc", "hermes", "citr", "pets2009")  # the ones a committed checkpoint may use (not sdd)


def _walkers(path: Path, peds: int = 4, steps: int = 30, sep: str = "\t", seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(1, peds + 1):
        start, vel = rng.uniform(-3, 3, 2), rng.uniform(-1.2, 1.2, 2)
        for f in range(steps):
            x, y = start + 0.4 * f * vel + rng.normal(0, 0.02, 2)
            rows.append((10 * f, p, x, y))
    rows.sort()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{f}{sep}{p}{sep}{x:.3f}{sep}{y:.3f}\n" for f, p, x, y in rows))
    return path


def _tree(root: Path) -> Path:
    """A multisite-like tree: root/<dataset>/<recording>.txt plus non-data files."""
    for i, (d, n) in enumerate((("citr", 5), ("pets2009", 2))):
        for j in range(n):
            _walkers(root / d / f"{d}_{j:02d}.txt", steps=40, seed=10 * i + j)
    (root / "README.md").write_text("not data\n")
    (root / "convert").mkdir()
    (root / "convert" / "tool.py").write_text("print()\n")
    return root


# ------------------------------------------------------------------ loading and sigp evaluate --data


def test_nested_folders_and_separators(tmp_path):
    root = _tree(tmp_path / "multisite")
    recs = load_recordings(root)
    assert [r.path.relative_to(root).as_posix() for r in recs][:2] == ["citr/citr_00.txt", "citr/citr_01.txt"]
    assert len(recs) == 7
    tab = _walkers(tmp_path / "a" / "tab.txt", seed=3)
    for sep in (",", ";", " ", ", "):
        other = _walkers(tmp_path / "b" / "sep.txt", sep=sep, seed=3)
        a, b = load_recording(tab), load_recording(other)
        assert np.array_equal(a.frames, b.frames) and np.array_equal(a.positions, b.positions)


def test_evaluate_data_on_a_nested_folder(tmp_path, capsys):
    root = _tree(tmp_path / "multisite")
    assert sigp_main(["evaluate", "--data", str(root), "--no-baselines", "--no-progress", "--stride", "4"]) == 0
    out = capsys.readouterr().out
    assert "| citr_00 |" in out and "| pets2009_01 |" in out


@pytest.mark.parametrize("kind, needle", [
    ("empty", "holds no .txt files"),
    ("short", "no complete windows"),
    ("grid", "is not on the grid"),
    ("text", "not a number"),
    ("missing", "no such file"),
])
def test_unusable_folders_give_one_line(tmp_path, capsys, kind, needle):
    d = tmp_path / "d"
    d.mkdir()
    if kind == "short":
        _walkers(d / "x.txt", steps=12)
    elif kind == "grid":
        (d / "x.txt").write_text("0 1 0 0\n10 1 1 0\n15 1 2 0\n")
    elif kind == "text":
        (d / "notes.txt").write_text("frame ped x y\n0 1 0 0\n")
    elif kind == "missing":
        d = tmp_path / "nope"
    assert sigp_main(["evaluate", "--data", str(d), "--no-baselines", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sigp evaluate: ") and "\n" not in err and needle in err, err


@pytest.mark.skipif(not SHARED.is_dir(), reason="no shared multisite data")
@pytest.mark.parametrize("name", ["sdd", *DATASETS])
def test_every_multisite_folder_evaluates(name):
    windows = ev.load_windows(str(SHARED / name), None, 8, 12, 12, stride=97)
    assert windows and all(w.dt == pytest.approx(0.4) for w in windows)
    res = ev.evaluate_windows(windows[:12], load_planner(None), 8, baselines=False, progress=False)
    avg = res[ev.LEARNED]["average"]
    assert avg["windows"] == 12 and np.isfinite(avg["ade"]) and np.isfinite(avg["nll"])


# ------------------------------------------------------------------ the data module


def _dm(**kw):
    from training.datamodule import ETHUCYDataModule

    return ETHUCYDataModule(**kw)


def test_temporal_parts_split_every_recording(tmp_path):
    from training.datamodule import temporal_parts

    rec = load_recording(_walkers(tmp_path / "r.txt", steps=50))
    train, val = temporal_parts(rec, 0.2)
    assert train.frames.max() < val.frames.min() and train.num_rows + val.num_rows == rec.num_rows
    assert val.frames.min() == 400 and train.path == rec.path
    assert temporal_parts(rec, 0.0)[1] is None


def test_extra_folders_are_sources(tmp_path):
    root = _tree(tmp_path / "multisite")
    dm = _dm(split=None, data_dirs=["citr", "pets2009"], data_dirs_root=str(root), val_by_file=["citr"],
             max_neighbours=4, max_val_windows=None)
    dm.setup("fit")
    assert dm.train_files == [f"multisite/citr/citr_0{j}.txt" for j in (0, 1, 2, 3)] + \
        ["multisite/pets2009/pets2009_00.txt", "multisite/pets2009/pets2009_01.txt"]
    assert dm.val_files == ["multisite/citr/citr_04.txt", "multisite/pets2009/pets2009_00.txt",
                            "multisite/pets2009/pets2009_01.txt"]
    # the union of the sources' own windows (citr: whole files; pets2009: frames before the cut)
    citr = focal_windows([root / "citr" / f"citr_0{j}.txt" for j in range(4)], 8, 12, max_neighbours=4)
    pets = [r for r in load_recordings(root / "pets2009")]
    cut = [r.frames[r.frames < 0.8 * (r.frames.max() + 10)] for r in pets]
    n_pets = sum(4 * max(0, len(np.unique(c)) - 19) for c in cut)
    assert len(dm.train_set) == len(citr) + n_pets
    meta = dm.provenance()
    assert meta["train_files"] == dm.train_files and meta["data_dirs"] == ["citr", "pets2009"]


def test_window_caps_are_per_source(tmp_path):
    root = _tree(tmp_path / "multisite")
    dm = _dm(split="zara1", data_dirs=["citr", "pets2009"], data_dirs_root=str(root), max_train_windows=30,
             max_val_windows=9)
    dm.setup("fit")
    scenes = [w.scene for w in dm.train_set.windows]
    assert len(scenes) == 30
    assert sum(s.startswith("citr") for s in scenes) == 10 and sum(s.startswith("pets") for s in scenes) == 10
    one = _dm(split="zara1", max_train_windows=30)
    one.setup("fit")
    assert len(one.train_set) == 30  # one source: the cap is the total, as before


def test_noncommercial_folders_are_refused(tmp_path):
    _walkers(tmp_path / "sdd" / "v.txt")
    with pytest.raises(ValueError, match="non-commercial"):
        _dm(split=None, data_dirs=[str(tmp_path / "sdd")]).setup("fit")
    _dm(split=None, data_dirs=[str(tmp_path / "sdd")], allow_noncommercial=True).setup("fit")
    _walkers(tmp_path / "ok" / "w.txt")
    with pytest.raises(ValueError, match="non-commercial"):  # nested inside a folder of datasets
        _dm(split=None, data_dirs=[str(tmp_path)]).setup("fit")
    with pytest.raises(ValueError, match="no data"):
        _dm(split=None)


# ------------------------------------------------------------------ configs and a tiny run


def _cli(files, extra=()):
    from training.cli import SIGPCLI
    from training.datamodule import ETHUCYDataModule
    from training.module import SIGPTrainingModule

    args = [a for f in files for a in ("--config", str(CONFIGS / f))] + list(extra)
    return SIGPCLI(SIGPTrainingModule, ETHUCYDataModule, run=False, seed_everything_default=0, args=args)


LODO = sorted(p.stem for p in (CONFIGS / "lodo").glob("*.yaml"))


def test_lodo_configs_cover_every_dataset():
    assert LODO == sorted(("eth_ucy", *DATASETS))


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("held_out", [None, *LODO])
def test_multisite_and_lodo_configs_parse(held_out):
    files = ["base.yaml", "multisite.yaml"] + ([f"lodo/{held_out}.yaml"] if held_out else [])
    dm = _cli(files).datamodule
    h = dm.hparams
    dirs = list(h.data_dirs)
    assert "sdd" not in dirs and not h.allow_noncommercial
    if held_out is None:
        assert h.split == "all" and dirs == list(DATASETS)
    elif held_out == "eth_ucy":
        assert h.split is None and dirs == list(DATASETS)
    else:
        assert h.split == "all" and sorted(dirs) == sorted(d for d in DATASETS if d != held_out)
    if SHARED.is_dir():
        assert h.data_dirs_root is None and dm._root() == SHARED  # found beside the repository
        assert all((dm._root() / d).is_dir() for d in dirs)
    assert not (CONFIGS / "multisite.yaml").read_text().count("data_dirs: [sdd")


@pytest.mark.filterwarnings("ignore")
def test_multisite_tiny_trains_and_records_its_files(tmp_path, capsys):
    from training.cli import main

    root = SHARED if SHARED.is_dir() else _tree(tmp_path / "multisite")
    export = tmp_path / "tiny.pt"
    main(args=["fit", "--config", str(CONFIGS / "tiny.yaml"), "--config", str(CONFIGS / "multisite_tiny.yaml"),
               f"--data.data_dirs_root={root}",
               f"--trainer.default_root_dir={tmp_path}", f"--trainer.logger.init_args.save_dir={tmp_path}",
               f"--model.export_path={export}", "--trainer.enable_progress_bar=false"])
    meta = torch.load(export, map_location="cpu", weights_only=True)["meta"]
    train = meta["train_files"]
    assert "eth_ucy/raw/train/crowds_zara02_train.txt" in train
    assert not any("zara01" in f for f in train)  # the zara1 fold holds its test recording out
    assert any(f.startswith("multisite/citr/") for f in train) and any(f.startswith("multisite/pets2009/")
                                                                        for f in train)
    assert not any(f.startswith("/") for f in train + meta["val_files"])
    capsys.readouterr()
    citr = sorted((root / "citr").glob("*.txt"))[0]
    assert sigp_main(["evaluate", "--data", str(citr), "--checkpoint", str(export), "--no-baselines", "--no-progress",
                    "--stride", "3"]) == 0
    err = capsys.readouterr().err
    assert err.count("warning") == 1 and citr.stem in err


def test_multisite_root_comes_from_the_environment(tmp_path, monkeypatch):
    from sigp_torch.resources import multisite_dir

    root = _tree(tmp_path / "multisite")
    monkeypatch.setenv("SIGP_MULTISITE_DIR", str(root))
    assert multisite_dir() == root
    dm = _dm(split=None, data_dirs=["citr"], val_by_file=["citr"])
    assert dm._root() == root and dm._dirs() == [root / "citr"]
