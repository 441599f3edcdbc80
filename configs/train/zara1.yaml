# Leave-one-out fold zara1: train on the _train parts of the other recordings,
# select the best epoch on their _val parts (val/loss), test with
#   sigp evaluate --checkpoint checkpoints/zara1.pt --split zara1
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/zara1.yaml
trainer:
  default_root_dir: out/train/zara1
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/zara1
model:
  export_path: checkpoints/zara1.pt
data:
  split: zara1
