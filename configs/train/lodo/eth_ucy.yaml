# Leave one dataset out: eth_ucy. Trains like multisite.yaml on every other source
# and never sees ETH/UCY (all eight recordings), then test with
#   sigp evaluate --checkpoint checkpoints/lodo/eth_ucy.pt --split SCENE
# for SCENE in eth, hotel, univ, zara1, zara2
# Run (on top of the shared recipe and multisite.yaml; lists replace, not merge):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/eth_ucy.yaml
trainer:
  default_root_dir: out/train/lodo/eth_ucy
  logger:  # base.yaml's CSVLogger, in this fold's folder
    init_args:
      save_dir: out/train/lodo/eth_ucy
model:
  export_path: checkpoints/lodo/eth_ucy.pt
data:
  split: null
  data_dirs: [gc, hermes, citr, pets2009]
