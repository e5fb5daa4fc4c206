# @package _global_
# The goal-width table's row (ablation=goal_width): Table 3's transformer_kin with a narrower goal heat map,
# σ = 0.5 m (the width the residual rows use), the paper's direct action and linear time-aware path.
defaults:
  - override /policy: transformer
  - override /env: kinematic
row_name: transformer_kin_sigma05
reward:
  goal_sigma: 0.5
