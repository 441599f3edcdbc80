# The default robot: what `sigp simulate`'s scenarios drive and what `sigp export` exports
# when no --robot is given (a holonomic base the size of a person).
name: default
kinematics: holonomic     # holonomic | unicycle
radius: 0.3               # m, body radius
max_speed: 1.0            # m/s
max_acceleration: null    # m/s^2; null = not limited
safety_margin: 0.2        # m, added to the contact distance in the planner (chosen at the tuning seeds)
