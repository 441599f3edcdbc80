# Corridor (same layouts as corridor.yaml: two opposing flows in a 3 m x 12 m
# corridor, the robot from (-6, 0) to (6, 0)) with social force walkers that
# react to each other, to the corridor's side walls and (visible: true) to the
# robot. The walls act on people only (the robot is not collided with them).
kind: social_force_corridor
dt: 0.25
time_limit: 30.0
visible: true
num_humans: 14
human_radius: 0.3
human_pref_speed: 1.3
length: 12.0
width: 3.0
with_flow_share: 0.5   # share of humans walking in the robot's direction
mixed_lanes: false     # true: both flows use the whole width
goal_overshoot: 3.0    # humans walk to 3 m beyond the corridor's far end
spawn_margin: 0.05     # brushing shoulders
start_clearance: 1.0
walls: true            # side walls at y = +-1.5 m repel people
robot:
  radius: 0.3
  max_speed: 1.0
social_force:
  tau: 0.5
  ped_strength: 5.0
  ped_range: 0.5
  robot_strength: 5.0
  robot_range: 0.5
  wall_strength: 5.0   # A_W (m/s^2) of A_W exp((r_i - d) / B_W) from a wall
  wall_range: 0.2      # B_W (m)
  anisotropy: 0.35
  max_speed_factor: 1.3
