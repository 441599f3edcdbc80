"""Training of the sIGP priors with Lightning (``python -m training.cli fit --config configs/train/base.yaml --config configs/train/<fold>.yaml``).

``module.SIGPTrainingModule`` wraps a ``SIGPPlanner`` (whose learnable parts
are the kernels, the flexibility scales and their log-priors, and the
intention proposer) and minimises ``sigp_torch.learn.JointNLL``;
``datamodule.ETHUCYDataModule`` serves leave-one-out focal windows;
``cli`` is the LightningCLI entry point that exports the best checkpoint
(selected on the validation NLL) as a plain-tensor ``checkpoints/*.pt``.
"""
