# Recipe variant (issue 12): a proposer whose inputs are free of the walkers' absolute
# speed. speed_normalised: the agent's own history, its goal offsets and its neighbours'
# velocities are in units of its constant-velocity distance s = sqrt(dist^2 + 0.5^2);
# scene_speed: the one speed-level input left is the agent's speed relative to its
# scene (log of s over the geometric mean of s of the scene's observed pedestrians),
# so that a site whose crowd walks faster or slower as a whole (Grand Central; zara2,
# univ) is seen as the training sites are. Add it after the other configs, e.g. with
# the per-track noise:
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/gc.yaml --config configs/train/track_noise.yaml \
#     --config configs/train/scene_speed.yaml
model:
  planner:
    init_args:
      proposer:
        init_args:
          speed_normalised: true
          scene_speed: true
