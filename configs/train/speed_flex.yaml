# Recipe variant (issue 12): speed-dependent flexibility of the pedestrians' bases
# (SIGPConfig.ped_speed_flex): each pedestrian's basis covariances are multiplied by
# g(s) = ((c + s) / (c + 1.3))^2 of its observed (constant-velocity) speed s, the
# offset c > 0 (m/s) learned with the rest of the crowd model (initial 1.0: a person
# standing starts at 0.19 of a 1.3 m/s walker's variance). Add it after the other configs:
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/multisite.yaml \
#     --config configs/train/speed_flex.yaml --trainer.default_root_dir out/train/speed_flex ...
model:
  planner:
    init_args:
      config:
        ped_speed_flex: true
        ped_speed_ref: 1.3
        ped_speed_offset: 1.0
