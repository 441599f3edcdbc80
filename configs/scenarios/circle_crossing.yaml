# CrowdNav circle crossing: 5 ORCA humans on a 4 m circle walk to the antipode
# of their (jittered) start; the robot crosses from (0, -4) to (0, 4).
kind: circle_crossing
dt: 0.25              # simulation step (s)
time_limit: 25.0      # s
num_humans: 5
human_radius: 0.3
human_pref_speed: 1.0
circle_radius: 4.0
jitter: 0.5           # uniform +-jitter (m) per coordinate around the circle point
spawn_margin: 0.2     # humans start >= 2 * radius + margin apart (and goals likewise)
start_clearance: 1.0  # humans start/end >= 1 m from the robot's start and goal
robot:
  radius: 0.3
  max_speed: 1.0      # holonomic; preferred speed = max_speed
# Defaults not written here: visible: false, goal_tolerance: robot radius,
# orca: {neighbor_dist: 10, max_neighbors: 10, time_horizon: 5,
#        time_horizon_obst: 5, radius_padding: 0.01},
# observation: {noise_std: 0.0, drop_prob: 0.0, sensor_range: null}
