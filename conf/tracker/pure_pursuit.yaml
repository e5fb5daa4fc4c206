# The non-learned kinematic reference (rows `tracker`, `dl_tracker`): pure-pursuit steering and proportional
# speed control along the time-aware key path, on the env's bicycle model and action bounds.
lookahead_steps: 6
min_lookahead: 2.0
speed_gain: 4.0  # lookahead and gain: the best minADE of a small grid on 80 generated scenes (seed 123, not val)
max_lateral_acceleration: 4.0
max_acceleration: 9.0  # longitudinal and lateral together, inside eval.max_acceleration
