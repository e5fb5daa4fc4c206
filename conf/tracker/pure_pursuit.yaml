# The non-learned kinematic reference (rows `tracker`, `dl_tracker`): pure-pursuit steering and proportional
# speed control along the time-aware key path, on the env's bicycle model and action bounds. Its settings are
# TrackerConfig's defaults (hybrid/rl/config.py): the lookahead and the speed gain are the best minADE of a small
# grid on 80 generated scenes (seed 123, not val); the acceleration bound sits inside eval.max_acceleration.
{}
