# Leave-one-out fold eth: train on the _train parts of the other recordings,
# select the best epoch on their _val parts (val/loss), test with
#   sigp evaluate --checkpoint checkpoints/eth.pt --split eth
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/eth.yaml
trainer:
  default_root_dir: out/train/eth
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/eth
model:
  export_path: checkpoints/eth.pt
data:
  split: eth
