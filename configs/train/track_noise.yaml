# Recipe variant (issue 12): each pedestrian's measurement noise is the learned
# kernel's plus its own estimate from its observed track (the residual variance of
# a quadratic fit to its history, track_noise.track_noise_var), in training and in
# prediction. The learned noise alone falls to about 0.01 m on the smooth training
# tracks; a site with coarser annotation (Grand Central) then has its last, noisy
# positions followed too closely. The weight is 1 (the estimate as it is), not tuned.
# Add it after the other configs:
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/gc.yaml --config configs/train/track_noise.yaml
model:
  planner:
    init_args:
      config:
        ped_track_noise: 1.0
