# @package _global_
# One predictor alone: lane following (hybrid.train runs just this row; hybrid.predict predicts with it).
defaults:
  - override /stage: baseline
stage:
  rows: [lane_follow]
