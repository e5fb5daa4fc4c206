# @package _global_
# The goal-width table's row (ablation=goal_width): Table 3's transformer_kin with the goal heat map at σ = 1 m,
# the paper's "Standard Normal distribution centered at the target position" read in metres (the paper gives no
# unit); transformer_kin keeps our σ = 2 m (RewardConfig's default).
defaults:
  - override /policy: transformer
  - override /env: kinematic
row_name: transformer_kin_sigma1
reward:
  goal_sigma: 1.0
