# Leave one dataset out: hermes. Trains like multisite.yaml on every other source
# and never sees the multisite dataset hermes, then test with
#   sigp evaluate --checkpoint checkpoints/lodo/hermes.pt --data ../shared/data/multisite/hermes
# Run (on top of the shared recipe and multisite.yaml; lists replace, not merge):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/hermes.yaml
trainer:
  default_root_dir: out/train/lodo/hermes
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/lodo/hermes
model:
  export_path: checkpoints/lodo/hermes.pt
data:
  split: all
  data_dirs: [gc, citr, pets2009]
