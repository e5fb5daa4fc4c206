# @package _global_
# The two-seed DL ensemble (conf/row/dl_ensemble.yaml; README "Deviations") with its members trained four epochs, as
# conf/row/hybrid_residual_epochs4.yaml trains the DL stage: member 0 is that job's DL stage at the same seed (the
# same output folder, trained once), so the ensemble and the `dl` row it is measured against pair seed by seed.
defaults:
  - override /stage: dl
stage:
  rows: [dl_ensemble]
trainer:
  max_epochs: 4
