# @package _global_
# One predictor alone: constant velocity (hybrid.train runs just this row; hybrid.predict predicts with it).
defaults:
  - override /stage: baseline
stage:
  rows: [cv]
