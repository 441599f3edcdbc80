"""Pick a learned proposer's prior temperature on the fold's validation split.

``LearnedProposer.prior_temperature`` multiplies the log-prior logits before
the softmax (1: the learned priors, 0: flat). Learned on the training sites,
the priors can be too sure for a new place (issue 12: on Grand Central the
proposer picks a slowed-down straight goal where people walk faster); this
tool shrinks them only as far as the *validation* windows of the training
sources ask: it runs the fold's validation (``SIGPTrainingModule``'s
``val/ade``, the most likely basis' ADE of every crowd member observed over
the whole future) once per temperature and writes the checkpoint with the
one of lowest ``val/ade`` (ties: the larger temperature). A held-out dataset
is never read: the data are the fold's own config's validation split.

    python -m training.prior_temperature --checkpoint out/lodo/gc.pt --out out/lodo/gc_t.pt \\
        --temperatures 0 0.25 0.5 0.75 1 -- --config configs/train/base.yaml \\
        --config configs/train/multisite.yaml --config configs/train/lodo/gc.yaml
"""
import argparse
import dataclasses
import json
import sys
from typing import Any, Dict, List, Optional, Sequence

import lightning.pytorch as pl
import torch

from sigp_torch.checkpoint import read_checkpoint, planner_from_dict, save_planner
from sigp_torch.checkpoint_format import LEARNED_CONFIG_FIELDS


def _fold(config_args: Sequence[str]) -> Any:
    from .cli import SIGPCLI
    from .datamodule import ETHUCYDataModule
    from .module import SIGPTrainingModule

    return SIGPCLI(SIGPTrainingModule, ETHUCYDataModule, run=False, seed_everything_default=0, args=list(config_args))


def validation_scores(module: pl.LightningModule, datamodule: pl.LightningDataModule,
                      temperatures: Sequence[float]) -> List[Dict[str, float]]:
    """``trainer.validate`` of ``module`` (its planner's proposer needs
    ``set_prior_temperature``) at each temperature: the ``val/*`` metrics."""
    proposer = module.planner.proposer
    if not hasattr(proposer, "set_prior_temperature"):
        raise ValueError(f"prior_temperature: the proposer ({type(proposer).__name__}) has no prior temperature")
    rows = []
    for t in temperatures:
        proposer.set_prior_temperature(float(t))
        trainer = pl.Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False,
                             enable_model_summary=False, enable_checkpointing=False)
        (metrics,) = trainer.validate(module, datamodule=datamodule, verbose=False)
        rows.append({"temperature": float(t), **{k: float(v) for k, v in metrics.items()}})
    return rows


def choose(rows: Sequence[Dict[str, float]], key: str = "val/ade") -> float:
    """The temperature of the lowest ``key`` (ties: the larger temperature)."""
    return min(rows, key=lambda r: (r[key], -r["temperature"]))["temperature"]


def main(argv: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    argv = list(sys.argv[1:] if argv is None else argv)
    rest: List[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, rest = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(prog="python -m training.prior_temperature", description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", required=True, help="the fold's exported planner file")
    ap.add_argument("--out", required=True, help="where to write it with the chosen temperature")
    ap.add_argument("--temperatures", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--key", default="val/ade", help="validation metric to minimise")
    args = ap.parse_args(argv)
    if not rest:
        ap.error("give the fold's training configs after --")
    if any(not t >= 0.0 for t in args.temperatures):
        ap.error("temperatures must be >= 0")
    data = read_checkpoint(args.checkpoint)
    planner = planner_from_dict(data)
    cli = _fold(rest)
    module = cli.model
    learned = set(LEARNED_CONFIG_FIELDS)  # the exported config carries their trained values
    mine, theirs = dataclasses.asdict(module.planner.config), dataclasses.asdict(planner.config)
    if any(mine[k] != theirs[k] for k in mine if k not in learned):
        ap.error(f"the configs after -- do not give {args.checkpoint}'s planner config (pass the fold's own files)")
    module.planner.load_state_dict(planner.state_dict())
    module.eval()
    rows = validation_scores(module, cli.datamodule, args.temperatures)
    best = choose(rows, args.key)
    planner.proposer.set_prior_temperature(best)
    meta = dict(data.get("meta", {}))
    meta["prior_temperature"] = {"chosen": best, "key": args.key, "scores": rows}
    save_planner(planner, args.out, meta)
    result = {"chosen": best, "scores": rows, "out": str(args.out)}
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":  # pragma: no cover
    torch.set_num_threads(1)
    main()
