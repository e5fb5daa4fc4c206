# Kinematic single-track (bicycle) model; the action is (steering increment, speed increment).
kinematics: true
# The bounds sit inside the feasibility metric's limits and cover what the data needs (README "Metrics"):
# tan(0.69) / 2.8 = 0.295 1/m <= eval.max_curvature (0.3); 0.9 m/s per step = 9 m/s^2 <= eval.max_acceleration (9.8)
wheelbase: 2.8
max_steer: 0.69
max_steer_increment: 0.1
max_speed_increment: 0.9
