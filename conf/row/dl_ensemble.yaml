# @package _global_
# The DL stage as a deep ensemble (README "Deviations"; hybrid/ensemble_rows.py): the job's DL stage and one more
# of the same config at seed + 100, their modes fused into K; beside it the single DL stage (member 0) and CV.
defaults:
  - override /stage: dl
stage:
  rows: [dl, dl_ensemble, cv]
