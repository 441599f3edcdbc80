# ETH/UCY plus the multisite datasets (OpenTraj conversions in
# ../shared/data/multisite, see its README) whose terms allow a committed checkpoint:
#   gc        Grand Central (first 30 min)  no licence stated
#   hermes    Juelich corridor experiments  no licence stated
#   citr      CITR vehicle-crowd clips      no licence stated (cite the paper)
#   pets2009  PETS 2009 S1-S3, View 001     "free download for ... academic and industrial research"
# The three without a stated licence are on the same footing as the vendored ETH/UCY
# data ("no licence is known"), on which the shipped checkpoints are trained already.
# NOT sdd (Stanford Drone Dataset): CC BY-NC-SA 3.0, non-commercial and share-alike,
# so no checkpoint trained on it may be committed here (the data module refuses the
# folder unless allow_noncommercial is set). Cite every source when reporting results.
#
# Train on the _train parts of all eight ETH/UCY recordings and, of every multisite
# recording, the first 80 % of its frames (CITR: 4 of every 5 clips, which are too
# short to be cut in time); validate on the rest. The window caps are shared evenly
# by the sources (ETH/UCY, gc, hermes, citr, pets2009): at most 30000 training and 256
# validation windows each, evenly strided, so that Grand Central (141416 training
# windows) does not crowd out the others (ETH/UCY 30553, hermes 20945, pets2009 5440,
# citr 1299; the leave-one-out configs share the same totals among four sources).
# The shipped default (checkpoints/default.pt) is this run: 695 s on the 2-core machine, best epoch 8.
# Run: python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml
# elsewhere: set $SIGP_MULTISITE_DIR or add --data.data_dirs_root /path/to/multisite
trainer:
  default_root_dir: out/train/multisite
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/multisite
model:
  export_path: checkpoints/default.pt
data:
  split: all
  # data_dirs_root: default $SIGP_MULTISITE_DIR, else shared/data/multisite beside the repository
  data_dirs: [gc, hermes, citr, pets2009]
  val_fraction: 0.2
  val_by_file: [citr]
  max_train_windows: 150000  # 5 sources: at most 30000 each
  max_val_windows: 1280  # at most 256 each
