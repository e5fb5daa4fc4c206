# @package _global_
# One predictor alone: the calibrated DL key positions joined by the spline.
defaults:
  - override /stage: dl
stage:
  rows: [dl_spline]
