"""LightningCLI entry point:
``python -m training.cli fit --config configs/train/base.yaml --config configs/train/<fold>.yaml``
(the shared recipe, then the fold's own keys; ``tiny.yaml`` stands alone).

After ``fit`` the best checkpoint (lowest monitored value, ``val/loss`` in the
shipped configs) is loaded and written
to ``model.export_path`` as a plain-tensor planner file
(``sigp_torch.checkpoint.save_planner``, loadable with ``weights_only=True``),
with the fold, the validation scores and the training time in its ``meta``.
"""
import sys
import time
from pathlib import Path
from typing import Any, Dict

import torch
from lightning.pytorch.cli import LightningCLI

from sigp_torch.checkpoint import save_planner

from .datamodule import ETHUCYDataModule
from .module import SIGPTrainingModule


class SIGPCLI(LightningCLI):
    """LightningCLI with the export of the best checkpoint after ``fit``."""

    def before_fit(self) -> None:
        self._fit_start = time.perf_counter()

    def after_fit(self) -> None:
        trainer = self.trainer
        model = self.model
        seconds = time.perf_counter() - getattr(self, "_fit_start", time.perf_counter())
        path = model.hparams.get("export_path")
        if not path or not trainer.is_global_zero:
            return
        cb = trainer.checkpoint_callback
        best = getattr(cb, "best_model_path", "") if cb is not None else ""
        meta: Dict[str, Any] = {"train_seconds": float(seconds), "epochs": int(trainer.current_epoch),
                                "global_step": int(trainer.global_step),
                                "world_size": int(trainer.world_size)}
        dm = self.datamodule
        if dm is not None:
            meta["split"] = str(dm.hparams.split)
            meta["obs_len"] = int(dm.hparams.obs_len)
            meta["pred_len"] = int(dm.hparams.pred_len)
        if best:
            ckpt = torch.load(best, map_location="cpu", weights_only=False)
            model.load_state_dict(ckpt["state_dict"])
            score = getattr(cb, "best_model_score", None)
            if score is not None:
                meta["val_monitor"] = str(getattr(cb, "monitor", ""))
                meta["val_score"] = float(score)
            meta["best_epoch"] = int(ckpt.get("epoch", -1))
        metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
        meta["last_val"] = metrics
        if "val/nll" in metrics:
            meta["val_nll"] = metrics["val/nll"]
        out = save_planner(model.planner.cpu(), path, meta)
        print(f"exported {out} (best: {best or 'last'}, {seconds:.0f} s)", file=sys.stderr)


def main(args: Any = None) -> SIGPCLI:
    return SIGPCLI(SIGPTrainingModule, ETHUCYDataModule, seed_everything_default=0,
                   save_config_kwargs={"overwrite": True}, args=args)


if __name__ == "__main__":  # pragma: no cover
    main()
