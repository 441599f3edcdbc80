# The robot replaces one recorded ETH/UCY pedestrian (start = their first
# position, goal = their last); everybody else follows their recorded track
# (non-reactive, linearly interpolated from 0.4 s frames to dt).
kind: replay
dt: 0.25
time_limit: 60.0        # cap; the limit is max(min_time_limit, factor * recorded duration)
human_radius: 0.3
data_dir: null          # null: the vendored sigp_torch/data/eth_ucy/raw/all_data
                        # ($SIGP_ETH_UCY_DIR wins)
files: ["*.txt"]        # glob patterns inside data_dir
frame_step: 10.0        # frame ids per recorded step
frame_dt: 0.4           # seconds per recorded step
frame_dt_overrides:
  biwi_eth: 0.6666666666666666   # the ETH file runs 10/6 too fast at 0.4 s (data README, caveat 1)
min_duration: 8.0       # s, recorded duration of the person the robot replaces
min_path_length: 4.0    # m
min_neighbors: 1        # other people overlapping that person's time span
start_clearance: 1.0    # nobody within 1 m of the start at the first frame
time_limit_factor: 2.0
min_time_limit: 10.0
robot:
  radius: 0.3
  max_speed: 1.0
# file: crowds_zara01   # restrict to one recording
# ped_id: 12            # and one person
