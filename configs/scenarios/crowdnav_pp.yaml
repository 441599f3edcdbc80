# CrowdNav++'s dense crowd (Liu et al. 2023, CrowdNav_Prediction_AttnGraph's
# default config): 20 ORCA humans with random radii and preferred speeds start
# on a 6*sqrt(2) m circle (the circle through the corners of the 6 m arena) and
# head for the antipode, changing goals at random during the episode; the
# robot's start and goal are uniform in [-6, 6]^2, >= 8 m apart; the robot
# sees people within 5 m only (the others are masked); 50 s time limit.
kind: crowdnav_pp
dt: 0.25
time_limit: 50.0
visible: false                   # CrowdNav++: the robot is invisible to humans
num_humans: 20
human_radius: 0.4                # nominal radius told to the planners
human_radius_range: [0.3, 0.5]   # each human's radius, uniform (m)
human_pref_speed_range: [0.5, 1.5]  # each human's preferred speed, uniform (m/s)
arena_size: 6.0                  # robot start and goal uniform in [-6, 6]^2
robot_min_travel: 8.0            # ... at least 8 m apart
circle_radius: 8.485281374238571 # 6 * sqrt(2); starts get a +-v/2 jitter per coordinate
discomfort_dist: 0.25            # spawn and new-goal clearance beyond the radius sum
goal_change_interval: 5.0        # s: every 5 s ...
goal_change_prob: 0.5            # ... each human picks a new goal with probability 0.5
end_goal_change_prob: 1.0        # a human at its goal picks a new one with probability 1
human_policy: orca               # or social_force (uses the social_force block)
robot:
  radius: 0.3
  max_speed: 1.0
orca:
  neighbor_dist: 10.0
  time_horizon: 5.0
  radius_padding: 0.16           # CrowdNav++: 0.01 + safety_space 0.15
observation:
  sensor_range: 5.0              # m, centre distance; farther people are masked
