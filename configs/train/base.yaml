# The shared training recipe of every fold and of the shipped default. A fold
# file names only what differs (the split, the output folder, the exported file):
#   python -m training.cli fit --config configs/train/base.yaml --config configs/train/zara1.yaml
seed_everything: 0
trainer:
  accelerator: cpu
  strategy: auto
  devices: 1
  max_epochs: 40  # max_time ends the run
  max_time: "00:00:11:00"  # the whole fit, validation included
  log_every_n_steps: 20
  num_sanity_val_steps: 0
  enable_progress_bar: true
  default_root_dir: out/train/run
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: out/train/run
      name: csv
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        monitor: val/loss
        mode: min
        save_top_k: 1
        filename: best-{epoch}
model:
  planner:
    class_path: sigp_torch.planner.SIGPPlanner
    init_args:
      config:
        # ETH/UCY geometry: pedestrians pass each other down to ~0.3 m
        # (5th percentile of the closest approach in univ), so contact = 0.3 m;
        # the ego (a pedestrian playing the robot) walks at up to 2 m/s.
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
        ped_noise_scale: 0.05  # the kernel's starting tracking noise (the recipe as measured)
        ped_acceleration: 0.1  # the kernel's starting random acceleration (the recipe as measured)
      proposer:
        class_path: sigp_torch.learn.LearnedProposer
        init_args:
          num_intents: 20
          hidden: 128
          depth: 2
          social: true
          social_hidden: 32
  lr: 0.01
  proposer_lr: 0.002
  weight_decay: 0.0
  warmup_steps: 100
  interaction_from_epoch: 0
  export_path: null  # set by the fold file
  num_threads: 1
  time_budget_s: 620  # learning-rate decay finishes within max_time
  # selection-aware terms (learn.JointNLL): the anchor intention's goal is fitted
  # by regression alone (first on its own, then beside the likelihood, which
  # sets its prior only), and the most likely intention's error is penalised
  # (posterior sharpened by 1/0.2)
  anchor_warmup_steps: 1200
  anchor_weight: 20.0
  detach_anchor: true  # the likelihood sets the anchor's prior, not its goal
  selection_weight: 4.0
  selection_temperature: 0.2
data:
  split: all  # set by the fold file
  max_neighbours: 8
  batch_size: 32
  val_batch_size: 64
  train_windows_per_epoch: 8000
  max_val_windows: 768
