"""LightningCLI entry point:
``python -m training.cli fit --config configs/train/base.yaml --config configs/train/<fold>.yaml``
(the shared recipe, then the fold's own keys; ``tiny.yaml`` stands alone, ``multisite_tiny.yaml`` goes on top of it).

After ``fit`` the best checkpoint (lowest monitored value, ``val/loss`` in the
shipped configs) is loaded and written
to ``model.export_path`` as a plain-tensor planner file
(``sigp_torch.checkpoint.save_planner``, loadable with ``weights_only=True``),
with the fold, the validation scores and the training time in its ``meta``.

Interruptions: SIGTERM (Lightning stops at the next batch) and Ctrl-C save the
full training state to ``<trainer.default_root_dir>/last.ckpt``
(:class:`InterruptCheckpoint`; also written when a fit completes) and exit
with 143 / 130 (128 + signal). An interrupted run exports nothing: the export
target is written only when ``fit`` completes, so a file already there (from
an earlier, finished run) is kept as it was, never replaced by a half-trained
model. Resume with ``--ckpt_path last`` (that file; Lightning's own ``last``
lookup otherwise) or ``--ckpt_path PATH``. The export path is checked before
training: a folder that cannot be created or a file that cannot be written
is a one-line error and exit 2.
"""
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Dict, Optional

import torch
from lightning.pytorch.callbacks import Callback
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.utilities.exceptions import SIGTERMException

from sigp_torch.checkpoint import save_planner
from sigp_torch.output_paths import OutputPathError, check_output_file

from .datamodule import ETHUCYDataModule
from .module import SIGPTrainingModule


class InterruptCheckpoint(Callback):
    """Saves the training state to ``<default_root_dir>/last.ckpt`` when ``fit``
    is interrupted (SIGTERM: Lightning's ``SIGTERMException``; Ctrl-C:
    ``KeyboardInterrupt``) and when it completes, so ``--ckpt_path last``
    resumes the latest run. ``signum`` records the interruption."""

    FILENAME = "last.ckpt"

    def __init__(self) -> None:
        self.signum: Optional[int] = None
        self.saved: Optional[str] = None

    def path(self, trainer: Any) -> str:
        return os.path.join(trainer.default_root_dir, self.FILENAME)

    def _save(self, trainer: Any) -> str:
        path = self.path(trainer)
        trainer.save_checkpoint(path)
        self.saved = path
        return path

    def on_train_end(self, trainer: Any, pl_module: Any) -> None:
        self._save(trainer)

    def on_exception(self, trainer: Any, pl_module: Any, exception: BaseException) -> None:
        if isinstance(exception, SIGTERMException):
            self.signum = int(signal.SIGTERM)
        elif isinstance(exception, KeyboardInterrupt):
            self.signum = int(signal.SIGINT)
        else:
            return
        if getattr(trainer.state.fn, "value", trainer.state.fn) != "fit":
            return
        path = self._save(trainer)
        if trainer.is_global_zero:
            export = pl_module.hparams.get("export_path")
            kept = (f"{export} was not updated (it is from an earlier run)" if export and Path(export).exists()
                    else "nothing was exported")
            print(f"training stopped by {signal.Signals(self.signum).name} at epoch {trainer.current_epoch}, "
                  f"step {trainer.global_step}: saved {path}; {kept}; resume with the same arguments "
                  f"and --ckpt_path last (or --ckpt_path {path})", file=sys.stderr, flush=True)


class SIGPCLI(LightningCLI):
    """LightningCLI with the export of the best checkpoint after ``fit``
    (checked before it starts) and :class:`InterruptCheckpoint`."""

    def __init__(self, *args: Any, trainer_defaults: Optional[Dict[str, Any]] = None, **kwargs: Any) -> None:
        self.interrupt_checkpoint = InterruptCheckpoint()
        defaults = dict(trainer_defaults or {})
        extra = defaults.get("callbacks") or []
        defaults["callbacks"] = [*(extra if isinstance(extra, list) else [extra]), self.interrupt_checkpoint]
        try:
            super().__init__(*args, trainer_defaults=defaults, **kwargs)
        except SystemExit as exc:  # SIGTERMException (code None) / Lightning's exit(1) after Ctrl-C
            sig = self.interrupt_checkpoint.signum
            if sig is not None and exc.code in (None, 0, 1):
                raise SystemExit(128 + sig) from None
            raise

    def before_fit(self) -> None:
        path = self.model.hparams.get("export_path")
        if path:
            try:
                check_output_file(path, "model.export_path")
            except OutputPathError as err:
                print(f"training: error: {err}", file=sys.stderr)
                raise SystemExit(2) from None
        sub = self.config_init[self.subcommand]
        if sub.get("ckpt_path") == "last":  # this CLI's last.ckpt (Lightning looks in the new run's folder)
            last = self.interrupt_checkpoint.path(self.trainer)
            if os.path.isfile(last):
                sub["ckpt_path"] = last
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
            if hasattr(dm, "provenance"):  # train_files / val_files: data names, for sigp evaluate's overlap check
                meta.update(dm.provenance())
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
