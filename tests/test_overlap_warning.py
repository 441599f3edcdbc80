"""``sigp evaluate`` warns when the checkpoint was fitted on the evaluated recordings."""
import json
from pathlib import Path

import pytest

from sigp_torch.cli import main as sigp_main  # sigp evaluate (python -m sigp_torch.evaluate runs it)
from sigp_torch.checkpoint import load_planner, read_checkpoint, save_planner
from sigp_torch.data import get_split
from sigp_torch.data.provenance import checkpoint_data_files, data_name, recording_of, train_overlap

ZARA1 = str(Path(__file__).resolve().parents[1] / "checkpoints" / "zara1.pt")
FAST = ["--stride", "60", "--no-baselines", "--no-progress"]


def _run(capsys, *args):
    rc = sigp_main(["evaluate", *args, *FAST, "--json"])
    out = capsys.readouterr()
    return rc, json.loads(out.out), [line for line in out.err.splitlines() if "warning" in line]


ETH_UCY_ALL = str(Path(__file__).resolve().parents[1] / "checkpoints" / "eth_ucy_all.pt")


def test_default_checkpoint_warns_on_zara1_from_its_listed_files(capsys):
    # the shipped (multisite) default lists its files: ETH/UCY train parts among them
    assert "eth_ucy/raw/train/crowds_zara01_train.txt" in read_checkpoint(None)["meta"]["train_files"]
    rc, res, warnings = _run(capsys, "--split", "zara1")
    assert rc == 0 and len(warnings) == 1 and "crowds_zara01" in warnings[0]
    ov = res["train_overlap"]
    assert ov["source"] == "listed in its meta" and ov["recordings"] == ["crowds_zara01"]
    assert ov["train_files"] == ["eth_ucy/raw/train/crowds_zara01_train.txt", "eth_ucy/raw/val/crowds_zara01_val.txt"]


def test_older_checkpoint_warns_on_zara1_from_its_split(capsys):
    # the previous default records only its split ("all"): its files are inferred from it
    assert "train_files" not in read_checkpoint(ETH_UCY_ALL)["meta"]
    rc, res, warnings = _run(capsys, "--split", "zara1", "--checkpoint", ETH_UCY_ALL)
    assert rc == 0 and len(warnings) == 1
    assert warnings[0].startswith("sigp evaluate: warning:") and "crowds_zara01" in warnings[0]
    ov = res["train_overlap"]
    assert ov["recordings"] == ["crowds_zara01"] and ov["source"] == "inferred from split 'all'"
    assert ov["train_files"] == ["eth_ucy/raw/train/crowds_zara01_train.txt", "eth_ucy/raw/val/crowds_zara01_val.txt"]
    assert ov["evaluated_files"] == ["eth_ucy/raw/all_data/crowds_zara01.txt"]
    assert ov["warning"] in warnings[0]


def test_held_out_fold_checkpoint_does_not_warn(capsys):
    rc, res, warnings = _run(capsys, "--split", "zara1", "--checkpoint", ZARA1)
    assert rc == 0 and warnings == [] and res["train_overlap"] is None


def test_recorded_train_files_are_used(tmp_path, capsys):
    planner = load_planner(ZARA1)
    ck = tmp_path / "ck.pt"
    save_planner(planner, ck, {"split": "zara1", "train_files": ["multisite/site/walk_a.txt"]})
    data = tmp_path / "site"
    data.mkdir()
    rows = "".join(f"{10 * f}\t{p}\t{0.5 * f + p}\t{0.3 * p}\n" for f in range(30) for p in (1, 2, 3))
    (data / "walk_a.txt").write_text(rows)
    (data / "walk_b.txt").write_text(rows)
    rc, res, warnings = _run(capsys, "--data", str(data), "--checkpoint", str(ck))
    assert rc == 0 and len(warnings) == 1 and "1 of the 2 evaluated recordings (walk_a;" in warnings[0]
    assert res["train_overlap"]["source"] == "listed in its meta"
    # the recorded files replace the split's: zara1 itself is then not flagged
    rc, res, warnings = _run(capsys, "--split", "zara1", "--checkpoint", str(ck))
    assert warnings == [] and res["train_overlap"] is None


def test_names_and_recordings():
    raw = get_split("zara1")["train"][0].parent.parent
    assert data_name(raw / "train" / "biwi_eth_train.txt") == "eth_ucy/raw/train/biwi_eth_train.txt"
    assert data_name("/x/y/multisite/gc/a.txt") == "multisite/gc/a.txt"
    assert data_name("/x/y/other/b.txt") == "other/b.txt"
    assert data_name("/r/multisite/gc/a.txt", root="/r/multisite") == "multisite/gc/a.txt"
    assert recording_of("eth_ucy/raw/val/students003_val.txt") == "students003"
    assert recording_of("C:\\data\\crowds_zara01.txt") == "crowds_zara01"


@pytest.mark.parametrize("split", ["eth", "hotel", "univ", "zara1", "zara2"])
def test_inferred_files_of_a_fold_exclude_its_test_recordings(split):
    files, source = checkpoint_data_files({"split": split})
    assert source == f"inferred from split {split!r}" and len(files) == 2 * (8 - len(get_split(split)["test"]))
    assert train_overlap({"split": split}, get_split(split)["test"]) is None
    assert train_overlap({"split": "all"}, get_split(split)["test"]) is not None


def test_unknown_provenance_gives_no_warning():
    assert checkpoint_data_files({}) == ([], "unknown")
    assert checkpoint_data_files({"split": "None"}) == ([], "unknown")
    assert train_overlap({}, get_split("eth")["test"]) is None
