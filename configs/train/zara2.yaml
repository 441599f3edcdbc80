# Leave-one-out fold zara2: train on the _train parts of the other recordings,
# select the best epoch on their _val parts (val/loss), test with
#   sigp evaluate --checkpoint checkpoints/zara2.pt --split zara2
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/zara2.yaml
trainer:
  default_root_dir: out/train/zara2
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/zara2
model:
  export_path: checkpoints/zara2.pt
data:
  split: zara2
