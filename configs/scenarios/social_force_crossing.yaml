# Social force crossing: the robot crosses 10 m north, from (0, -5) to (0, 5),
# through two flows of social force walkers perpendicular to its path (an
# eastbound and a westbound flow mixed over |y| <= 2.5 m) plus walkers coming
# head-on from beyond its goal. People react to each other and (visible: true)
# to the robot. Of 13 people, 3 walk head-on; the other 10 split 5 east, 5 west.
kind: social_force_crossing
dt: 0.25
time_limit: 30.0
visible: true             # people are repelled by the robot (false: they ignore it)
num_humans: 13
num_head_on: 3
human_radius: 0.3
human_pref_speed: 1.2     # m/s, each person uniform in 1.2 +- pref_speed_spread
pref_speed_spread: 0.2
crossing_length: 10.0     # the robot's straight-line travel (m)
band_half_width: 2.5      # crossing walkers start/end at |y| <= 2.5 m
flow_start: [0.5, 8.0]    # crossing walkers start 0.5-8 m upstream of the robot's line x = 0
flow_goal: 10.0           # and walk to x = +-10 m downstream, keeping their y
head_on_lateral: 1.0      # head-on walkers start at |x| <= 1 m
head_on_start: [1.0, 8.0] # at y in [1, 8] m, and walk to (x, -10)
head_on_goal: 10.0
spawn_margin: 0.2         # starts >= 2 * radius + 0.2 m apart
start_clearance: 1.0      # starts >= 1 m from the robot's start and goal
robot:
  radius: 0.3
  max_speed: 1.0
social_force:             # Helbing's model, per unit mass (sigp_torch/sim/social_force.py)
  tau: 0.5                # s, relaxation time of the goal attraction
  ped_strength: 5.0       # A (m/s^2) of A exp((r_i + r_j - d) / B) between people
  ped_range: 0.5          # B (m)
  robot_strength: 5.0     # the same from the robot
  robot_range: 0.5
  anisotropy: 0.35        # weight of someone behind (1: isotropic)
  max_speed_factor: 1.3   # speed cap = 1.3 x preferred speed
# Defaults not written here: social_force: {wall_strength: 5, wall_range: 0.2,
# substep: 0.05}, observation: {noise_std: 0, drop_prob: 0, sensor_range: null}
