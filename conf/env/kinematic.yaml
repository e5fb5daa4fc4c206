# Kinematic single-track (bicycle) model; the action is (steering increment, speed increment). The wheelbase and
# the bounds are EnvConfig's defaults (hybrid/rl/config.py): they sit inside the feasibility metric's limits and
# cover what the data needs (README "Metrics"): tan(0.69) / 2.8 = 0.295 1/m <= eval.max_curvature (0.3);
# 0.9 m/s per step = 9 m/s^2 <= eval.max_acceleration (9.8).
kinematics: true
