# A crowd model learned from the crowd the robot will meet: the shared recipe
# (base.yaml) on simulated people's tracks instead of recordings. Write the
# tracks first, at a run seed that no evaluation uses (the crowd of crowdnav_pp
# does not see the robot: the planner only decides when an episode ends):
#   sigp simulate --scenario crowdnav_pp --planner sigp --episodes 200 --seed 3000 --workers 2 \
#     --tracks out/cnpp_tracks/cnpp3000
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/sim_crowdnav_pp.yaml
# then navigate with it at other seeds:
#   sigp simulate --scenario crowdnav_pp --planner sigp --checkpoint out/train/sim_crowdnav_pp/sim_crowdnav_pp.pt \
#     --episodes 500 --seed 1000 --workers 2
# (checkpoints/sim_crowdnav_pp.pt, `--checkpoint sim_crowdnav_pp`, is this run: README, "A crowd model
# learned from the crowd it navigates")
# The same file serves any folder of 'frame ped x y' tracks: set data.data_dirs_root,
# data.data_dirs and data.val_by_file (an episode is short: every 5th file is held out for validation).
trainer:
  default_root_dir: out/train/sim_crowdnav_pp
  logger:  # base.yaml's CSVLogger, in this run's folder
    init_args:
      save_dir: out/train/sim_crowdnav_pp
model:
  export_path: out/train/sim_crowdnav_pp/sim_crowdnav_pp.pt
data:
  split: null  # no ETH/UCY
  data_dirs_root: out/cnpp_tracks
  data_dirs: [cnpp3000]
  val_fraction: 0.2
  val_by_file: [cnpp3000]
  max_train_windows: 30000
  max_val_windows: 512
