# Leave-one-out fold univ: train on the _train parts of the other recordings,
# select the best epoch on their _val parts (val/loss), test with
#   sigp evaluate --checkpoint checkpoints/univ.pt --split univ
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/univ.yaml
trainer:
  default_root_dir: out/train/univ
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/univ
model:
  export_path: checkpoints/univ.pt
data:
  split: univ
