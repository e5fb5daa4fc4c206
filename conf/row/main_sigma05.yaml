# @package _global_
# The main table's job, the paper's direct action, with the goal heat map's σ = 0.5 m (ours; the main table's hybrid
# uses σ = 2 m): its policy is the goal-width table's transformer_kin_sigma05 (the same policy, env, reward and RL
# config, so a study reuses that trained policy). Only the rows the hybrid refines run beside it.
defaults:
  - override /stage: hybrid
stage:
  rows: [dl, dl_spline, hybrid]
reward:
  goal_sigma: 0.5
