"""Tests of the Lightning training (training/): configs, smoke run, DDP, export."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("lightning")
pytest.importorskip("jsonargparse")
pytestmark = [pytest.mark.filterwarnings("ignore:LightningCLI.s args parameter"),
              pytest.mark.filterwarnings("ignore:(?s).*skip_none")]

from sigp_torch.checkpoint import load_planner  # noqa: E402
from sigp_torch.learn import JointNLL, LearnedProposer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs" / "train"
TINY = CONFIGS / "tiny.yaml"


def _overrides(tmp: Path, export: Path) -> list:
    return [f"--trainer.default_root_dir={tmp}", f"--trainer.logger.init_args.save_dir={tmp}",
            f"--model.export_path={export}", "--trainer.enable_progress_bar=false"]


def _train_nll(planner, datamodule) -> float:
    from training.datamodule import collate_batch

    batch = collate_batch(datamodule.train_set.windows)
    with torch.no_grad():
        return float(JointNLL(planner)(batch["positions"], batch["mask"], batch["agent_mask"], 8)["nll"])


def _cli(args):
    from training.cli import SIGPCLI
    from training.datamodule import ETHUCYDataModule
    from training.module import SIGPTrainingModule

    return SIGPCLI(SIGPTrainingModule, ETHUCYDataModule, run=False, seed_everything_default=0, args=args)


@pytest.mark.parametrize("name", ["tiny", "all", "eth", "hotel", "univ", "zara1", "zara2"])
def test_configs_parse(name):
    # a fold is the shared recipe (base.yaml) plus its own few keys
    files = [name] if name == "tiny" else ["base", name]
    cli = _cli([a for f in files for a in ("--config", str(CONFIGS / f"{f}.yaml"))])
    assert isinstance(cli.model.planner.proposer, LearnedProposer)
    assert cli.model.planner.proposer.num_intents == 20
    split = {"tiny": "zara1", "all": "all"}.get(name, name)
    assert cli.datamodule.hparams.split == split
    if name != "tiny":
        assert cli.model.hparams.export_path == f"checkpoints/{'eth_ucy_all' if name == 'all' else name}.pt"


def test_training_smoke_run_lowers_the_loss(tmp_path):
    from training.cli import main

    export = tmp_path / "tiny.pt"
    cli = main(args=["fit", "--config", str(TINY), *_overrides(tmp_path, export)])
    assert export.is_file()
    data = torch.load(export, map_location="cpu", weights_only=True)
    assert data["meta"]["split"] == "zara1" and data["meta"]["train_seconds"] > 0
    assert "val_nll" in data["meta"]
    # CSV log and best checkpoint
    csvs = list(tmp_path.rglob("metrics.csv"))
    assert csvs and "val/nll" in csvs[0].read_text().splitlines()[0]
    assert list(tmp_path.rglob("best-*.ckpt"))
    trained = load_planner(export)
    # the same architecture, untrained, with the same seed as the run
    fresh = _cli(["--config", str(TINY), *_overrides(tmp_path / "x", tmp_path / "x.pt")])
    dm = cli.datamodule
    before = _train_nll(fresh.model.planner.eval(), dm)
    after = _train_nll(trained, dm)
    assert after < before - 0.02, (before, after)


@pytest.mark.slow
def test_ddp_smoke_run_two_cpu_processes(tmp_path):
    export = tmp_path / "ddp.pt"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "training.cli", "fit", "--config", str(TINY), *_overrides(tmp_path, export),
           "--trainer.strategy=ddp", "--trainer.devices=2", "--trainer.accelerator=cpu", "--trainer.max_epochs=2"]
    proc = subprocess.run(cmd, cwd=str(ROOT), env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert export.is_file()
    data = torch.load(export, map_location="cpu", weights_only=True)
    assert data["meta"]["world_size"] == 2
    load_planner(export)


def test_selection_aware_run_warms_up_the_anchor_then_fits_the_joint_loss(tmp_path):
    """The shipped recipe's terms on the tiny config: the anchor warm-up lowers
    the anchor regression error, the joint phase logs the selection terms, and
    the best checkpoint is chosen on the validation objective (val/loss)."""
    from training.cli import main
    from training.datamodule import collate_batch
    from sigp_torch.learn import anchor_regression

    export = tmp_path / "sel.pt"
    extra = ["--model.anchor_warmup_steps=8", "--model.anchor_weight=20", "--model.selection_weight=4",
             "--model.selection_temperature=0.2", "--model.proposer_lr=0.01",
             "--trainer.callbacks.init_args.monitor=val/loss"]
    cli = main(args=["fit", "--config", str(TINY), *_overrides(tmp_path, export), *extra])
    data = torch.load(export, map_location="cpu", weights_only=True)
    assert data["meta"]["val_monitor"] == "val/loss"
    header = list(tmp_path.rglob("metrics.csv"))[0].read_text().splitlines()[0].split(",")
    for col in ("train/anchor_warmup_step", "train/anchor_step", "train/selection_step", "val/loss",
                "val/selection"):
        assert col in header, col
    fresh = _cli(["--config", str(TINY), *_overrides(tmp_path / "x", tmp_path / "x.pt"), *extra])
    batch = collate_batch(cli.datamodule.train_set.windows)

    def anchor_error(planner):
        with torch.no_grad():
            return float(anchor_regression(planner, batch["positions"], batch["mask"], batch["agent_mask"], 8)[0])

    assert anchor_error(load_planner(export)) < anchor_error(fresh.model.planner.eval()) - 0.01


def test_anchor_warmup_needs_an_anchored_proposer():
    from sigp_torch import SIGPPlanner
    from training.module import SIGPTrainingModule

    with pytest.raises(ValueError, match="anchor_warmup_steps"):
        SIGPTrainingModule(SIGPPlanner(), anchor_warmup_steps=10)
    with pytest.raises(ValueError, match="anchor_warmup_steps"):
        SIGPTrainingModule(SIGPPlanner(), anchor_warmup_steps=-1)


def test_fixed_parameters_are_not_optimised():
    from sigp_torch import SIGPPlanner
    from training.module import SIGPTrainingModule

    module = SIGPTrainingModule(SIGPPlanner(), fixed_parameters=["crowd.kernel.raw_noise_scale"])
    frozen = {n for n, p in module.planner.named_parameters() if not p.requires_grad}
    assert frozen == {"crowd.kernel.raw_noise_scale"}
    with pytest.raises(ValueError, match="no planner parameter named nope"):
        SIGPTrainingModule(SIGPPlanner(), fixed_parameters=["nope"])


def test_fixed_noise_config_holds_the_heuristic_noise(tmp_path):
    from training.cli import main

    export = tmp_path / "t.pt"
    args = ["--config", str(TINY), "--config", str(CONFIGS / "fixed_noise.yaml"), *_overrides(tmp_path, export)]
    fresh = _cli(args).model.planner
    main(args=["fit", *args, "--trainer.max_epochs=1"])
    trained = load_planner(export)
    assert float(trained.ped_kernel.noise_var()) == pytest.approx(float(fresh.ped_kernel.noise_var()), abs=1e-12)
    assert float(trained.ped_kernel.acceleration()) != pytest.approx(float(fresh.ped_kernel.acceleration()), abs=1e-9)


def test_track_noise_config_trains_and_exports_the_per_agent_noise(tmp_path):
    from training.cli import main

    # the recipe file merges into the fold's planner config (lists replace, dicts merge)
    lodo = _cli([a for f in ("base", "multisite", "lodo/gc", "track_noise")
                 for a in ("--config", str(CONFIGS / f"{f}.yaml"))])
    cfg = lodo.model.planner.config
    assert cfg.ped_track_noise == 1.0 and cfg.robot_history == 2 and cfg.ped_flex_scales == (0.5, 2.0)
    export = tmp_path / "t.pt"
    args = ["--config", str(TINY), "--config", str(CONFIGS / "track_noise.yaml"), *_overrides(tmp_path, export)]
    main(args=["fit", *args, "--trainer.max_epochs=1"])
    trained = load_planner(export)
    assert trained.config.ped_track_noise == 1.0
