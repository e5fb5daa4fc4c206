# @package _global_
# The goal-width table's row (ablation=goal_width): Table 3's vanilla_kin with the goal heat map at σ = 1 m (the
# paper's standard normal read in metres); vanilla_kin keeps our σ = 2 m.
defaults:
  - override /policy: mlp
  - override /env: kinematic
row_name: vanilla_kin_sigma1
reward:
  goal_sigma: 1.0
