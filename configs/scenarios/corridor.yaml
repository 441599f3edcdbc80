# Two opposing flows at 1.5 m/s in a 3 m x 12 m corridor (no walls simulated).
# The robot goes from (-6, 0) to (6, 0); the flow going its way keeps to y < 0,
# the opposing flow to y > 0; people are packed 2 * radius + 0.05 m apart.
kind: corridor
dt: 0.25
time_limit: 30.0
num_humans: 14
human_radius: 0.3
human_pref_speed: 1.5
length: 12.0
width: 3.0
with_flow_share: 0.5   # share of humans walking in the robot's direction
mixed_lanes: false     # true: both flows use the whole width
goal_overshoot: 3.0    # humans walk to 3 m beyond the corridor's far end
spawn_margin: 0.05     # brushing shoulders
start_clearance: 1.0
robot:
  radius: 0.3
  max_speed: 1.0
