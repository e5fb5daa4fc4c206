# @package _global_
# One predictor alone: the DL key positions as predicted (no calibration) joined by the spline; beside
# `dl_spline` it isolates what the calibration does.
defaults:
  - override /stage: dl
stage:
  rows: [dl_nocalib_spline]
