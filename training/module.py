"""LightningModule that fits a ``SIGPPlanner``'s learnable parts to recorded crowds."""
import math
import time
from typing import Any, Dict, Optional, Sequence

import lightning.pytorch as pl
import torch
from torchmetrics import SumMetric

from sigp_torch.evaluate import displacement_metrics, intent_ranking
from sigp_torch.learn import JointNLL, anchor_regression, crowd_posterior, expected_displacement
from sigp_torch.planner import SIGPPlanner


class SIGPTrainingModule(pl.LightningModule):
    """Maximise the sIGP joint likelihood of the true futures (``learn.JointNLL``).

    Args:
        planner: the ``SIGPPlanner`` whose parameters are learned: both time
            kernels, the flexibility scales and their log-priors (robot and
            pedestrians) and its ``proposer`` (e.g. ``learn.LearnedProposer``).
        lr: Adam learning rate of the kernels and flexibility parameters.
        proposer_lr: learning rate of the proposer (default: ``lr``).
        weight_decay: decoupled weight decay of the proposer (AdamW).
        warmup_steps: linear warm-up, then cosine decay to ``lr * final_lr_ratio``.
        final_lr_ratio: see ``warmup_steps``.
        interaction_from_epoch: epochs before this one train with
            ``log Lambda = 0`` (independent agents, much cheaper); validation
            always uses the full joint likelihood.
        obs_len: observed steps of the windows.
        top: validation minADE over this many most likely bases.
        export_path: where ``training.cli`` writes the best checkpoint as a
            plain-tensor planner file (``sigp_torch.checkpoint``).
        num_threads: ``torch.set_num_threads`` (per process), None: leave.
        selection_weight: weight (nats per metre) of the selection term
            added to the loss (``learn.JointNLL``: the posterior-expected
            displacement error of the crowd's bases); 0 trains on the exact
            likelihood alone.
        selection_temperature: posterior sharpening of the selection term
            (small: the most likely intention's error).
        anchor_weight: weight of the anchor regression term (``learn.JointNLL``).
        detach_anchor: the anchor goal is fitted by the regression alone
            (``learn.JointNLL``); the likelihood only sets its prior.
        anchor_warmup_steps: the first this many optimiser steps minimise
            ``learn.anchor_regression`` alone (the anchor goal of every complete
            agent, no joint likelihood: about 10x cheaper per step), so the
            anchor starts the joint phase as a fitted single-goal predictor.
        time_budget_s: wall-clock budget of the run (s); the schedule's
            progress is then the larger of the step fraction and the elapsed
            time fraction, so the learning rate has decayed when the budget
            ends (pair it with the trainer's ``max_time``). None: steps only.
        fixed_parameters: names of planner parameters (``named_parameters``,
            e.g. ``crowd.kernel.raw_noise_scale``) held at their initial values:
            not optimised (``requires_grad`` off). An unknown name is a ``ValueError``.
    """

    def __init__(self, planner: SIGPPlanner, lr: float = 1e-2, proposer_lr: Optional[float] = 2e-3,
                 weight_decay: float = 0.0, warmup_steps: int = 50, final_lr_ratio: float = 0.05,
                 interaction_from_epoch: int = 0, obs_len: int = 8, top: int = 20,
                 export_path: Optional[str] = None, num_threads: Optional[int] = 2,
                 time_budget_s: Optional[float] = None, selection_weight: float = 0.0,
                 selection_temperature: float = 1.0, anchor_weight: float = 0.0,
                 anchor_warmup_steps: int = 0, detach_anchor: bool = False,
                 fixed_parameters: Sequence[str] = ()) -> None:
        super().__init__()
        self.save_hyperparameters(ignore=["planner"])
        named = dict(planner.named_parameters())
        unknown = sorted(set(fixed_parameters) - set(named))
        if unknown:
            raise ValueError(f"fixed_parameters: no planner parameter named {', '.join(unknown)}")
        for name in fixed_parameters:
            named[name].requires_grad_(False)
        if anchor_warmup_steps < 0:
            raise ValueError(f"anchor_warmup_steps must be >= 0, got {anchor_warmup_steps}")
        if anchor_warmup_steps > 0 and not hasattr(planner.proposer, "anchor_index"):
            raise ValueError("anchor_warmup_steps > 0 needs a proposer with an anchor_index "
                             f"(got {type(planner.proposer).__name__})")
        if num_threads:
            torch.set_num_threads(int(num_threads))
        self.objective = JointNLL(planner, selection_weight=selection_weight,
                                  selection_temperature=selection_temperature, anchor_weight=anchor_weight,
                                  detach_anchor=detach_anchor)
        self.val_loglik = SumMetric()
        self.val_count = SumMetric()
        self.val_ade = SumMetric()
        self.val_fde = SumMetric()
        self.val_min_ade = SumMetric()
        self.val_min_fde = SumMetric()
        self.val_agents = SumMetric()
        self.val_selection = SumMetric()
        self.val_selection_count = SumMetric()

    @property
    def planner(self) -> SIGPPlanner:
        return self.objective.planner

    def forward(self, batch: Dict[str, torch.Tensor], interaction: Optional[bool] = None) -> Dict[str, Any]:
        return self.objective(batch["positions"], batch["mask"], batch["agent_mask"], self.hparams.obs_len,
                              interaction=interaction)

    def training_step(self, batch: Dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        if self.global_step < self.hparams.anchor_warmup_steps:
            value, count = anchor_regression(self.planner, batch["positions"], batch["mask"], batch["agent_mask"],
                                             self.hparams.obs_len)
            self.log("train/anchor_warmup", value, prog_bar=True, on_step=True, on_epoch=True,
                     batch_size=max(1, int(count)), sync_dist=True)
            return value
        inter = self.current_epoch >= self.hparams.interaction_from_epoch
        out = self(batch, interaction=inter)
        n = float(out["count"].sum())
        self.log("train/nll", out["nll"], prog_bar=True, on_step=True, on_epoch=True, batch_size=max(1, int(n)), sync_dist=True)
        if self.hparams.selection_weight > 0:
            self.log("train/selection", out["selection"], on_step=True, on_epoch=True, batch_size=max(1, int(n)),
                     sync_dist=True)
        if self.hparams.anchor_weight > 0:
            self.log("train/anchor", out["anchor"], on_step=True, on_epoch=True, batch_size=max(1, int(n)),
                     sync_dist=True)
        self.log("train/interaction", float(inter), on_step=False, on_epoch=True, batch_size=1, sync_dist=True)
        return out["loss"]

    def validation_step(self, batch: Dict[str, torch.Tensor], batch_idx: int) -> None:
        out = self(batch, interaction=True)
        self.val_loglik.update(out["loglik"].sum())
        self.val_count.update(out["count"].sum())
        # crowd members observed over the whole future: most likely / best-of-top bases
        terms = out["terms"]
        value, has = expected_displacement(terms, out["crowd_future"], out["crowd_future_mask"],
                                           self.hparams.selection_temperature)
        self.val_selection.update(value.sum())
        self.val_selection_count.update(has.sum().to(value.dtype))
        post = crowd_posterior(terms)  # shape: (B, n, K)
        full = out["crowd_future_mask"].all(-1) & terms.valid  # shape: (B, n)
        if bool(full.any()):
            s = self.planner.raw_ped_flex.shape[0]
            lp, mu = intent_ranking(post[full], terms.peds.mean[full], s)
            met = displacement_metrics(mu, lp, out["crowd_future"][full], self.hparams.top)
            self.val_ade.update(met["ade"].sum())
            self.val_fde.update(met["fde"].sum())
            self.val_min_ade.update(met["min_ade"].sum())
            self.val_min_fde.update(met["min_fde"].sum())
            self.val_agents.update(torch.tensor(float(full.sum())))

    def on_validation_epoch_end(self) -> None:
        count = self.val_count.compute().clamp_min(1.0)
        nll = -self.val_loglik.compute() / count
        selection = self.val_selection.compute() / self.val_selection_count.compute().clamp_min(1.0)
        self.log("val/nll", nll, prog_bar=True, sync_dist=True)
        self.log("val/selection", selection, sync_dist=True)
        # checkpoint selection: likelihood plus selection term (the anchor term is not included)
        self.log("val/loss", nll + self.hparams.selection_weight * selection, sync_dist=True)
        agents = self.val_agents.compute().clamp_min(1.0)
        for name, metric in (("ade", self.val_ade), ("fde", self.val_fde), ("min_ade", self.val_min_ade),
                             ("min_fde", self.val_min_fde)):
            self.log(f"val/{name}", metric.compute() / agents, prog_bar=name == "ade", sync_dist=True)
        for metric in (self.val_loglik, self.val_count, self.val_ade, self.val_fde, self.val_min_ade,
                       self.val_min_fde, self.val_agents, self.val_selection, self.val_selection_count):
            metric.reset()

    def configure_optimizers(self) -> Dict[str, Any]:
        h = self.hparams
        prop_ids = {id(p) for p in self.planner.proposer.parameters()}
        prop = [p for p in self.planner.parameters() if id(p) in prop_ids and p.requires_grad]
        rest = [p for p in self.planner.parameters() if id(p) not in prop_ids and p.requires_grad]
        groups = [{"params": rest, "lr": h.lr, "weight_decay": 0.0}]
        if prop:
            groups.append({"params": prop, "lr": h.proposer_lr or h.lr, "weight_decay": h.weight_decay})
        opt = torch.optim.AdamW(groups)
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warm = max(0, min(int(h.warmup_steps), total // 2))

        budget = float(h.time_budget_s) if h.time_budget_s else None
        start = time.monotonic()

        def factor(step: int) -> float:
            if step < warm:
                return (step + 1) / warm
            frac = min(1.0, (step - warm) / max(1, total - warm))
            if budget:
                frac = max(frac, min(1.0, (time.monotonic() - start) / budget))
            return h.final_lr_ratio + (1.0 - h.final_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * frac))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
