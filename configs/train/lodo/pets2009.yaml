# Leave one dataset out: pets2009. Trains like multisite.yaml on every other source
# and never sees the multisite dataset pets2009, then test with
#   sigp evaluate --checkpoint checkpoints/lodo/pets2009.pt --data ../shared/data/multisite/pets2009
# Run (on top of the shared recipe and multisite.yaml; lists replace, not merge):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/pets2009.yaml
trainer:
  default_root_dir: out/train/lodo/pets2009
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/lodo/pets2009
model:
  export_path: checkpoints/lodo/pets2009.pt
data:
  split: all
  data_dirs: [gc, hermes, citr]
