# Leave one dataset out: citr. Trains like multisite.yaml on every other source
# and never sees the multisite dataset citr, then test with
#   sigp evaluate --checkpoint checkpoints/lodo/citr.pt --data ../shared/data/multisite/citr
# Run (on top of the shared recipe and multisite.yaml; lists replace, not merge):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/citr.yaml
trainer:
  default_root_dir: out/train/lodo/citr
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/lodo/citr
model:
  export_path: checkpoints/lodo/citr.pt
data:
  split: all
  data_dirs: [gc, hermes, pets2009]
