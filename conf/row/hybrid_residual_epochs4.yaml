# @package _global_
# The residual hybrid (conf/row/hybrid_residual.yaml) on the DL stage trained four epochs (conf/row/dl_epochs4.yaml),
# beside the DL rows it refines and the tracker it corrects, all on the one DL stage this job trains.
defaults:
  - override /stage: hybrid
stage:
  rows: [dl, dl_spline, dl_tracker, hybrid]
trainer:
  max_epochs: 4
policy:
  action: residual
reward:
  goal_form: spline
  goal_sigma: 0.5
