# Leave one dataset out: gc. Trains like multisite.yaml on every other source
# and never sees the multisite dataset gc, then test with
#   sigp evaluate --checkpoint checkpoints/lodo/gc.pt --data ../shared/data/multisite/gc --stride 5
# (Grand Central has 186702 windows at stride 1)
# Run (on top of the shared recipe and multisite.yaml; lists replace, not merge):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/gc.yaml
trainer:
  default_root_dir: out/train/lodo/gc
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/lodo/gc
model:
  export_path: checkpoints/lodo/gc.pt
data:
  split: all
  data_dirs: [hermes, citr, pets2009]
