# @package _global_
# One predictor alone: the kinematic tracker along the calibrated DL key positions (trains or reuses the DL stage).
defaults:
  - override /stage: hybrid
stage:
  rows: [dl_tracker]
