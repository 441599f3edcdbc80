# A large omnidirectional (holonomic) base: wider, slower, gentle acceleration.
name: large_omni
kinematics: holonomic
radius: 0.45
max_speed: 0.8
max_acceleration: 0.8
safety_margin: 0.3
