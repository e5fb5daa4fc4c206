# @package _global_
# The goal reward's heat-map width σ (reward.goal_sigma) under Table 3's protocol (ground-truth key positions, the
# paper's direct action): our σ = 2 m, the paper's standard normal read in metres (σ = 1 m) and σ = 0.5 m, for
# Transformer PPO and vanilla PPO on the bicycle model. Run: python -m hybrid.train -m ablation=goal_width
defaults:
  - override /stage: rl
tracking:
  experiment: goal_width
  ablation: goal_width
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: transformer_kin,transformer_kin_sigma1,transformer_kin_sigma05,vanilla_kin,vanilla_kin_sigma1
      seed: 0,1,2
