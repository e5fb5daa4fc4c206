# @package _global_
# One predictor alone: the DL stage (hybrid.train trains and evaluates it; hybrid.predict predicts with it).
defaults:
  - override /stage: dl
