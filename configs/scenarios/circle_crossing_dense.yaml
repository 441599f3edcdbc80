# Dense circle crossing: 20 humans on a 6*sqrt(2) m circle; the robot's start
# and goal are on that circle too, (0, -R) -> (0, R).
kind: circle_crossing
dt: 0.25
time_limit: 50.0
num_humans: 20
human_radius: 0.3
human_pref_speed: 1.0
circle_radius: 8.485281374238571 # 6 * sqrt(2)
jitter: 0.5
spawn_margin: 0.2
start_clearance: 1.0
robot:
  radius: 0.3
  max_speed: 1.0
