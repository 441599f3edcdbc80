# multisite.yaml in miniature, on top of tiny.yaml; fits in seconds (tests): a few windows
# of each source (the zara1 fold of ETH/UCY, and the CITR and PETS 2009 folders of the
# multisite data), tiny.yaml's small proposer. Elsewhere: $SIGP_MULTISITE_DIR or
# --data.data_dirs_root /path/to/multisite.
# Run: python -m training.cli fit --config configs/train/tiny.yaml --config configs/train/multisite_tiny.yaml
trainer:
  default_root_dir: out/train/multisite_tiny
  logger:  # tiny.yaml's CSVLogger, in this folder
    init_args:
      save_dir: out/train/multisite_tiny
model:
  export_path: out/train/multisite_tiny/multisite_tiny.pt
data:
  # data_dirs_root: default $SIGP_MULTISITE_DIR, else shared/data/multisite beside the repository
  data_dirs: [citr, pets2009]
  val_fraction: 0.2
  val_by_file: [citr]
  max_train_windows: 36  # per source: 12 each
  max_val_windows: 18
