# @package _global_
# The main table's DL rows with the DL stage trained four epochs (trainer.max_epochs=4; the default profile trains
# one, the cosine schedule spans whatever it trains), beside the heuristics it is measured against.
defaults:
  - override /stage: hybrid
stage:
  rows: [cv, lane_follow, dl, dl_spline, dl_nocalib_spline]
trainer:
  max_epochs: 4
