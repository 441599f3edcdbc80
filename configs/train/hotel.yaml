# Leave-one-out fold hotel: train on the _train parts of the other recordings,
# select the best epoch on their _val parts (val/loss), test with
#   sigp evaluate --checkpoint checkpoints/hotel.pt --split hotel
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/hotel.yaml
trainer:
  default_root_dir: out/train/hotel
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/hotel
model:
  export_path: checkpoints/hotel.pt
data:
  split: hotel
