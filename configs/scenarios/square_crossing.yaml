# CrowdNav square crossing: each human starts at a random point of one half of
# a 10 m square and walks to a random point of the other half.
kind: square_crossing
dt: 0.25
time_limit: 25.0
num_humans: 5
human_radius: 0.3
human_pref_speed: 1.0
square_width: 10.0
spawn_margin: 0.2
start_clearance: 1.0
robot:
  radius: 0.3
  max_speed: 1.0
  # start: [0.0, -4.0]  (default)
  # goal: [0.0, 4.0]    (default)
