# The non-learned kinematic reference (rows `tracker`, `dl_tracker`): pure-pursuit steering and proportional
# speed control along the time-aware key path, on the env's bicycle model and action bounds.
lookahead_steps: 8
min_lookahead: 2.0
speed_gain: 1.0
max_lateral_acceleration: 5.0
