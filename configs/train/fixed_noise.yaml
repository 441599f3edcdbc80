# Recipe variant (issue 12): the pedestrians' measurement noise is held at the
# heuristic kernel's 0.05 m instead of learned. Learned on the smooth training
# tracks (lab tracking, Kalman-filtered or interpolated annotations) it falls to
# about 0.01 m, so the GP follows the last, noisy positions of a site whose
# annotation is coarser (Grand Central: 0.8 s annotation, far-field pixel noise)
# and its constant-velocity endpoint, the fan's centre, is worse than the
# heuristic's. Add it after the other configs:
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/lodo/gc.yaml --config configs/train/fixed_noise.yaml
model:
  fixed_parameters: [crowd.kernel.raw_noise_scale]
