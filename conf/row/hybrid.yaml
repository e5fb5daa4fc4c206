# @package _global_
# One predictor alone: DL + RL (hybrid.train trains both stages and evaluates the row; hybrid.predict predicts with it).
defaults:
  - override /stage: hybrid
stage:
  rows: [hybrid]
