# Fits in seconds (tests): a few windows of the zara1 fold, a small proposer.
seed_everything: 0
trainer:
  accelerator: cpu
  strategy: auto
  devices: 1
  max_epochs: 3
  log_every_n_steps: 1
  num_sanity_val_steps: 0
  enable_progress_bar: true
  default_root_dir: out/train/tiny
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: out/train/tiny
      name: csv
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/nll
        mode: min
        save_top_k: 1
        filename: best-{epoch}
model:
  planner:
    class_path: sigp_torch.planner.SIGPPlanner
    init_args:
      config:
        max_speed: 2.0
        robot_radius: 0.15
        ped_radius: 0.15
        safety_margin: 0.0
        robot_speeds: [0.25, 0.5, 0.75, 1.0]
        robot_laterals: [-0.6, 0.0, 0.6]
        robot_flex_scales: [0.25, 1.0]
        # the ego is a pedestrian: its bases carry its velocity and follow its timing
        # as recorded (the navigation robot's defaults are robot_history 1, robot_retime 2)
        robot_history: 2
        robot_retime: 0
        ped_flex_scales: [0.5, 2.0]
        ped_noise_scale: 0.05  # the kernel's starting tracking noise (as base.yaml)
        ped_acceleration: 0.1  # the kernel's starting random acceleration (the recipe as measured)
      proposer:
        class_path: sigp_torch.learn.LearnedProposer
        init_args:
          num_intents: 20
          hidden: 16
          depth: 1
          social: true
          social_hidden: 8
  lr: 0.02
  proposer_lr: 0.01
  warmup_steps: 0
  interaction_from_epoch: 1
  export_path: out/train/tiny/tiny.pt
  num_threads: 1
data:
  split: zara1
  max_neighbours: 4
  batch_size: 8
  val_batch_size: 16
  max_train_windows: 32
  max_val_windows: 16
