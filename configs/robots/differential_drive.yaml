# A differential-drive base (unicycle kinematics), e.g. a small indoor service robot.
# The plan's first-step velocity is tracked with (v, omega): turn towards it at up to
# max_angular_speed, drive at its speed times the cosine of the heading error (never backwards).
name: differential_drive
kinematics: unicycle
radius: 0.25
max_speed: 0.8
max_acceleration: 1.0
max_angular_speed: 1.5    # rad/s
safety_margin: 0.25
