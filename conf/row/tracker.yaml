# @package _global_
# One predictor alone: the kinematic tracker along ground-truth key positions (Table 3 protocol, hybrid/rl/tracker.py).
defaults:
  - override /stage: rl
stage:
  rows: [tracker]
