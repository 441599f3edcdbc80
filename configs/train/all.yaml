# ETH/UCY only (the shipped default until the multisite one replaced it, see multisite.yaml):
# trained on the _train parts of all eight recordings, best epoch selected on all _val
# parts (val/loss); exported as checkpoints/eth_ucy_all.pt.
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/all.yaml
trainer:
  default_root_dir: out/train/all
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/all
model:
  export_path: checkpoints/eth_ucy_all.pt
data:
  split: all
